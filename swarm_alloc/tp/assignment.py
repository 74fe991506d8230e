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

from swarm_alloc.tp.plan import Potentials, TransportPlan
from swarm_alloc.tp.potentials import potentials_from_plan
from swarm_alloc.tp.problem import MAX_VALUE, BalancedProblem, balance

Floats = NDArray[np.float64]
Ints = NDArray[np.int64]

_FLOAT64 = np.dtype(np.float64)
#: Σ value² ≤ this proves every |value| < MAX_VALUE: each square is at most the sum, and the 1 % margin covers
#: the sum's rounding (relative error ≤ size·2⁻⁵³).  NaN and ±inf make the sum NaN or inf and fail it.
SQUARES_BOUND = 0.99 * MAX_VALUE**2
#: the range check is one ``vdot`` per this many cells (a single pass): BLAS runs a longer dot product on threads
#: that then spin beside the assignment (+40 % CPU at 1000×1000; 40 000 cells took 2.6 ms instead of 10 µs)
VDOT_CELLS = 4096


_NDARRAY = np.ndarray
_vdot = np.vdot
_zeros = np.zeros
_NEW = object.__new__
_SET = object.__setattr__
_INT64 = np.int64
#: the bytes of one float64 1.0 in this machine's order: an all-ones float64 vector's bytes are this, repeated
_ONE = np.ones(1).tobytes()


def _all_ones(amounts: object, size: int) -> bool:
    """Whether ``amounts`` is certainly a numeric (size,) array of ones; False leaves it to the full check."""
    if type(amounts) is not _NDARRAY or amounts.shape != (size,):
        return False
    if amounts.dtype is _FLOAT64:
        return amounts.tobytes() == _ONE * size  # 1.0 has one bit pattern: exact, and one memcmp
    if amounts.dtype.kind not in "biuf":
        return False
    if size <= 256:
        ones: int = amounts.tolist().count(1.0)  # a list's count: the cheapest exact test at this size
        return ones == size
    return bool(np.minimum.reduce(amounts) == 1.0 == np.maximum.reduce(amounts))


def _plain_number(dummy: object) -> bool:
    """Whether a dummy value is a Python float or int in [−MAX_VALUE, MAX_VALUE] (NaN fails the comparison)."""
    return (type(dummy) is float or type(dummy) is int) and -MAX_VALUE <= dummy <= MAX_VALUE


#: (n, maximize) → (the n×n int64 identity, read-only; the attributes every n×n plan of that sense shares) for
#: the last few sizes of square assignments of at most VDOT_CELLS cells
_LAYOUTS: dict[tuple[int, bool], tuple[Ints, dict[str, object]]] = {}


