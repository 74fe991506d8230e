"""Assignments (every supply and demand is 0 or 1) by scipy's ``linear_sum_assignment`` (shortest augmenting
path, faster here than any general TP solver)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from swarm_alloc.transport.potentials import potentials_from_plan
from swarm_alloc.transport.problem import BalancedProblem

Floats = NDArray[np.float64]


def is_assignment(supply: Floats, demand: Floats) -> bool:
    """Whether every supply and demand is 0 or 1 (and there is something to assign)."""
    return bool(supply.size and demand.size and (supply <= 1).all() and (demand <= 1).all())


def solve_assignment(problem: BalancedProblem) -> tuple[Floats, float, Floats, Floats]:
    """Solve a balanced ``min Σ cost·x`` TP whose real amounts are 0 or 1.

    Returns (flows float64 (m', n'), cost, alpha (m',), beta (n',)) on the balanced problem's shape.  The live
    rows and columns are matched by ``linear_sum_assignment``, with the dummy's k units as k identical rows
    (or columns); the potentials, which scipy does not give, are recovered by :func:`potentials_from_plan`.
    """
    m, n = problem.m, problem.n
    cost = problem.cost
    rows = np.flatnonzero(problem.supply[:m])
    cols = np.flatnonzero(problem.demand[:n])
    sub = cost[np.ix_(rows, cols)]
    if problem.dummy_col and sub.shape[0] > sub.shape[1]:
        # only the dummy column's values make a difference to which rows go unserved
        sub = np.hstack([sub, np.repeat(cost[rows, n : n + 1], sub.shape[0] - sub.shape[1], axis=1)])
    elif problem.dummy_row and sub.shape[1] > sub.shape[0]:
        sub = np.vstack([sub, np.repeat(cost[m : m + 1, cols], sub.shape[1] - sub.shape[0], axis=0)])
    r, c = linear_sum_assignment(sub)
    flows = np.zeros(cost.shape)
    real = (r < rows.size) & (c < cols.size)
    flows[rows[r[real]], cols[c[real]]] = 1.0
    if problem.dummy_col:
        flows[rows[r[~real]], n] = 1.0
    if problem.dummy_row:
        flows[m, cols[c[~real]]] = 1.0
    total = float(sub[r, c].sum())
    alpha, beta = potentials_from_plan(cost, flows)
    return flows, total, alpha, beta
