"""A direction inside (nearly) all the cones of plans rated good: a soft-margin linear program.

For every good plan t, potentials u^t (m), v^t (n) certify optimality of the plan for c when
u^t_i + v^t_j = c_ij on its support and u^t_i + v^t_j ≥ c_ij + μ − ξ_t elsewhere (DESIGN §4).  A slack ξ_t ≥ 0
lets a plan rated good by mistake violate its cone.  With c the representative with zero first row and column,
entries in [−1, 1], scaled by g·c̃ = 1 for a reference direction g (eq. 14's), the LP

    minimize Σ_t ξ_t − MARGIN_WEIGHT · μ,   0 ≤ μ ≤ 1,

finds a direction in as many cones as it can, as deep inside as it can.  The Bayesian learner uses it to centre
its guided proposals: in high dimension the intersection of the cones is far too small to be found by chance.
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


def fit_cones(plans: Sequence[NDArray[np.int64]], reference: Floats) -> Floats | None:
    """A unit reduced direction in (nearly) all the plans' cones, or None if the LP fails."""
    if not plans:
        return None
    m, n = plans[0].shape
    d = (m - 1) * (n - 1)
    T = len(plans)
    # variables: c̃ (d) | per plan: u (m), v (n) | ξ (T) | μ
    per = m + n
    n_var = d + T * per + T + 1
    mu = n_var - 1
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
                    cols_ub += [base + i, base + m + j, mu, d + T * per + t]
                    vals_ub += [-1.0, -1.0, 1.0, -1.0]
                    if cell >= 0:
                        rows_ub.append(r_ub)
                        cols_ub.append(cell)
                        vals_ub.append(1.0)
                    r_ub += 1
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
    cost = np.zeros(n_var)
    cost[d + T * per : d + T * per + T] = 1.0
    cost[mu] = -MARGIN_WEIGHT
    bounds = [(-1.0, 1.0)] * d + [(None, None)] * (T * per) + [(0.0, None)] * T + [(0.0, 1.0)]
    result = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if result.status != 0 or result.x is None:
        return None
    c = np.asarray(result.x[:d], dtype=np.float64)
    norm = float(np.linalg.norm(c))
    return c / norm if norm > 0.0 else None