def _layout(n: int, maximize: bool) -> tuple[Ints, dict[str, object]]:
    """The n×n int64 identity (read-only: every n×n plan takes its flows' rows from it), and the attributes of an
    n×n plan but its flows, objective and potentials' source — its all-zero unserved supply and unmet demand one
    read-only array, the same for every plan of the size."""
    layout = _LAYOUTS.get((n, maximize))
    if layout is None:
        if len(_LAYOUTS) >= 32:
            _LAYOUTS.clear()
        eye, zeros = np.eye(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        eye.setflags(write=False)
        zeros.setflags(write=False)
        shared: dict[str, object] = {
            "method": "assignment", "unserved_supply": zeros, "unmet_demand": zeros, "maximize": maximize,
            "duality_gap": 0.0, "iterations": 0, "_potentials": None,
        }  # fmt: skip
        layout = _LAYOUTS[n, maximize] = (eye, shared)
    return layout


def solve_ones(
    value: object, supply: object, demand: object, maximize: bool, unserved_value: object, unmet_value: object
) -> TransportPlan | None:
    """The plan of an all-ones problem, or ``None`` when the input is not plainly one (the full path decides).

    Taken when ``value`` is a float64 (m, n) ndarray with m, n ≥ 1, ``supply`` and ``demand`` numeric ndarrays of
    ones of lengths m and n, and both dummy values Python numbers in range: then the rectangular assignment of
    ``value`` itself is the TP's optimum (the dummy's |m − n| units add a constant).  The checks of the
    full path hold here too: the amounts are exactly 1, and Σ value² ≤ :data:`SQUARES_BOUND` proves every value
    finite and in range (anything else — NaN, inf, a value near the edge — goes to the full path, which names
    it).  The potentials are computed on first access from a copy of the matrix's bytes taken now, as the full
    path keeps its own matrix.  At 10×10 every step costs about as much as one array call (0.2–0.5 µs), the
    assignment itself ≈ 2 µs: the steps are as few as the checks and the plan allow.
    """
    if type(value) is not _NDARRAY or value.dtype is not _FLOAT64 or value.ndim != 2:
        return None
    m, n = value.shape
    if not m or not n:
        return None
    # the dummy values: plain numbers in range (NaN fails the comparison)
    if type(unserved_value) is not float or type(unmet_value) is not float:
        if not (_plain_number(unserved_value) and _plain_number(unmet_value)):
            return None
    elif not (-MAX_VALUE <= unserved_value <= MAX_VALUE and -MAX_VALUE <= unmet_value <= MAX_VALUE):
        return None
    # amounts: float64 vectors of ones (the bytes of m ones: exact, one memcmp), else the general test
    ones = _ONE * m
    plain = type(supply) is _NDARRAY and supply.dtype is _FLOAT64 and supply.ndim == 1 and supply.tobytes() == ones
    if not plain and not _all_ones(supply, m):
        return None
    if n != m:
        ones = _ONE * n
    plain = type(demand) is _NDARRAY and demand.dtype is _FLOAT64 and demand.ndim == 1 and demand.tobytes() == ones
    if not plain and not _all_ones(demand, n):
        return None
    size = m * n
    if size <= VDOT_CELLS:
        if not _vdot(value, value) <= SQUARES_BOUND:
            return None
    else:  # in pieces of VDOT_CELLS, each one BLAS call on one thread (a third of a min and a max at 100×100)
        flat = value.ravel()  # a view (a copy if the caller's matrix is not C-contiguous)
        for start in range(0, size, VDOT_CELLS):
            piece = flat[start : start + VDOT_CELLS]
            if not _vdot(piece, piece) <= SQUARES_BOUND:
                return None
    # the problem as solved, kept for the potentials (a caller may reuse its array): small, its bytes (scipy negates
    # a copy of its own for a maximization); large, our own minimization matrix (one copy of the matrix, not two)
    if size <= VDOT_CELLS:
        copy: bytes | Floats = value.tobytes()
        rows, cols = linear_sum_assignment(value, maximize)
    else:
        copy = np.negative(value) if maximize else value.copy()
        rows, cols = linear_sum_assignment(copy)
    if m == n and size <= VDOT_CELLS:  # the common small case: every attribute but three made once per size
        eye, shared = _LAYOUTS.get((n, maximize)) or _layout(n, maximize)
        flows: NDArray[np.int64] = eye.take(cols, 0)  # row i: the unit vector of column cols[i]
        state = shared.copy()
        state["flows"] = flows
        state["objective"] = float(_vdot(flows, value)) + 0.0  # Σ value·flows: the m matched values, by BLAS
        zeros = shared["unserved_supply"]
        state["_source"] = (_ones_potentials, copy, flows, zeros, zeros, maximize, unserved_value, unmet_value)
        plan: TransportPlan = _NEW(TransportPlan)
        _SET(plan, "__dict__", state)
        return plan
    # the matched cells' flat indices i·n + j (rows = 0…m−1 unless m > n)
    cells = cols + np.arange(0, m * n, n) if m <= n else rows * n + cols
    flows = _zeros((m, n), _INT64)
    flows.put(cells, 1)
    objective = math.fsum(value.take(cells).tolist())
    unserved, unmet = _zeros(m, _INT64), _zeros(n, _INT64)
    if m > n:
        unserved += 1
        unserved[rows] = 0
        objective += float(unserved_value) * (m - n)  # type: ignore[arg-type]
    elif n > m:
        unmet += 1
        unmet[cols] = 0
        objective += float(unmet_value) * (n - m)  # type: ignore[arg-type]
    plan = _NEW(TransportPlan)
    _SET(plan, "__dict__", {
        "flows": flows, "objective": objective + 0.0, "method": "assignment", "unserved_supply": unserved,
        "unmet_demand": unmet, "maximize": maximize, "duality_gap": 0.0, "iterations": 0, "_potentials": None,
        "_source": (_ones_potentials, copy, flows, unserved, unmet, maximize, unserved_value, unmet_value),
    })  # fmt: skip
    return plan


def _ones_potentials(
    copy: bytes | Floats,
    flows: NDArray[np.int64],
    unserved: NDArray[np.int64],
    unmet: NDArray[np.int64],
    maximize: bool,
    unserved_value: float,
    unmet_value: float,
) -> Potentials:
    """The caller's potentials of a :func:`solve_ones` plan, from the ``copy`` :func:`solve_ones` kept: the value
    matrix's bytes (small), or its own minimization matrix (m, n)."""
    m, n = flows.shape
    if isinstance(copy, bytes):
        value = np.frombuffer(copy, dtype=np.float64).reshape(m, n)
    else:
        value = np.negative(copy) if maximize else copy
    problem = balance(value, np.ones(m), np.ones(n), maximize, unserved_value, unmet_value)
    full = np.zeros(problem.cost.shape)
    full[:m, :n] = flows
    if problem.dummy_col:
        full[:m, n] = unserved
    if problem.dummy_row:
        full[m, :n] = unmet
    return problem.caller_potentials(*potentials_from_plan(problem.cost, full))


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
