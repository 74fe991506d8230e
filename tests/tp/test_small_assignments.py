"""The all-ones hot path of ``solve_transport`` (:func:`swarm_alloc.tp.assignment.solve_ones`): the same plans,
certificates and error messages as the full path, and amounts too large for float64 refused by name and index."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from swarm_alloc import InvalidProblemError, TransportPlan, TransportSolver, solve_transport
from swarm_alloc.tp.assignment import VDOT_CELLS, solve_ones
from swarm_alloc.tp.problem import MAX_VALUE


def certify(plan: TransportPlan, value: NDArray[np.float64], maximize: bool, unserved: float, unmet: float) -> None:
    """Feasible, every unit of the smaller side shipped, objective as stated, and the dual certificate."""
    m, n = value.shape
    x = plan.flows
    assert x.dtype == np.int64 and x.shape == (m, n) and set(np.unique(x)) <= {0, 1}
    np.testing.assert_array_equal(x.sum(axis=1) + plan.unserved_supply, np.ones(m))
    np.testing.assert_array_equal(x.sum(axis=0) + plan.unmet_demand, np.ones(n))
    assert x.sum() == min(m, n)
    expected = (value * x).sum() + unserved * plan.unserved_supply.sum() + unmet * plan.unmet_demand.sum()
    assert plan.objective == pytest.approx(expected, rel=1e-12, abs=1e-9)
    slack = plan.row_potentials[:, None] + plan.col_potentials[None, :] - value
    slack = slack if maximize else -slack
    assert (slack >= -1e-7).all() and (np.abs(slack[x > 0]) <= 1e-7).all()


@pytest.mark.parametrize("shape", [(1, 1), (2, 2), (10, 10), (7, 12), (12, 7), (70, 70), (40, 130)])
@pytest.mark.parametrize("maximize", [True, False])
def test_the_hot_path_finds_the_optimum_with_its_certificate(shape: tuple[int, int], maximize: bool) -> None:
    rng = np.random.default_rng(shape[0] * 1000 + shape[1])
    for trial in range(3):
        value = rng.uniform(-10, 10, shape)
        if trial == 1:
            value = np.round(value)  # ties
        unserved, unmet = (0.0, 0.0) if trial == 0 else (float(rng.uniform(-5, 5)), int(rng.integers(-5, 5)))
        ones_m, ones_n = np.ones(shape[0]), np.ones(shape[1])
        plan = solve_ones(value, ones_m, ones_n, maximize, unserved, unmet)
        assert plan is not None and plan.method == "assignment"
        reference = solve_transport(
            value,
            ones_m.tolist(),
            ones_n.tolist(),
            maximize=maximize,
            method="highs",
            unserved_value=unserved,
            unmet_value=unmet,
        )
        assert plan.objective == pytest.approx(reference.objective, rel=1e-12, abs=1e-9)
        certify(plan, value, maximize, unserved, unmet)
        public = solve_transport(value, ones_m, ones_n, maximize=maximize, unserved_value=unserved, unmet_value=unmet)
        assert public.method == "assignment" and public.flows.tolist() == plan.flows.tolist()


@pytest.mark.parametrize(
    ("value", "supply", "demand", "options"),
    [
        (np.ones((3, 3), dtype=np.float32), np.ones(3), np.ones(3), {}),  # not float64
        ([[1.0, 2.0], [3.0, 4.0]], np.ones(2), np.ones(2), {}),  # a list
        (np.ones((2, 2)), [1, 1], np.ones(2), {}),
        (np.ones((2, 2)), np.ones(2), np.array([1.0, 0.0]), {}),  # 0/1, not all ones
        (np.ones((2, 2)), np.ones(2), np.ones(2), {"unmet_value": [0.0, 1.0]}),  # a vector dummy value
        (np.ones((2, 2)), np.ones(2), np.ones(2), {"unserved_value": np.float64(1.0)}),
        (np.ones((2, 2)), np.ones(2), np.ones(2), {"unserved_value": True}),
        (np.ones((0, 0)), np.ones(0), np.ones(0), {}),
        (np.full((2, 2), 0.9 * MAX_VALUE), np.ones(2), np.ones(2), {}),  # in range, but Σ value² says "maybe not"
        (np.ones((2, 2)), np.ones(2, dtype=complex), np.ones(2), {}),
    ],
)
def test_anything_not_plainly_all_ones_is_left_to_the_full_path(
    value: object, supply: object, demand: object, options: dict[str, object]
) -> None:
    unserved, unmet = options.get("unserved_value", 0.0), options.get("unmet_value", 0.0)
    assert solve_ones(value, supply, demand, True, unserved, unmet) is None


def test_values_near_the_edge_of_the_range_are_solved_by_the_full_path() -> None:
    value = np.array([[0.9 * MAX_VALUE, 1.0], [1.0, 0.9 * MAX_VALUE]])
    plan = solve_transport(value, np.ones(2), np.ones(2))
    assert plan.method == "assignment" and plan.flows.tolist() == [[1, 0], [0, 1]]
    certify(plan, value, True, 0.0, 0.0)


@pytest.mark.parametrize("size", [3, 64, 100])  # the range check by one vdot (≤ VDOT_CELLS cells) and by pieces
@pytest.mark.parametrize(
    ("bad", "says"),
    [
        (np.nan, "expected a finite number, got nan"),
        (np.inf, "expected a finite number, got inf"),
        (-np.inf, "expected a finite number, got -inf"),
        (2e15, r"expected a number in \[-1e\+15, 1e\+15\], got 2e\+15"),
        (-1.7e308, r"expected a number in \[-1e\+15, 1e\+15\], got -1.7e\+308"),
    ],
)
@pytest.mark.parametrize("maximize", [True, False])
def test_bad_values_of_an_assignment_are_named_as_on_the_full_path(
    size: int, bad: float, says: str, maximize: bool
) -> None:
    assert (size * size <= VDOT_CELLS) == (size < 100)
    value = np.random.default_rng(size).uniform(0, 10, (size, size))
    value[size - 1, size // 2] = bad
    for method in ("auto", "assignment"):
        with pytest.raises(InvalidProblemError, match=rf"value\[{size - 1}, {size // 2}\]: {says}"):
            solve_transport(value, np.ones(size), np.ones(size), maximize=maximize, method=method)


@pytest.mark.parametrize(
    ("supply", "demand", "options", "says"),
    [
        (np.array([1.0, 0.5, 1.0]), np.ones(3), {}, r"supply\[1\]: expected an integer, got 0.5"),
        (np.ones(3), np.array([1.0, 1.0, -1.0]), {}, r"demand\[2\]: expected a non-negative integer, got -1"),
        (np.ones(3), np.array([np.nan, 1.0, 1.0]), {}, r"demand\[0\]: expected a non-negative integer, got nan"),
        (np.ones(2), np.ones(3), {}, r"supply: expected length 3"),
        (np.ones((3, 1)), np.ones(3), {}, r"supply: expected a 1-D array"),
        (np.ones(3), np.ones(3), {"unmet_value": np.nan}, r"unmet_value: expected a finite number, got nan"),
        (np.ones(3), np.ones(3), {"unserved_value": 1e16}, r"unserved_value: expected a number in"),
        (np.ones(3), np.ones(3), {"unmet_value": [0.0, 1.0]}, r"unmet_value: expected a number or shape \(3,\)"),
    ],
)
def test_bad_amounts_and_dummy_values_of_an_assignment_are_named(
    supply: object, demand: object, options: dict[str, object], says: str
) -> None:
    value = np.arange(9.0).reshape(3, 3)
    with pytest.raises(InvalidProblemError, match=says):
        solve_transport(value, supply, demand, **options)  # type: ignore[arg-type]


def test_potentials_certify_the_problem_solved_even_if_its_array_changes_afterwards() -> None:
    value = np.random.default_rng(5).uniform(0, 10, (6, 6))
    original = value.copy()
    for maximize in (True, False):
        plan = solve_transport(value, np.ones(6), np.ones(6), maximize=maximize)
        value[:] = 0.0  # the caller reuses its buffer before reading the potentials
        certify(plan, original, maximize, 0.0, 0.0)
        value[:] = original


@pytest.mark.parametrize(
    ("value", "supply", "demand", "options", "says"),
    [
        ([[1.0, 2.0]], [10**400], [1, 1], {}, r"supply\[0\]: expected a non-negative integer"),
        ([[1.0, 2.0]], [1], [1, -(10**400)], {}, r"demand\[1\]: expected a non-negative integer .* -10\*\*400"),
        ([[1.0, 2.0]], np.array([10**400], dtype=object), [1, 1], {}, r"supply\[0\]: .* 10\*\*400"),
        ([[1.0, 10**400]], [1], [1, 0], {}, r"value\[0, 1\]: expected a number in \[-1e\+15, 1e\+15\], got an int"),
        ([[1.0], [2.0]], [1, 1], [2], {"unserved_value": [0, 10**400]}, r"unserved_value\[1\]: expected a number in"),
        ([[1.0], [2.0]], [1, 1], [3], {"unmet_value": 10**5000}, r"unmet_value: .* got an integer of about 10\*\*5000"),
    ],
)
@pytest.mark.parametrize("method", ["auto", "network-simplex", "highs", "assignment", "fictitious-play"])
def test_integers_beyond_float64_are_refused_by_name_and_index(
    value: object, supply: object, demand: object, options: dict[str, object], says: str, method: str
) -> None:
    with pytest.raises(InvalidProblemError, match=says):
        solve_transport(value, supply, demand, method=method, **options)  # type: ignore[arg-type]


def test_the_warm_solver_refuses_integers_beyond_float64_by_name_and_index() -> None:
    with pytest.raises(InvalidProblemError, match=r"value\[1, 0\]: .* got an integer of about 10\*\*400"):
        TransportSolver([[1.0], [10**400]])
    with pytest.raises(InvalidProblemError, match=r"demand\[0\]: .* got an integer of about 10\*\*309"):
        TransportSolver([[1.0]]).solve([1], [10**309])


def test_plans_of_the_hot_path_own_their_flows_and_share_only_read_only_zeros() -> None:
    rng = np.random.default_rng(11)
    first = solve_transport(rng.uniform(0, 10, (5, 5)), np.ones(5), np.ones(5))
    second = solve_transport(rng.uniform(0, 10, (5, 5)), np.ones(5), np.ones(5))
    assert first.flows is not second.flows and first.flows.flags.writeable
    first.flows[:] = 0  # a caller's scribbling on its own plan's flows reaches no other plan
    assert second.flows.sum() == 5
    for zeros in (first.unserved_supply, first.unmet_demand, second.unmet_demand):
        assert zeros.tolist() == [0] * 5 and not zeros.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            zeros[0] = 1
    wide = solve_transport(rng.uniform(0, 10, (3, 5)), np.ones(3), np.ones(5))
    assert wide.unmet_demand.sum() == 2 and wide.unserved_supply.tolist() == [0, 0, 0]


@pytest.mark.parametrize("cell", [0, VDOT_CELLS - 1, VDOT_CELLS, 2 * VDOT_CELLS + 7, 120 * 120 - 1])
@pytest.mark.parametrize("bad", [np.inf, 2e15])
def test_the_range_check_of_a_large_assignment_sees_every_piece(cell: int, bad: float) -> None:
    value = np.random.default_rng(cell).uniform(-10, 10, (120, 120))
    assert solve_ones(value, np.ones(120), np.ones(120), True, 0.0, 0.0) is not None
    value.flat[cell] = bad
    assert solve_ones(value, np.ones(120), np.ones(120), True, 0.0, 0.0) is None  # the full path names it
    with pytest.raises(InvalidProblemError, match=rf"value\[{cell // 120}, {cell % 120}\]"):
        solve_transport(value, np.ones(120), np.ones(120))
