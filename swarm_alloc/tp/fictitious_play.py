r"""The seed's matrix-game route to the reduced LPP: Brown–Robinson fictitious play (approximate).

The reduced LPP (eqs. 9–13) ``max c̃ᵀx s.t. A x ≤ r, x ≥ 0`` and its dual ``min rᵀy s.t. Aᵀy ≥ c̃, y ≥ 0`` are
solved together as Dantzig's symmetric zero-sum game with the skew-symmetric matrix (N = p + q + 1)

.. math::
    G = \begin{pmatrix} 0 & A & -r \\ -A^\top & 0 & \tilde c \\ r^\top & -\tilde c^\top & 0 \end{pmatrix},

whose value is 0: a strategy z = (y, x, t) with G z ≤ 0 and t > 0 gives the optimal x/t and y/t.  Fictitious
play lets one player best-respond to the mixture of its own past choices, z̄ = counts / k; the game gap
max_i (G z̄)_i ≥ 0 shrinks roughly as k^-1/2 — slow, which is why ``solve_transport`` never picks it itself.
G is never formed: each best response adds one column of G, which for the reduced LPP touches one row or
column of the x block, three entries of the y block, or everything once (the t column).

The approximate x̃ is rebuilt by eqs. (6)–(8), then made an integral *feasible* plan by a greedy fill (largest
fractional flows first, then the most valuable free cells), and the dual y gives potentials that are made
feasible (v_j = max_i (c_ij − u_i)); Σ a u + Σ b v is then a rigorous upper bound on the optimum, and the
plan's ``duality_gap`` is that bound minus its objective.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.tp.plan import TransportPlan
from swarm_alloc.tp.problem import balance
from swarm_alloc.tp.reduced_lpp import balanced_values, rebuild_plan, reduce_problem

Floats = NDArray[np.float64]

#: default iteration cap and relative game-gap tolerance of :func:`solve_fictitious_play`
MAX_ITERATIONS = 50_000
TOLERANCE = 1e-4


@dataclass(frozen=True, eq=False)
class GameSolution:
    """Fictitious play's approximate reduced-LPP solution.

    Attributes:
        x_tilde: (m−1, n−1) approximate primal block x/t (fractional, maybe slightly infeasible).
        y: (p,) approximate dual of (10)–(12) y/t.
        game_gap: max_i (G z̄)_i of the normalized game at the end (0 at an exact solution).
        infeasibility: max over (10)–(12) of (A x̃ − r)_+ and (−x̃)_+, in units of work.
        iterations: best responses played.
    """

    x_tilde: Floats
    y: Floats
    game_gap: float
    infeasibility: float
    iterations: int


def play_reduced_lpp(
    c_tilde: Floats,
    b_ub: Floats,
    *,
    max_iterations: int = MAX_ITERATIONS,
    tolerance: float = TOLERANCE,
) -> GameSolution:
    """Fictitious play on Dantzig's game of the reduced LPP with reduced matrix ``c_tilde`` (m−1, n−1) and
    right-hand sides ``b_ub`` (p = 1 + (m−1) + (n−1)) in the row order of
    :class:`~swarm_alloc.tp.reduced_lpp.ReducedLPP`.

    Stops after ``max_iterations`` best responses or when the game gap is below ``tolerance``.
    """
    rows, cols = c_tilde.shape
    m = rows + 1
    p, q = 1 + rows + cols, rows * cols
    # normalize the game's entries to [−1, 1]: x' = x / r_scale, y' = y / c_scale
    c_scale = float(np.abs(c_tilde).max(initial=0.0)) or 1.0
    r_scale = float(np.abs(b_ub).max(initial=0.0)) or 1.0
    c = c_tilde.ravel() / c_scale
    r = b_ub / r_scale
    s = np.zeros(p + q + 1)  # G @ counts
    s_y = s[:p]
    s_x = s[p : p + q]
    s_block = s_x.reshape(rows, cols)
    counts = np.zeros(p + q + 1)
    k = 0
    gap = np.inf
    t_index = p + q
    for k in range(1, max_iterations + 1):
        best = int(s.argmax())
        counts[best] += 1.0
        if best < p:  # a dual row: s += G[:, best] = (0, −A[best]ᵀ, r_best)
            if best == 0:
                s_x += 1.0  # row (10) of A is all −1
            elif best < m:
                s_block[best - 1] -= 1.0
            else:
                s_block[:, best - m] -= 1.0
            s[t_index] += r[best]
        elif best < t_index:  # a primal cell: s += (A[:, v], 0, −c_v)
            i, j = divmod(best - p, cols)
            s_y[0] -= 1.0
            s_y[1 + i] += 1.0
            s_y[m + j] += 1.0
            s[t_index] -= c[best - p]
        else:  # t: s += (−r, c, 0)
            s_y -= r
            s_x += c
        if k % 64 == 0:
            gap = float(s.max()) / k
            if gap <= tolerance:
                break
    gap = float(s.max()) / max(k, 1)
    t = counts[t_index]
    if t > 0:
        x_tilde = counts[p : p + q].reshape(rows, cols) / t * r_scale
        y = counts[:p] / t * c_scale
    else:
        x_tilde = np.zeros((rows, cols))
        y = np.zeros(p)
    a_ub_x = np.concatenate([[-x_tilde.sum()], x_tilde.sum(axis=1), x_tilde.sum(axis=0)])
    infeasibility = float(max(0.0, (a_ub_x - b_ub).max(initial=0.0), (-x_tilde).max(initial=0.0)))
    return GameSolution(x_tilde, y, gap, infeasibility, k)


def round_to_plan(fractional: Floats, values: Floats, supply: Floats, demand: Floats) -> NDArray[np.int64]:
    """An integral plan meeting ``supply`` and ``demand`` (balanced) exactly, close to ``fractional`` (m, n).

    Greedy: cells in decreasing order of their fractional flow take ⌊flow⌋ as far as the residuals allow; the
    residual supply then goes to the most valuable cells with residual demand.
    """
    m, n = values.shape
    x = np.zeros((m, n), dtype=np.int64)
    left_a = supply.astype(np.int64).copy()
    left_b = demand.astype(np.int64).copy()
    floors = np.floor(np.clip(fractional, 0.0, None) + 1e-9).astype(np.int64)
    for cell in np.argsort(-fractional, axis=None, kind="stable").tolist():
        i, j = divmod(cell, n)
        take = min(int(floors[i, j]), int(left_a[i]), int(left_b[j]))
        if take > 0:
            x[i, j] += take
            left_a[i] -= take
            left_b[j] -= take
    if left_a.any():
        for cell in np.argsort(-values, axis=None, kind="stable").tolist():
            i, j = divmod(cell, n)
            take = min(int(left_a[i]), int(left_b[j]))
            if take > 0:
                x[i, j] += take
                left_a[i] -= take
                left_b[j] -= take
    return x


def solve_fictitious_play(
    value: ArrayLike,
    supply: ArrayLike,
    demand: ArrayLike,
    *,
    maximize: bool = True,
    unserved_value: ArrayLike = 0.0,
    unmet_value: ArrayLike = 0.0,
    max_iterations: int = MAX_ITERATIONS,
    tolerance: float = TOLERANCE,
) -> TransportPlan:
    """The TP by the seed's route: balance, reduce (eqs. 6–12), play the game, rebuild and round.

    Returns a feasible integral plan with ``method="fictitious-play"``, its ``duality_gap`` (a rigorous bound
    on how far its objective is from the optimum, in objective units), ``iterations``, and feasible potentials
    (u_i + v_j ≥ c_ij for a maximization; complementary slackness only approximately).
    """
    problem = balance(value, supply, demand, maximize, unserved_value, unmet_value)
    m, n = problem.m, problem.n
    rows, cols = problem.cost.shape
    values = balanced_values(problem)  # to maximize; = caller's value + shift (max) or shift − value (min)
    a, b = problem.supply, problem.demand
    if rows == 0 or cols == 0 or problem.total == 0:
        game = GameSolution(np.zeros((max(rows - 1, 0), max(cols - 1, 0))), np.zeros(0), 0.0, 0.0, 0)
        flows = np.zeros((rows, cols))
        if rows and cols:
            flows = rebuild_plan(game.x_tilde, a, b)
    else:
        reduced = reduce_problem(values, a, b)
        if reduced.c_tilde.size:
            game = play_reduced_lpp(reduced.c_tilde, reduced.b_ub, max_iterations=max_iterations, tolerance=tolerance)
        else:
            game = GameSolution(reduced.c_tilde.copy(), np.zeros(reduced.b_ub.size), 0.0, 0.0, 0)
        flows = rebuild_plan(game.x_tilde, a, b)
    x = round_to_plan(flows, values, a, b) if rows and cols else np.zeros((rows, cols), dtype=np.int64)
    u, v = _potentials_from_dual(values, game.y)
    bound = float(u @ a + v @ b)
    balanced_objective = float((values * x).sum())
    shift_total = problem.shift * problem.total
    if maximize:
        objective = balanced_objective - shift_total
        row_potentials, col_potentials = u[:m] - problem.shift, v[:n]
    else:
        objective = shift_total - balanced_objective
        row_potentials, col_potentials = problem.shift - u[:m], -v[:n]
    unserved = x[:m, n].copy() if problem.dummy_col else np.zeros(m, dtype=np.int64)
    unmet = x[m, :n].copy() if problem.dummy_row else np.zeros(n, dtype=np.int64)
    return TransportPlan(
        np.ascontiguousarray(x[:m, :n]),
        objective + 0.0,  # never −0.0
        np.ascontiguousarray(row_potentials),
        np.ascontiguousarray(col_potentials),
        "fictitious-play",
        unserved,
        unmet,
        maximize,
        max(0.0, bound - balanced_objective),
        game.iterations,
    )


def _potentials_from_dual(values: Floats, y: Floats) -> tuple[Floats, Floats]:
    """TP potentials (u, v) with u_i + v_j ≥ values_ij from the reduced LPP's dual y (maybe approximate).

    With u_1 = 0, complementary slackness of the reduced LPP gives v_1 = y_0 + c_11, u_i = y_i + c_i1 − v_1,
    v_j = y_j + c_1j; then v_j = max(v_j, max_i (c_ij − u_i)) makes them feasible.
    """
    rows, cols = values.shape
    u = np.zeros(rows)
    v = np.zeros(cols)
    if rows == 0 or cols == 0:
        return u, v
    if y.size == 1 + (rows - 1) + (cols - 1):
        v[0] = y[0] + values[0, 0]
        u[1:] = y[1:rows] + values[1:, 0] - v[0]
        v[1:] = y[rows:] + values[0, 1:]
    v = np.maximum(v, (values - u[:, None]).max(axis=0))
    return u, v
