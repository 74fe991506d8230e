r"""The reduced linear program of a transportation problem (seed eqs. 6–13).

Expressing the first row and column of a balanced plan X (m×n) through the other cells,

.. math::
    x_{11} = a_1 - \sum_{j\ge2} b_j + \sum_{i,j\ge2} x_{ij}, \quad
    x_{i1} = a_i - \sum_{j\ge2} x_{ij}, \quad
    x_{1j} = b_j - \sum_{i\ge2} x_{ij}                                            \qquad (6)–(8)

turns the TP into an LP over the (m−1)×(n−1) block x̃ alone:

.. math::
    L(X) = K + \sum_{i,j\ge2} \tilde c_{ij} x_{ij},\quad
    \tilde c_{ij} = c_{11} - c_{i1} - c_{1j} + c_{ij}                              \qquad (9)

subject to x_11 ≥ 0 (10), x_i1 ≥ 0 (11), x_1j ≥ 0 (12) written as ``A x̃ ≤ r`` and x̃ ≥ 0, maximized (13).
The seed's eq. (9) leaves out the constant K = c_11 (a_1 − Σ_{j≥2} b_j) + Σ_{i≥2} c_i1 a_i + Σ_{j≥2} c_1j b_j,
which no plan changes.  Every vertex of (10)–(12) is integral (it is the image of a TP vertex under an integral
affine map with an integral inverse), so a simplex solution rebuilds to an integral TP plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp.problem import BalancedProblem, balance

Floats = NDArray[np.float64]


def reduced_matrix(value: ArrayLike) -> Floats:
    """c̃ (eq. 9): (m−1, n−1) with c̃_ij = c_11 − c_i1 − c_1j + c_ij; empty when m or n is 1.

    >>> reduced_matrix([[1.0, 2.0, 4.0], [3.0, 7.0, 5.0]]).tolist()
    [[3.0, -1.0]]
    """
    c = np.asarray(value, dtype=np.float64)
    if c.ndim != 2 or 0 in c.shape:
        raise InvalidProblemError(f"value: expected a non-empty 2-D array, got shape {c.shape}")
    reduced: Floats = c[0, 0] - c[1:, :1] - c[:1, 1:] + c[1:, 1:]
    return reduced


@dataclass(frozen=True, eq=False)
class ReducedLPP:
    """max K + Σ c̃·x̃ subject to ``A_ub @ x̃.ravel() ≤ b_ub`` (eqs. 10–12, in this row order) and x̃ ≥ 0.

    Attributes:
        c_tilde: (m−1, n−1) reduced matrix (eq. 9).
        constant: K, the part of L(X) fixed by a, b and the first row and column of C.
        a_ub: (1 + (m−1) + (n−1), (m−1)(n−1)) constraint matrix: row 0 is (10), rows 1…m−1 are (11),
            the rest (12).
        b_ub: right-hand sides: a_1 − Σ_{j≥2} b_j (after moving it: Σ_{j≥2} b_j − a_1 − Σ x̃ ≤ 0), a_i, b_j.
        supply: (m,) the balanced supply; demand: (n,) the balanced demand.
    """

    c_tilde: Floats
    constant: float
    a_ub: Floats
    b_ub: Floats
    supply: Floats
    demand: Floats


def reduce_problem(value: ArrayLike, supply: ArrayLike, demand: ArrayLike) -> ReducedLPP:
    """The reduced LPP (9)–(12) of a **balanced** TP with values ``value`` (m, n), to be maximized."""
    c = np.asarray(value, dtype=np.float64)
    a = np.asarray(supply, dtype=np.float64)
    b = np.asarray(demand, dtype=np.float64)
    if c.ndim != 2 or 0 in c.shape or c.shape != (a.size, b.size):
        raise InvalidProblemError(f"value: expected shape (len(supply), len(demand)) non-empty, got {c.shape}")
    if a.sum() != b.sum():
        raise InvalidProblemError(
            f"supply: expected a balanced problem (Σ supply = Σ demand), got {a.sum()} ≠ {b.sum()}"
        )
    m, n = c.shape
    c_tilde = reduced_matrix(c)
    constant = float(c[0, 0] * (a[0] - b[1:].sum()) + c[1:, 0] @ a[1:] + c[0, 1:] @ b[1:])
    q = (m - 1) * (n - 1)
    a_ub = np.zeros((1 + (m - 1) + (n - 1), q))
    a_ub[0] = -1.0  # (10): Σ_{j≥2} b_j − a_1 − Σ x̃ ≤ 0
    cells = np.arange(q).reshape(m - 1, n - 1)
    for i in range(m - 1):
        a_ub[1 + i, cells[i]] = 1.0  # (11): Σ_j x̃_ij ≤ a_i
    for j in range(n - 1):
        a_ub[m + j, cells[:, j]] = 1.0  # (12): Σ_i x̃_ij ≤ b_j
    b_ub = np.concatenate([[a[0] - b[1:].sum()], a[1:], b[1:]])
    return ReducedLPP(c_tilde, constant, a_ub, b_ub, a, b)


def rebuild_plan(x_tilde: ArrayLike, supply: ArrayLike, demand: ArrayLike) -> Floats:
    """The full (m, n) plan from its (m−1, n−1) block by eqs. (6)–(8) (float; integral when x̃ is)."""
    xt = np.asarray(x_tilde, dtype=np.float64)
    a = np.asarray(supply, dtype=np.float64)
    b = np.asarray(demand, dtype=np.float64)
    m, n = a.size, b.size
    if xt.shape != (m - 1, n - 1):
        raise InvalidProblemError(f"x_tilde: expected shape {(m - 1, n - 1)}, got {xt.shape}")
    x = np.empty((m, n))
    x[1:, 1:] = xt
    # (7) x_i1 = a_i − Σ_{j≥2} x_ij
    x[1:, 0] = a[1:] - xt.sum(axis=1)
    # (8) x_1j = b_j − Σ_{i≥2} x_ij
    x[0, 1:] = b[1:] - xt.sum(axis=0)
    # (6) x_11 = a_1 − Σ_{j≥2} b_j + Σ_{i,j≥2} x_ij
    x[0, 0] = a[0] - b[1:].sum() + xt.sum()
    return x


def solve_reduced_lpp(reduced: ReducedLPP) -> Floats:
    """Solve (9)–(13) by the HiGHS simplex; returns the integral vertex x̃ (m−1, n−1)."""
    from scipy.optimize import linprog

    shape = reduced.c_tilde.shape
    if reduced.c_tilde.size == 0:
        return np.zeros(shape)
    result = linprog(
        -reduced.c_tilde.ravel(), A_ub=reduced.a_ub, b_ub=reduced.b_ub, bounds=(0, None), method="highs-ds"
    )
    if result.status != 0:
        raise InvalidProblemError(f"reduced LPP: expected a solvable problem, got: {result.message}")
    x_tilde: Floats = np.rint(np.asarray(result.x, dtype=np.float64)).reshape(shape)
    return x_tilde


@dataclass(frozen=True, eq=False)
class ReducedSolution:
    """A TP solved through its reduced LPP.

    ``flows`` (m, n) and ``objective`` are the caller's (dummy stripped); ``x_tilde`` is the block solved for,
    of the balanced problem (the dummy row or column included, as the last one).
    """

    flows: NDArray[np.int64]
    x_tilde: NDArray[np.int64]
    objective: float
    unserved_supply: NDArray[np.int64]
    unmet_demand: NDArray[np.int64]


def solve_via_reduced_lpp(
    value: ArrayLike,
    supply: ArrayLike,
    demand: ArrayLike,
    *,
    maximize: bool = True,
    unserved_value: ArrayLike = 0.0,
    unmet_value: ArrayLike = 0.0,
) -> ReducedSolution:
    """Solve a TP the seed's way: balance it, reduce it (9)–(12), solve the LPP, rebuild the plan (6)–(8).

    Same arguments and checks as :func:`~swarm_alloc.solve_transport`; the objective equals its.
    """
    problem = balance(value, supply, demand, maximize, unserved_value, unmet_value)
    m, n = problem.m, problem.n
    if 0 in problem.cost.shape:
        raise InvalidProblemError(f"value: expected a problem with at least one row and column, got shape {(m, n)}")
    values = balanced_values(problem)
    reduced = reduce_problem(values, problem.supply, problem.demand)
    x_tilde = solve_reduced_lpp(reduced)
    full = np.rint(rebuild_plan(x_tilde, problem.supply, problem.demand)).astype(np.int64)
    # (9) on the balanced values (−cost), then back to the caller's values: −cost = value − shift per unit
    balanced_objective = reduced.constant + float((reduced.c_tilde * x_tilde).sum())
    if maximize:
        objective = balanced_objective - problem.shift * problem.total
    else:
        objective = problem.shift * problem.total - balanced_objective
    unserved = full[:m, n].copy() if problem.dummy_col else np.zeros(m, dtype=np.int64)
    unmet = full[m, :n].copy() if problem.dummy_row else np.zeros(n, dtype=np.int64)
    flows = np.ascontiguousarray(full[:m, :n])
    return ReducedSolution(flows, x_tilde.astype(np.int64), objective, unserved, unmet)


def balanced_values(problem: BalancedProblem) -> Floats:
    """The values to maximize of a balanced problem, dummy included (``−cost``; the shift changes no plan)."""
    return np.negative(problem.cost)
