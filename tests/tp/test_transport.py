"""solve_transport: the dual certificate on every solve, agreement with scipy linprog, properties, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.optimize import linprog

from swarm_alloc import InvalidProblemError, TransportPlan, TransportSolver, solve_transport

EXACT = ("network-simplex", "highs")


def check_plan(
    plan: TransportPlan,
    value: NDArray[np.float64],
    supply: NDArray[np.float64],
    demand: NDArray[np.float64],
    maximize: bool = True,
    unserved_value: float = 0.0,
    unmet_value: float = 0.0,
) -> None:
    """Feasible, integral, balanced bookkeeping, objective as stated, and the dual certificate."""
    m, n = value.shape
    x = plan.flows
    assert x.dtype == np.int64 and x.shape == (m, n)
    assert (x >= 0).all() and (plan.unserved_supply >= 0).all() and (plan.unmet_demand >= 0).all()
    np.testing.assert_array_equal(x.sum(axis=1) + plan.unserved_supply, supply)
    np.testing.assert_array_equal(x.sum(axis=0) + plan.unmet_demand, demand)
    # one side is always fully shipped
    assert plan.unserved_supply.sum() == max(0, supply.sum() - demand.sum())
    assert plan.unmet_demand.sum() == max(0, demand.sum() - supply.sum())
    expected = (value * x).sum() + unserved_value * plan.unserved_supply.sum() + unmet_value * plan.unmet_demand.sum()
    scale = 1.0 + np.abs(value).max(initial=0.0) * max(supply.sum(), 1)
    assert abs(plan.objective - expected) <= 1e-9 * scale
    u, v = plan.row_potentials, plan.col_potentials
    assert u.shape == (m,) and v.shape == (n,)
    slack = u[:, None] + v[None, :] - value
    if not maximize:
        slack = -slack
    tol = 1e-7 * (1.0 + np.abs(value).max(initial=0.0))
    assert (slack >= -tol).all(), "dual infeasible"
    assert (np.abs(slack[x > 0]) <= tol).all(), "complementary slackness violated"


def linprog_optimum(
    value: NDArray[np.float64],
    supply: NDArray[np.float64],
    demand: NDArray[np.float64],
    maximize: bool,
    unserved_value: float = 0.0,
    unmet_value: float = 0.0,
) -> float:
    """The optimum by scipy linprog on the unbalanced LP written independently (≤ constraints + shipped total)."""
    m, n = value.shape
    # variables: x (m·n), s (m) unserved, d (n) unmet
    c = np.concatenate([value.ravel(), np.full(m, unserved_value), np.full(n, unmet_value)])
    a_eq = np.zeros((m + n, m * n + m + n))
    for i in range(m):
        a_eq[i, i * n : (i + 1) * n] = 1
        a_eq[i, m * n + i] = 1
    for j in range(n):
        a_eq[m + j, j : m * n : n] = 1
        a_eq[m + j, m * n + m + j] = 1
    # the smaller side ships everything: total slack on each side fixed
    extra = np.zeros((2, m * n + m + n))
    extra[0, m * n : m * n + m] = 1
    extra[1, m * n + m :] = 1
    a_eq = np.vstack([a_eq, extra])
    b_eq = np.concatenate([supply, demand, [max(0, supply.sum() - demand.sum()), max(0, demand.sum() - supply.sum())]])
    result = linprog(-c if maximize else c, A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs-ipm")
    assert result.status == 0, result.message
    return float(-result.fun if maximize else result.fun)


def random_problem(rng: np.random.Generator) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    m, n = int(rng.integers(1, 31)), int(rng.integers(1, 31))
    value = rng.uniform(-10, 10, (m, n))
    if rng.random() < 0.3:  # ties
        value = np.round(value)
    supply = rng.integers(0, 10, m).astype(float)
    if rng.random() < 0.5:  # balanced
        total = int(supply.sum())
        demand = np.bincount(rng.integers(0, n, total), minlength=n).astype(float) if total else np.zeros(n)
    else:
        demand = rng.integers(0, 10, n).astype(float)
    if rng.random() < 0.2:  # degenerate: equal partial sums
        supply = np.full(m, 2.0)
        demand = np.full(n, 2.0 * m / n).round()
    return value, supply, demand


@pytest.mark.parametrize("seed", range(10))
def test_agrees_with_linprog_on_seeded_random_problems(seed: int) -> None:
    """600 problems (1×1 … 30×30, balanced or not, max and min, ties, zero and degenerate amounts)."""
    rng = np.random.default_rng(seed)
    for _ in range(60):
        value, supply, demand = random_problem(rng)
        maximize = bool(rng.random() < 0.5)
        expected = linprog_optimum(value, supply, demand, maximize)
        tol = 1e-6 * (1.0 + np.abs(value).max() * max(supply.sum(), 1))
        for method in ("auto", *EXACT):
            plan = solve_transport(value, supply, demand, maximize=maximize, method=method)
            check_plan(plan, value, supply, demand, maximize)
            assert abs(plan.objective - expected) <= tol, (method, plan.objective, expected)


@pytest.mark.parametrize("seed", range(3))
def test_assignments_agree_with_linprog(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    for _ in range(30):
        m, n = int(rng.integers(1, 25)), int(rng.integers(1, 25))
        value = rng.uniform(0, 10, (m, n))
        supply = (rng.random(m) < 0.8).astype(float)
        demand = (rng.random(n) < 0.8).astype(float)
        maximize = bool(rng.random() < 0.5)
        expected = linprog_optimum(value, supply, demand, maximize)
        for method in ("auto", "assignment"):
            plan = solve_transport(value, supply, demand, maximize=maximize, method=method)
            assert plan.method in ("assignment", "empty")
            check_plan(plan, value, supply, demand, maximize)
            assert abs(plan.objective - expected) <= 1e-6 * (1 + 10 * m)


def test_dummy_values_price_unserved_and_unmet_work() -> None:
    rng = np.random.default_rng(7)
    for _ in range(40):
        value, supply, demand = random_problem(rng)
        unserved, unmet = float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5))
        expected = linprog_optimum(value, supply, demand, True, unserved, unmet)
        for method in ("auto", *EXACT):
            plan = solve_transport(value, supply, demand, method=method, unserved_value=unserved, unmet_value=unmet)
            check_plan(plan, value, supply, demand, True, unserved, unmet)
            assert abs(plan.objective - expected) <= 1e-6 * (1 + 10 * supply.sum())


def test_unbalanced_reports_unserved_supply() -> None:
    plan = solve_transport([[5.0, 1.0], [1.0, 5.0], [3.0, 3.0]], [2, 2, 2], [2, 1])
    assert plan.flows.tolist() == [[2, 0], [0, 1], [0, 0]]
    assert plan.unserved_supply.tolist() == [0, 1, 2]
    assert plan.unmet_demand.tolist() == [0, 0]
    assert plan.objective == 15.0


def test_unbalanced_reports_unmet_demand() -> None:
    plan = solve_transport([[5.0, 1.0, 2.0]], [2], [1, 1, 1])
    assert plan.flows.tolist() == [[1, 0, 1]]
    assert plan.unmet_demand.tolist() == [0, 1, 0]


def test_minimization() -> None:
    plan = solve_transport([[4.0, 1.0], [2.0, 3.0]], [1, 1], [1, 1], maximize=False)
    assert plan.flows.tolist() == [[0, 1], [1, 0]]
    assert plan.objective == 3.0 and not plan.maximize


@pytest.mark.parametrize(("m", "n"), [(0, 0), (0, 3), (2, 0)])
def test_empty_dimensions_give_an_empty_plan(m: int, n: int) -> None:
    supply, demand = np.arange(1, m + 1.0), np.arange(1, n + 1.0)
    plan = solve_transport(np.zeros((m, n)), supply, demand)
    assert plan.flows.shape == (m, n) and plan.method == "empty" and plan.objective == 0.0
    assert plan.unserved_supply.tolist() == supply.tolist()
    assert plan.unmet_demand.tolist() == demand.tolist()


def test_empty_lists_are_accepted() -> None:
    plan = solve_transport([], [], [])
    assert plan.flows.shape == (0, 0) and plan.objective == 0.0
    assert str(solve_transport(np.zeros((1, 0)), [3], []).objective) == "0.0"  # not -0.0


def test_zero_amounts_give_a_zero_plan_with_a_certificate() -> None:
    value = np.array([[1.0, -2.0], [3.0, 0.5]])
    plan = solve_transport(value, [0, 0], [0, 0])
    check_plan(plan, value, np.zeros(2), np.zeros(2))
    assert plan.flows.sum() == 0


def test_integral_floats_are_accepted() -> None:
    plan = solve_transport([[1.0, 2.0]], np.array([3.0]), np.array([1.0, 2.0]))
    assert plan.flows.tolist() == [[1, 2]]


@pytest.mark.parametrize(
    ("value", "supply", "demand", "match"),
    [
        ([[1.0, 2.0]], [1, 1], [1, 1], r"supply: expected length 1"),
        ([[1.0, 2.0]], [2], [1], r"demand: expected length 2"),
        ([1.0, 2.0], [1], [1, 1], r"value: expected a 2-D array"),
        ([[1.0, np.nan]], [1], [1, 0], r"value\[0, 1\]: expected a finite number, got nan"),
        ([[1.0], [np.inf]], [1, 1], [2], r"value\[1, 0\]: expected a finite number, got inf"),
        ([[1.0, 2.0]], [-1], [1, 1], r"supply\[0\]: expected a non-negative integer, got -1"),
        ([[1.0, 2.0]], [2], [1, 1.5], r"demand\[1\]: expected an integer, got 1.5"),
        ([[1.0, 2.0]], [np.nan], [1, 1], r"supply\[0\]: expected a non-negative integer, got nan"),
        ([["a", "b"]], [1], [1, 0], r"value: expected a 2-D array of real numbers"),
        ([[1.0]], [[1]], [1], r"supply: expected a 1-D array"),
        ([[1.0]], [2.0**60], [2.0**60], r"supply: expected a total of at most 2\*\*52"),
    ],
)
def test_bad_input_raises_naming_the_argument_and_index(
    value: object, supply: object, demand: object, match: str
) -> None:
    with pytest.raises(InvalidProblemError, match=match):
        solve_transport(value, supply, demand)  # type: ignore[arg-type]


def test_invalid_problem_error_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="supply"):
        solve_transport([[1.0]], [-1], [1])


def test_unknown_method_raises() -> None:
    with pytest.raises(InvalidProblemError, match="method: expected one of auto, network-simplex"):
        solve_transport([[1.0]], [1], [1], method="simplex")


def test_assignment_method_rejects_non_unit_amounts() -> None:
    with pytest.raises(InvalidProblemError, match=r"supply\[1\]: method 'assignment' expects .* got 2"):
        solve_transport([[1.0], [2.0]], [1, 2], [3], method="assignment")


def test_bad_dummy_value_raises() -> None:
    with pytest.raises(InvalidProblemError, match=r"unserved_value: expected a number or shape \(2,\)"):
        solve_transport([[1.0], [2.0]], [1, 2], [1], unserved_value=[1.0, 2.0, 3.0])
    with pytest.raises(InvalidProblemError, match=r"unmet_value\[0\]: expected a finite number"):
        solve_transport([[1.0], [2.0]], [1, 2], [3], unmet_value=[np.nan])


def test_auto_picks_assignment_for_unit_amounts_and_network_simplex_otherwise() -> None:
    value = np.eye(3)
    assert solve_transport(value, [1, 1, 1], [1, 1, 1]).method == "assignment"
    assert solve_transport(value, [2, 1, 1], [1, 2, 1]).method == "network-simplex"


def test_large_problem_needs_more_than_pots_default_pivot_limit() -> None:
    rng = np.random.default_rng(3)
    value = rng.uniform(0, 10, (400, 400))
    supply = rng.integers(1, 10, 400).astype(float)
    demand = np.bincount(rng.integers(0, 400, int(supply.sum())), minlength=400).astype(float)
    plan = solve_transport(value, supply, demand, method="network-simplex")
    check_plan(plan, value, supply, demand)


amounts = st.lists(st.integers(0, 20), min_size=0, max_size=8)


@settings(max_examples=150, deadline=None)
@given(
    supply=amounts,
    demand=amounts,
    seed=st.integers(0, 2**32 - 1),
    maximize=st.booleans(),
    method=st.sampled_from(["auto", *EXACT]),
)
def test_every_plan_is_feasible_integral_and_certified(
    supply: list[int], demand: list[int], seed: int, maximize: bool, method: str
) -> None:
    value = np.random.default_rng(seed).integers(-5, 6, (len(supply), len(demand))).astype(float)
    a, b = np.array(supply, dtype=float), np.array(demand, dtype=float)
    plan = solve_transport(value, a, b, maximize=maximize, method=method)
    check_plan(plan, value, a, b, maximize)


def test_warm_started_solver_matches_cold_solves_after_small_changes() -> None:
    rng = np.random.default_rng(11)
    m, n = 40, 50
    value = rng.uniform(0, 10, (m, n))
    solver = TransportSolver(value)
    supply = rng.integers(5, 20, m).astype(float)
    demand = rng.integers(5, 20, n).astype(float)
    for _ in range(15):
        supply = np.maximum(0, supply + rng.integers(-1, 2, m))
        demand = np.maximum(0, demand + rng.integers(-1, 2, n))
        warm = solver.solve(supply, demand)
        cold = solve_transport(value, supply, demand)
        check_plan(warm, value, supply, demand)
        assert warm.objective == pytest.approx(cold.objective, rel=1e-12, abs=1e-9)


def test_warm_start_argument_matches_cold_solve() -> None:
    rng = np.random.default_rng(12)
    value = rng.uniform(0, 10, (20, 30))
    supply = rng.integers(1, 10, 20).astype(float)
    demand = rng.integers(1, 10, 30).astype(float)
    first = solve_transport(value, supply, demand)
    supply[3] += 4
    demand[0] = 0
    warm = solve_transport(value, supply, demand, warm_start=first)
    check_plan(warm, value, supply, demand)
    assert warm.objective == pytest.approx(solve_transport(value, supply, demand, method="highs").objective)


def test_warm_start_of_another_shape_raises() -> None:
    first = solve_transport(np.ones((2, 2)), [1, 1], [1, 1])
    with pytest.raises(InvalidProblemError, match=r"warm_start: expected a plan of shape \(3, 2\)"):
        solve_transport(np.ones((3, 2)), [1, 1, 1], [1, 1], warm_start=first)


def test_solver_handles_empty_and_zero_amounts_and_minimization() -> None:
    value = np.array([[1.0, 5.0], [4.0, 2.0]])
    solver = TransportSolver(value, maximize=False)
    zero = solver.solve([0, 0], [3, 0])
    assert zero.flows.sum() == 0 and zero.unmet_demand.tolist() == [3, 0]
    plan = solver.solve([1, 1], [1, 1])
    assert plan.objective == 3.0
    check_plan(plan, value, np.ones(2), np.ones(2), maximize=False)
    with pytest.raises(InvalidProblemError, match=r"supply: expected length 2"):
        solver.solve([1], [1, 1])


def test_solver_switches_between_balanced_and_either_dummy_with_its_potentials() -> None:
    rng = np.random.default_rng(13)
    value = rng.uniform(-3, 10, (12, 9))
    solver = TransportSolver(value, unserved_value=-1.0, unmet_value=0.5)
    for _ in range(12):
        supply = rng.integers(0, 12, 12).astype(float)
        demand = rng.integers(0, 12, 9).astype(float)
        kind = rng.integers(3)
        if kind == 0:  # balanced
            demand = np.bincount(rng.integers(0, 9, int(supply.sum())), minlength=9).astype(float)
        warm = solver.solve(supply, demand)
        check_plan(warm, value, supply, demand, True, -1.0, 0.5)
        cold = solve_transport(value, supply, demand, method="highs", unserved_value=-1.0, unmet_value=0.5)
        assert warm.objective == pytest.approx(cold.objective, abs=1e-8)


def test_plan_is_read_only_and_pickles_with_its_potentials() -> None:
    import pickle

    value = np.array([[4.0, 1.0], [2.0, 3.0]])
    plan = solve_transport(value, [1, 1], [1, 1])  # an assignment: potentials computed lazily
    assert plan.method == "assignment"
    with pytest.raises(AttributeError, match="read-only"):
        plan.objective = 0.0  # type: ignore[misc]
    copy = pickle.loads(pickle.dumps(plan))
    assert copy.flows.tolist() == plan.flows.tolist() and copy.objective == plan.objective
    np.testing.assert_array_equal(copy.row_potentials, plan.row_potentials)
    check_plan(copy, value, np.ones(2), np.ones(2))
    assert "objective=7.0" in repr(plan)


def test_solver_keeps_its_start_across_a_new_value_matrix() -> None:
    rng = np.random.default_rng(14)
    value = rng.uniform(0, 10, (15, 20))
    solver = TransportSolver(value)
    supply = rng.integers(1, 10, 15).astype(float)
    demand = rng.integers(1, 10, 20).astype(float)
    solver.solve(supply, demand)
    for _ in range(4):
        value = value + rng.normal(0, 0.5, value.shape)  # the learner's re-estimate
        solver.set_value(value)
        plan = solver.solve(supply, demand)
        check_plan(plan, value, supply, demand)
        assert plan.objective == pytest.approx(solve_transport(value, supply, demand, method="highs").objective)
    with pytest.raises(InvalidProblemError, match=r"value: expected shape \(15, 20\), got \(15, 21\)"):
        solver.set_value(np.zeros((15, 21)))


@pytest.mark.parametrize("size", [5, 100, 300])  # the three ways amounts are read: a list, a list's count, numpy
def test_amounts_of_every_length_are_checked_and_0_1_amounts_found(size: int) -> None:
    from swarm_alloc.tp.problem import balance

    value = np.random.default_rng(size).uniform(0, 10, (size, size))
    ones = np.ones(size)
    assert balance(value, ones, ones).unit and balance(value, ones, ones).live
    some = ones.copy()
    some[size // 2] = 0.0
    problem = balance(value, some, ones)
    assert problem.unit and not problem.live and problem.total == size
    more = ones.copy()
    more[size - 1] = 2.0
    assert not balance(value, more, more).unit
    assert solve_transport(value, more, more).method == "network-simplex"
    for bad, message in ((np.nan, "a non-negative integer, got nan"), (-1.0, "a non-negative integer, got -1"),
                         (0.5, "an integer, got 0.5")):
        wrong = ones.copy()
        wrong[size - 2] = bad
        with pytest.raises(InvalidProblemError, match=rf"demand\[{size - 2}\]: expected {message}"):
            solve_transport(value, ones, wrong)


@pytest.mark.parametrize("seed", range(4))
def test_the_unchecked_path_gives_solve_transports_plan_ties_included(seed: int) -> None:
    """plan_flows (the learners' inner loop) is solve_transport(...).flows: balanced or either dummy, zero rows and
    columns, assignments and empty sides, and integer values full of ties."""
    from swarm_alloc.tp.solver import plan_flows

    rng = np.random.default_rng(seed)
    for t in range(500):
        m, n = int(rng.integers(1, 7)), int(rng.integers(1, 12))
        value = rng.integers(-3, 4, (m, n)).astype(float) if t % 2 else rng.normal(size=(m, n))
        supply = rng.integers(0, rng.integers(1, 6), m)
        demand = rng.integers(0, rng.integers(1, 6), n)
        flows = plan_flows(value, supply, demand)
        assert flows.dtype == np.int64
        np.testing.assert_array_equal(flows, solve_transport(value, supply, demand).flows)
