"""Assignments (every supply and demand is 0 or 1) by scipy's ``linear_sum_assignment`` (shortest augmenting
path, faster here than any general TP solver).

Two ways in: :func:`solve_ones`, the hot path of a small re-solve — a float64 value matrix with every amount 1
(and scalar dummy values), solved straight from the caller's matrix with the checks folded into as few array
passes as possible — and :func:`solve_assignment`, any balanced 0/1 problem already checked by
:func:`~swarm_alloc.tp.problem.balance`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from swarm_alloc.tp.plan import Potentials, TransportPlan, lazy_plan
from swarm_alloc.tp.potentials import potentials_from_plan
from swarm_alloc.tp.problem import MAX_VALUE, BalancedProblem, balance

Floats = NDArray[np.float64]
Ints = NDArray[np.int64]

_FLOAT64 = np.dtype(np.float64)
#: Σ value² ≤ this proves every |value| < MAX_VALUE: each square is at most the sum, and the 1 % margin covers
#: the sum's rounding (relative error ≤ size·2⁻⁵³).  NaN and ±inf make the sum NaN or inf and fail it.
SQUARES_BOUND = 0.99 * MAX_VALUE**2
#: up to this many cells the range check is one ``vdot`` (a single pass); above, a min and a max — BLAS runs a
#: long dot product on threads that then spin beside the assignment (+40 % CPU at 1000×1000)
VDOT_CELLS = 4096


def _all_ones(amounts: object, size: int) -> bool:
    """Whether ``amounts`` is certainly a numeric (size,) array of ones; False leaves it to the full check."""
    if type(amounts) is not np.ndarray or amounts.shape != (size,) or amounts.dtype.kind not in "biuf":
        return False
    if size <= 256:
        ones: int = amounts.tolist().count(1.0)  # a list's count: the cheapest exact test at this size
        return ones == size
    return bool(np.minimum.reduce(amounts) == 1.0 == np.maximum.reduce(amounts))


_ROW_STARTS: dict[tuple[int, int], Ints] = {}


def _row_starts(m: int, n: int) -> Ints:
    """[0, n, 2n, …, (m − 1)·n], kept for the last few shapes (an array op is cheaper than a scalar one)."""
    starts = _ROW_STARTS.get((m, n))
    if starts is None:
        if len(_ROW_STARTS) >= 32:
            _ROW_STARTS.clear()
        starts = _ROW_STARTS[m, n] = np.arange(0, m * n, n, dtype=np.intp)
    return starts


def _plain_number(dummy: object) -> bool:
    """Whether a dummy value is a Python number in [−MAX_VALUE, MAX_VALUE] (NaN fails the comparison)."""
    return (type(dummy) is float or type(dummy) is int) and -MAX_VALUE <= dummy <= MAX_VALUE


def solve_ones(
    value: object, supply: object, demand: object, maximize: bool, unserved_value: object, unmet_value: object
) -> TransportPlan | None:
    """The plan of an all-ones problem, or ``None`` when the input is not plainly one (the full path decides).

    Taken when ``value`` is a float64 (m, n) ndarray with m, n ≥ 1, ``supply`` and ``demand`` numeric ndarrays of
    ones of lengths m and n, and both dummy values Python numbers in range: then the rectangular assignment of
    ``value`` itself is the TP's optimum (the dummy's |m − n| units add a constant).  The checks of the
    full path hold here too: the amounts are exactly 1, and Σ value² ≤ :data:`SQUARES_BOUND` proves every value
    finite and in range (anything else — NaN, inf, a value near the edge — goes to the full path, which names
    it).  The potentials are computed on first access from a copy of the matrix, as the full path does.
    """
    if type(value) is not np.ndarray or value.dtype is not _FLOAT64 or value.ndim != 2:
        return None
    m, n = value.shape
    if not (m and n and _plain_number(unserved_value) and _plain_number(unmet_value)):
        return None
    if not (_all_ones(supply, m) and _all_ones(demand, n)):
        return None
    cost = np.negative(value) if maximize else value.copy()  # our own minimization matrix, kept for the potentials
    if cost.size <= VDOT_CELLS:
        if not np.vdot(cost, cost) <= SQUARES_BOUND:
            return None
    elif not -MAX_VALUE <= np.minimum.reduce(cost, axis=None) <= np.maximum.reduce(cost, axis=None) <= MAX_VALUE:
        return None
    rows, cols = linear_sum_assignment(cost)
    # the matched cells' flat indices i·n + j, one index for the flows and the objective (rows = 0…m−1 unless m > n)
    cells = cols + _row_starts(m, n) if m <= n else rows * n + cols
    flows = np.zeros((m, n), dtype=np.int64)
    flows.put(cells, 1)
    objective = math.fsum(value.take(cells).tolist())
    unserved = np.zeros(m, dtype=np.int64)
    unmet = np.zeros(n, dtype=np.int64)
    if m > n:
        unserved += 1
        unserved[rows] = 0
        objective += float(unserved_value) * (m - n)  # type: ignore[arg-type]
    elif n > m:
        unmet += 1
        unmet[cols] = 0
        objective += float(unmet_value) * (n - m)  # type: ignore[arg-type]

    def potentials() -> Potentials:
        problem = balance(np.negative(cost) if maximize else cost, np.ones(m), np.ones(n), maximize,
                          unserved_value, unmet_value)  # type: ignore[arg-type]
        full = np.zeros(problem.cost.shape)
        full[:m, :n] = flows
        if problem.dummy_col:
            full[:m, n] = unserved
        if problem.dummy_row:
            full[m, :n] = unmet
        return problem.caller_potentials(*potentials_from_plan(problem.cost, full))

    return lazy_plan(flows, objective + 0.0, "assignment", unserved, unmet, maximize, potentials)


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
