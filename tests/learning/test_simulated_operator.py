"""The simulated operator: its error rates, losses, tolerance and drift are what it claims."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.simulated_operator import Drift, SimulatedOperator
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import angle_between

C = np.array([[9.0, 1.0, 4.0], [2.0, 8.0, 3.0]])
A, B = np.array([3, 4]), np.array([2, 3, 2])


def worst_plan() -> np.ndarray:
    return solve_transport(C, A, B, maximize=False).flows


def test_error_rates_over_ten_thousand_ratings() -> None:
    op = SimulatedOperator(C, type_one=0.1, type_two=0.2, seed=7)
    best = op.best_plan(A, B)
    bad = worst_plan()
    good_of_bad = np.mean([op.rate(A, B, bad) for _ in range(10_000)])
    bad_of_good = 1.0 - np.mean([op.rate(A, B, best) for _ in range(10_000)])
    # 4 standard errors of a binomial share over 10⁴ ratings
    assert abs(good_of_bad - 0.1) < 4 * np.sqrt(0.1 * 0.9 / 1e4)
    assert abs(bad_of_good - 0.2) < 4 * np.sqrt(0.2 * 0.8 / 1e4)


def test_lost_ratings_are_none_at_the_claimed_rate() -> None:
    op = SimulatedOperator(C, loss=0.3, seed=1)
    ratings = [op.rate(A, B, op.best_plan(A, B)) for _ in range(10_000)]
    lost = sum(r is None for r in ratings) / len(ratings)
    assert abs(lost - 0.3) < 4 * np.sqrt(0.3 * 0.7 / 1e4)
    assert all(r is True for r in ratings if r is not None)
    assert op.lost == sum(r is None for r in ratings)


def test_without_errors_exactly_the_optimal_plans_are_good() -> None:
    op = SimulatedOperator(C, seed=0)
    assert op.rate(A, B, op.best_plan(A, B)) is True
    assert op.rate(A, B, worst_plan()) is False


def test_tolerance_accepts_a_near_optimal_plan() -> None:
    best = solve_transport(C, A, B)
    second = np.array([[2, 1, 0], [0, 2, 2]])
    loss = (best.objective - (C * second).sum()) / best.objective
    assert 0 < loss < 0.2
    assert SimulatedOperator(C, tolerance=loss + 1e-6).rate(A, B, second) is True
    assert SimulatedOperator(C, tolerance=loss / 2).rate(A, B, second) is False


def test_drift_replaces_and_rotates_on_schedule() -> None:
    op = SimulatedOperator(C, drift=[Drift(at=2, kind="replace"), Drift(at=4, kind="rotate", angle_deg=30)], seed=3)
    first = op.true_matrix
    for _ in range(2):
        op.rate(A, B, worst_plan())
    replaced = op.true_matrix
    assert np.array_equal(first, C) and not np.allclose(replaced, C)
    for _ in range(2):
        op.rate(A, B, worst_plan())
    rotated = op.true_matrix
    assert abs(angle_between(rotated, replaced) - 30.0) < 1e-6
    assert np.allclose(rotated[0], replaced[0]) and np.allclose(rotated[:, 0], replaced[:, 0])


def test_same_seed_same_ratings() -> None:
    runs = []
    for _ in range(2):
        op = SimulatedOperator(C, error=0.3, loss=0.2, seed=42)
        runs.append([op.rate(A, B, worst_plan()) for _ in range(50)])
    assert runs[0] == runs[1]


def test_rejects_bad_arguments() -> None:
    with pytest.raises(InvalidProblemError):
        SimulatedOperator(C, type_one=1.5)
    with pytest.raises(InvalidProblemError):
        SimulatedOperator(C, drift=[Drift(at=1, kind="wobble")])
    with pytest.raises(InvalidProblemError):
        SimulatedOperator(C).rate(A, B, np.ones((3, 3)))
