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


def test_comparisons_prefer_the_better_plan_at_the_claimed_flip_rate() -> None:
    op = SimulatedOperator(C, comparison_error=0.15, seed=5)
    best, bad = op.best_plan(A, B), worst_plan()
    prefers_best = np.mean([op.compare(A, B, best, bad) for _ in range(10_000)])
    assert abs(prefers_best - 0.85) < 4 * np.sqrt(0.15 * 0.85 / 1e4)
    assert op.comparisons == 10_000 and op.round == 10_000 and op.ratings == 0
    exact = SimulatedOperator(C, seed=5)
    assert exact.compare(A, B, bad, best) is False and exact.compare(A, B, best, bad) is True
    ties = [exact.compare(A, B, best, best) for _ in range(2_000)]
    assert abs(np.mean(ties) - 0.5) < 4 * np.sqrt(0.25 / 2_000)


def test_comparison_noise_grows_as_the_value_gap_closes() -> None:
    best = solve_transport(C, A, B)
    second = np.array([[2, 1, 0], [0, 2, 2]])
    near = (best.objective - (C * second).sum()) / best.objective
    far = (best.objective - (C * worst_plan()).sum()) / best.objective
    assert near < far
    op = SimulatedOperator(C, comparison_noise=near, seed=9)
    right_near = np.mean([op.compare(A, B, best.flows, second) for _ in range(5_000)])
    right_far = np.mean([op.compare(A, B, best.flows, worst_plan()) for _ in range(5_000)])
    # P(right) = σ(g / s): σ(1) ≈ 0.731 for the near pair, σ(far / near) for the far one
    assert abs(right_near - 1 / (1 + np.exp(-1.0))) < 4 * np.sqrt(0.25 / 5_000)
    assert abs(right_far - 1 / (1 + np.exp(-far / near))) < 4 * np.sqrt(0.25 / 5_000)
    assert right_far > right_near + 0.1


def test_corrections_are_the_optimal_plan_or_one_within_the_tolerance() -> None:
    best = SimulatedOperator(C).best_plan(A, B)
    op = SimulatedOperator(C, seed=2)
    plan = op.correct(A, B, worst_plan())
    assert plan is not None and np.array_equal(plan, best)
    assert op.round == 0 and op.corrections == 1
    loose = SimulatedOperator(C, tolerance=0.2, correction_sigma=0.5, seed=2)
    plans = [loose.correct(A, B, worst_plan()) for _ in range(200)]
    values = [float((C * p).sum()) for p in plans if p is not None]
    assert len(values) == 200 and min(values) >= 0.8 * (C * best).sum() - 1e-9
    assert any(not np.array_equal(p, best) for p in plans if p is not None), "the spread must show"
    strict = SimulatedOperator(C, correction_sigma=0.5, seed=2)
    assert all(np.array_equal(strict.correct(A, B, worst_plan()), best) for _ in range(50))


def test_a_correction_answers_under_the_matrix_of_the_rating_it_follows() -> None:
    other = np.array([[1.0, 9.0, 4.0], [8.0, 2.0, 3.0]])
    op = SimulatedOperator(C, drift=[Drift(at=1, matrix=tuple(map(tuple, other.tolist())))], seed=0)
    assert op.rate(A, B, worst_plan()) is False
    corrected = op.correct(A, B, worst_plan())
    assert corrected is not None and np.array_equal(corrected, solve_transport(C, A, B).flows)
    assert np.array_equal(op.true_matrix, other)
    op.compare(A, B, worst_plan(), worst_plan())
    after = op.correct(A, B, worst_plan())
    assert after is not None and np.array_equal(after, solve_transport(other, A, B).flows)


def test_drift_counts_ratings_and_comparisons_alike() -> None:
    op = SimulatedOperator(C, drift=[Drift(at=3)], seed=4)
    op.rate(A, B, worst_plan())
    op.compare(A, B, worst_plan(), worst_plan())
    op.correct(A, B, worst_plan())
    assert np.array_equal(op.true_matrix, C)
    op.compare(A, B, worst_plan(), worst_plan())
    assert not np.allclose(op.true_matrix, C)


def test_lost_comparisons_and_corrections_are_none() -> None:
    op = SimulatedOperator(C, loss=0.4, seed=8)
    answers = [op.compare(A, B, op.best_plan(A, B), worst_plan()) for _ in range(5_000)]
    corrections = [op.correct(A, B, worst_plan()) for _ in range(5_000)]
    lost = sum(a is None for a in answers) / 5_000
    assert abs(lost - 0.4) < 4 * np.sqrt(0.24 / 5_000)
    assert abs(sum(c is None for c in corrections) / 5_000 - 0.4) < 4 * np.sqrt(0.24 / 5_000)
    assert op.lost == sum(a is None for a in answers) + sum(c is None for c in corrections)


def test_a_fixed_number_of_draws_per_answer_whatever_the_answers() -> None:
    """Two operators asked different questions stay in step: the n-th answer's draws are the same."""
    runs = []
    for plans in ((worst_plan(), worst_plan()), (SimulatedOperator(C).best_plan(A, B), worst_plan())):
        op = SimulatedOperator(C, error=0.3, loss=0.2, correction_sigma=0.3, tolerance=0.1, seed=42)
        for _ in range(20):
            op.compare(A, B, *plans)
            op.correct(A, B, plans[0])
            op.rate(A, B, plans[1])
        runs.append([op.rate(A, B, worst_plan()) for _ in range(50)])
    assert runs[0] == runs[1] and len(set(runs[0])) > 1
    same = []
    for _ in range(2):
        op = SimulatedOperator(C, error=0.3, loss=0.2, comparison_noise=0.05, correction_sigma=0.3, seed=42)
        same.append([(op.compare(A, B, worst_plan(), op.best_plan(A, B)), op.correct(A, B, worst_plan()) is None)
                     for _ in range(30)])
    assert same[0] == same[1]


def test_rejects_bad_comparison_and_correction_arguments() -> None:
    with pytest.raises(InvalidProblemError, match="comparison_error"):
        SimulatedOperator(C, comparison_error=-0.1)
    with pytest.raises(InvalidProblemError, match="comparison_noise"):
        SimulatedOperator(C, comparison_noise=float("nan"))
    with pytest.raises(InvalidProblemError, match="correction_sigma"):
        SimulatedOperator(C, correction_sigma=-1.0)
    with pytest.raises(InvalidProblemError, match="plan_b"):
        SimulatedOperator(C).compare(A, B, worst_plan(), np.ones((3, 3)))
    with pytest.raises(InvalidProblemError, match="shown"):
        SimulatedOperator(C).correct(A, B, np.ones((3, 3)))
