"""Assignments (every supply and demand is 0 or 1) by scipy's ``linear_sum_assignment`` (shortest augmenting
path, faster here than any general TP solver)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from swarm_alloc.tp.potentials import potentials_from_plan
from swarm_alloc.tp.problem import BalancedProblem

Floats = NDArray[np.float64]


def solve_assignment(
    problem: BalancedProblem,
) -> tuple[NDArray[np.int64], float, Callable[[], tuple[Floats, Floats]]]:
    """Solve a balanced ``min Σ cost·x`` TP whose real amounts are 0 or 1.

    Returns (flows int64 (m', n') on the balanced problem's shape, cost, potentials) where ``potentials()``
    computes (alpha (m',), beta (n',)) — scipy gives none, so they are recovered from the matching by
    :func:`potentials_from_plan` only when asked for.  The live rows and columns are matched by
    ``linear_sum_assignment``, with the dummy's k units as k identical rows (or columns).
    """
    m, n = problem.m, problem.n
    cost = problem.cost
    if problem.live and not (problem.dummy_row or problem.dummy_col):
        r, c = linear_sum_assignment(cost)  # square, all ones: the matrix itself
        flows = np.zeros(cost.shape, dtype=np.int64)
        flows[r, c] = 1
        total = float(np.add.reduce(cost[r, c]))
    else:
        rows = np.flatnonzero(problem.supply[:m])
        cols = np.flatnonzero(problem.demand[:n])
        sub = cost[np.ix_(rows, cols)]
        if problem.dummy_col and sub.shape[0] > sub.shape[1]:
            # only the dummy column's values make a difference to which rows go unserved
            sub = np.hstack([sub, np.repeat(cost[rows, n : n + 1], sub.shape[0] - sub.shape[1], axis=1)])
        elif problem.dummy_row and sub.shape[1] > sub.shape[0]:
            sub = np.vstack([sub, np.repeat(cost[m : m + 1, cols], sub.shape[1] - sub.shape[0], axis=0)])
        r, c = linear_sum_assignment(sub)
        flows = np.zeros(cost.shape, dtype=np.int64)
        real = (r < rows.size) & (c < cols.size)
        flows[rows[r[real]], cols[c[real]]] = 1
        if problem.dummy_col:
            flows[rows[r[~real]], n] = 1
        if problem.dummy_row:
            flows[m, cols[c[~real]]] = 1
        total = float(sub[r, c].sum())
    return flows, total, lambda: potentials_from_plan(cost, flows)
