"""Dual potentials of a balanced minimization TP: repairing a solver's, or recovering them from a plan.

Convention (minimization, ``cost`` (m, n)): alpha_i + beta_j ≤ cost_ij everywhere, with equality where the
plan's flow is positive.  A maximization's potentials are the negated ones of its negated values.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Floats = NDArray[np.float64]


def repair_null_potentials(
    cost: Floats, supply: Floats, demand: Floats, alpha: Floats, beta: Floats
) -> tuple[Floats, Floats]:
    """Make the potentials of zero-supply rows and zero-demand columns feasible (network simplex drops them).

    A zero-weight node carries no flow, so it only needs feasibility: first each null column against the live
    rows, beta_j = min_i (cost_ij − alpha_i), then each null row against all columns.
    """
    null_rows = supply == 0
    null_cols = demand == 0
    if null_cols.any():
        live = ~null_rows
        beta = beta.copy()
        if live.any():
            beta[null_cols] = (cost[np.ix_(live, null_cols)] - alpha[live, None]).min(axis=0)
        else:
            beta[null_cols] = 0.0
    if null_rows.any():
        alpha = alpha.copy()
        if cost.shape[1]:
            alpha[null_rows] = (cost[null_rows] - beta[None, :]).min(axis=1)
        else:
            alpha[null_rows] = 0.0
    return alpha, beta


def potentials_from_plan(cost: Floats, flows: NDArray[np.float64] | NDArray[np.int64]) -> tuple[Floats, Floats]:
    """Potentials proving ``flows`` optimal for ``cost``, found as shortest-path distances (Bellman–Ford).

    Nodes are the m rows and n columns; every cell is an arc row i → column j of weight cost_ij and every
    positive cell an arc column j → row i of weight −cost_ij.  With distances d from a virtual source (0 to every
    node), alpha = −d_row and beta = d_col satisfy alpha_i + beta_j ≤ cost_ij, with equality on positive cells.
    Each sweep is one vectorized relaxation of all m·n arcs; it stops when nothing changes.

    Raises:
        ValueError: the residual graph has a negative cycle within m + n sweeps, i.e. the plan is not optimal.
    """
    m, n = cost.shape
    rows, cols = np.nonzero(flows > 0)
    back = -cost[rows, cols]
    d_row = np.zeros(m)
    d_col = np.zeros(n)
    scale = 1e-12 * (1.0 + float(np.abs(cost).max(initial=0.0)))
    for _ in range(m + n + 1):
        # relax row → column arcs: d_col_j ≤ d_row_i + cost_ij
        new_col = np.minimum(d_col, (cost + d_row[:, None]).min(axis=0, initial=np.inf))
        # relax column → row arcs on positive cells: d_row_i ≤ d_col_j − cost_ij
        new_row = d_row.copy()
        np.minimum.at(new_row, rows, new_col[cols] + back)
        if not ((new_col < d_col - scale).any() or (new_row < d_row - scale).any()):
            return -new_row, new_col
        d_row, d_col = new_row, new_col
    raise ValueError("the plan is not optimal: its residual graph has a negative cycle")
