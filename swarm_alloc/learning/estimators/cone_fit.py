"""A direction inside (nearly) all the cones of plans rated good: a soft-margin linear program.

For every good plan t, potentials u^t (m), v^t (n) certify optimality of the plan for c when
u^t_i + v^t_j = c_ij on its support and u^t_i + v^t_j ≥ c_ij + μ − ξ_t elsewhere (DESIGN §4).  A slack ξ_t ≥ 0
lets a plan rated good by mistake violate its cone.  With c the representative with zero first row and column,
entries in [−1, 1], scaled by g·c̃ = 1 for a reference direction g (eq. 14's), the LP

    minimize Σ_t ξ_t − MARGIN_WEIGHT · μ,   FIT_MARGIN/√d ≤ μ ≤ 1,

finds a direction in as many cones as it can, as deep inside as it can.  The margin never falls to 0: a fit on the
cones' common boundary (where a plan rated good by mistake touches the others) would be "in" every cone and in
none of them a hair away — a set of no volume, which no particle near it can share.  The Bayesian learner uses it
to centre its guided proposals: in high dimension the intersection of the cones is far too small to be found by
chance.

With an ``anchor`` a (a unit direction: the prior's), the fit is the anchor's projection onto the cones instead:
scaled by a·c̃ = 1, with the margin fixed at FIT_MARGIN/√d and

    minimize Σ_t ξ_t + ANCHOR_WEIGHT · ||c̃ − a||₁,

the direction inside (nearly) all cones that is closest to the anchor.  Deep inside one or two wide cones is far
from everything else; the projection moves the prior only as far as the good plans demand.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog
from scipy.sparse import coo_matrix

Floats = NDArray[np.float64]

#: the weight of the common margin μ against the slacks in the objective
MARGIN_WEIGHT = 0.5
#: with an anchor: the weight of the L1 distance to it against the slacks
ANCHOR_WEIGHT = 0.05
#: the least margin every cone constraint keeps, times 1/√d (with an anchor: the margin)
FIT_MARGIN = 0.02


def fit_cones(
    plans: Sequence[NDArray[np.int64]],
    reference: Floats,
    anchor: Floats | None = None,
    cuts: Floats | None = None,
    shape: tuple[int, int] | None = None,
    tilt: Floats | None = None,
) -> Floats | None:
    """A unit reduced direction in (nearly) all the plans' cones (the anchor's projection onto them when an anchor
    is given), or None if the LP fails.

    ``cuts`` (k, d): half-spaces g·c̃ ≥ μ the direction should keep too, each with a slack of its own (weight 1):
    the operator's comparisons, g = x̃_preferred − x̃_other scaled to unit length. ``shape`` (m, n) is needed when
    there are cuts and no plans. ``tilt`` (d,): also maximize tilt·c̃ (a random tilt finds an extreme point of
    the fitting set in that direction; :func:`fit_centre` averages several).
    """
    if not plans and (cuts is None or shape is None or len(cuts) == 0):
        return None
    m, n = plans[0].shape if plans else (shape if shape is not None else (0, 0))
    d = (m - 1) * (n - 1)
    k_cuts = 0 if cuts is None else int(np.asarray(cuts).shape[0])
    P = len(plans)
    T = P + k_cuts
    if anchor is not None:
        reference = np.asarray(anchor, dtype=np.float64) / float(np.linalg.norm(anchor))
    # variables: c̃ (d) | per plan: u (m), v (n) | ξ (T) | μ | with an anchor: the L1 distance's parts (d)
    per = m + n
    n_var = d + P * per + T + 1 + (d if anchor is not None else 0)
    mu = d + P * per + T
    rows_eq: list[int] = []
    cols_eq: list[int] = []
    vals_eq: list[float] = []
    rows_ub: list[int] = []
    cols_ub: list[int] = []
    vals_ub: list[float] = []
    r_eq = 0
    r_ub = 0
    for t, x in enumerate(plans):
        base = d + t * per
        for i in range(m):
            for j in range(n):
                cell = (i - 1) * (n - 1) + (j - 1) if i > 0 and j > 0 else -1
                if x[i, j] > 0:
                    # u_i + v_j − c_ij = 0
                    rows_eq += [r_eq, r_eq]
                    cols_eq += [base + i, base + m + j]
                    vals_eq += [1.0, 1.0]
                    if cell >= 0:
                        rows_eq.append(r_eq)
                        cols_eq.append(cell)
                        vals_eq.append(-1.0)
                    r_eq += 1
                else:
                    # −u_i − v_j + c_ij + μ − ξ_t ≤ 0
                    rows_ub += [r_ub, r_ub, r_ub, r_ub]
                    cols_ub += [base + i, base + m + j, mu, d + P * per + t]
                    vals_ub += [-1.0, -1.0, 1.0, -1.0]
                    if cell >= 0:
                        rows_ub.append(r_ub)
                        cols_ub.append(cell)
                        vals_ub.append(1.0)
                    r_ub += 1
    b_ub_list = [0.0] * r_ub
    if cuts is not None:
        for k, g in enumerate(np.asarray(cuts, dtype=np.float64)):
            # −g·c̃ + μ − ξ ≤ 0
            nz = np.flatnonzero(g)
            rows_ub += [r_ub] * (nz.size + 2)
            cols_ub += [int(c) for c in nz] + [mu, d + P * per + P + k]
            vals_ub += [-float(g[c]) for c in nz] + [1.0, -1.0]
            b_ub_list.append(0.0)
            r_ub += 1
    if anchor is not None:
        # |c̃_k − a_k| ≤ δ_k:  c̃_k − δ_k ≤ a_k,  −c̃_k − δ_k ≤ −a_k
        for k in range(d):
            rows_ub += [r_ub, r_ub, r_ub + 1, r_ub + 1]
            cols_ub += [k, mu + 1 + k, k, mu + 1 + k]
            vals_ub += [1.0, -1.0, -1.0, -1.0]
            b_ub_list += [float(reference[k]), -float(reference[k])]
            r_ub += 2
    # g · c̃ = 1
    rows_eq += [r_eq] * d
    cols_eq += list(range(d))
    vals_eq += [float(v) for v in reference]
    r_eq += 1
    a_eq = coo_matrix((vals_eq, (rows_eq, cols_eq)), shape=(r_eq, n_var)).tocsr()
    b_eq = np.zeros(r_eq)
    b_eq[-1] = 1.0
    a_ub = coo_matrix((vals_ub, (rows_ub, cols_ub)), shape=(max(r_ub, 1), n_var)).tocsr()
    b_ub = np.zeros(max(r_ub, 1))
    b_ub[: len(b_ub_list)] = b_ub_list
    cost = np.zeros(n_var)
    cost[d + P * per : d + P * per + T] = 1.0
    if anchor is None:
        cost[mu] = -MARGIN_WEIGHT
    if tilt is not None:
        cost[:d] -= np.asarray(tilt, dtype=np.float64)
        margin_bounds = (FIT_MARGIN / float(np.sqrt(d)), 1.0)
    else:
        # the margin is fixed; the distance to the anchor is what the fit pays for
        cost[mu + 1 :] = ANCHOR_WEIGHT
        margin = FIT_MARGIN / float(np.sqrt(d))
        margin_bounds = (margin, margin)
    bounds = [(-1.0, 1.0)] * d + [(None, None)] * (P * per) + [(0.0, None)] * T + [margin_bounds]
    if anchor is not None:
        bounds += [(0.0, None)] * d
    result = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if result.status != 0 or result.x is None:
        return None
    c = np.asarray(result.x[:d], dtype=np.float64)
    norm = float(np.linalg.norm(c))
    return c / norm if norm > 0.0 else None



#: random tilts averaged by :func:`fit_centre`
CENTRE_FITS = 8
#: the length of each tilt (against slack weight 1)
CENTRE_TILT = 0.2


def fit_centre(
    plans: Sequence[NDArray[np.int64]],
    reference: Floats,
    cuts: Floats | None,
    shape: tuple[int, int],
    seed: Sequence[int],
) -> Floats | None:
    """Near the centre of the set that fits the plans' cones and the cuts: the normalized mean of the fits tilted
    towards :data:`CENTRE_FITS` random directions (drawn from ``seed``: the same inputs give the same answer).

    One fit maximizes its margin at a corner of the box, as far from the reference as the box allows; the mean of
    extreme points in many directions lies inside.
    """
    rng = np.random.default_rng([int(s) + 1 for s in seed])  # −1 marks "none" in a key
    d = (shape[0] - 1) * (shape[1] - 1)
    fits = []
    for _ in range(CENTRE_FITS):
        r = rng.normal(size=d)
        fit = fit_cones(plans, reference, None, cuts, shape, CENTRE_TILT * r / np.linalg.norm(r))
        if fit is not None:
            fits.append(fit)
    if not fits:
        return None
    mean = np.mean(fits, axis=0)
    norm = float(np.linalg.norm(mean))
    return mean / norm if norm > 0.0 else None
