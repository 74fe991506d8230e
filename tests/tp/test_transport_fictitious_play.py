"""Fictitious play (the seed's matrix-game route): feasible integral plans, a rigorous gap, honest reporting."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc import solve_transport
from swarm_alloc.tp.fictitious_play import play_reduced_lpp, round_to_plan, solve_fictitious_play
from swarm_alloc.tp.reduced_lpp import reduce_problem


def problem(seed: int, m: int, n: int, balanced: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    value = rng.uniform(0, 10, (m, n))
    supply = rng.integers(1, 10, m).astype(float)
    if balanced:
        demand = np.bincount(rng.integers(0, n, int(supply.sum())), minlength=n).astype(float)
    else:
        demand = rng.integers(0, 10, n).astype(float)
    return value, supply, demand


@pytest.mark.parametrize("maximize", [True, False])
@pytest.mark.parametrize(("m", "n", "balanced"), [(2, 3, True), (3, 4, False), (5, 6, True), (4, 2, False)])
def test_plan_is_feasible_integral_and_within_its_gap(m: int, n: int, balanced: bool, maximize: bool) -> None:
    value, supply, demand = problem(m * 10 + n, m, n, balanced)
    exact = solve_transport(value, supply, demand, maximize=maximize)
    fp = solve_transport(value, supply, demand, maximize=maximize, method="fictitious-play")
    assert fp.method == "fictitious-play" and not fp.exact and fp.iterations > 0
    x = fp.flows
    assert x.dtype == np.int64 and (x >= 0).all()
    np.testing.assert_array_equal(x.sum(axis=1) + fp.unserved_supply, supply)
    np.testing.assert_array_equal(x.sum(axis=0) + fp.unmet_demand, demand)
    assert fp.objective == pytest.approx((value * x).sum())
    tol = 1e-9 * (1 + abs(exact.objective))
    if maximize:
        assert fp.objective <= exact.objective + tol
        assert exact.objective <= fp.objective + fp.duality_gap + tol
        assert (fp.row_potentials[:, None] + fp.col_potentials[None, :] >= value - 1e-9).all()
    else:
        assert fp.objective >= exact.objective - tol
        assert exact.objective >= fp.objective - fp.duality_gap - tol
        assert (fp.row_potentials[:, None] + fp.col_potentials[None, :] <= value + 1e-9).all()


def test_more_iterations_shrink_the_game_gap() -> None:
    value, supply, demand = problem(1, 4, 5)
    reduced = reduce_problem(value, supply, demand)
    short = play_reduced_lpp(reduced.c_tilde, reduced.b_ub, max_iterations=500, tolerance=0.0)
    long = play_reduced_lpp(reduced.c_tilde, reduced.b_ub, max_iterations=50_000, tolerance=0.0)
    assert short.iterations == 500 and long.iterations == 50_000
    assert long.game_gap < short.game_gap
    assert long.infeasibility <= short.infeasibility + 1e-12


def test_tolerance_stops_early() -> None:
    value, supply, demand = problem(2, 3, 3)
    plan = solve_fictitious_play(value, supply, demand, max_iterations=100_000, tolerance=0.05)
    assert plan.iterations < 100_000


def test_single_row_is_exact_without_playing() -> None:
    plan = solve_transport([[3.0, 1.0, 2.0]], [4], [1, 2, 1], method="fictitious-play")
    assert plan.flows.tolist() == [[1, 2, 1]] and plan.duality_gap == pytest.approx(0.0)
    assert plan.iterations == 0


def test_empty_problem() -> None:
    plan = solve_transport(np.zeros((0, 2)), [], [1, 1], method="fictitious-play")
    assert plan.flows.shape == (0, 2) and plan.unmet_demand.tolist() == [1, 1]


def test_rounding_meets_the_amounts_exactly() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        value, supply, demand = problem(int(rng.integers(1 << 30)), 4, 6)
        fractional = rng.normal(1.0, 2.0, (4, 6))
        x = round_to_plan(fractional, value, supply, demand)
        np.testing.assert_array_equal(x.sum(axis=1), supply)
        np.testing.assert_array_equal(x.sum(axis=0), demand)
        assert (x >= 0).all()
