"""The Gaussian learner: its closed-form update, the flip rate it learns, its questions, its state, its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators import Estimator, make_estimator, restore
from swarm_alloc.learning.estimators.base import dtp_plan, pack_array
from swarm_alloc.learning.estimators.comparisons import plan_gap
from swarm_alloc.learning.estimators.gaussian import MAX_D, GaussianEstimator
from swarm_alloc.learning.protocol import situation, true_matrix
from swarm_alloc.learning.scores import HeldOut, held_out_situations
from swarm_alloc.tp.optimality import reduced_vector


def _teach(est: GaussianEstimator, true: np.ndarray, rounds: int, flip: float, seed: int) -> None:
    """``rounds`` comparisons the estimator chooses among 30 protocol situations, answered by ``true`` and
    flipped at rate ``flip``."""
    rng = np.random.default_rng(seed)
    m, n = true.shape
    for _ in range(rounds):
        candidates = [situation(rng, m, n) for _ in range(30)]
        k, x, y = est.choose_comparison(candidates)
        a, b = candidates[k]
        first = float((true * x).sum()) >= float((true * y).sum())
        if rng.uniform() < flip:
            first = not first
        est.observe_comparison(a, b, x, y) if first else est.observe_comparison(a, b, y, x)


def test_it_is_an_estimator_built_and_restored_by_name() -> None:
    est = make_estimator("gaussian", 3, 4, seed=2)
    assert isinstance(est, Estimator) and isinstance(est, GaussianEstimator)
    assert est.direction().shape == (6,) and abs(float(np.linalg.norm(est.direction())) - 1.0) < 1e-12


def test_one_comparison_moves_the_belief_to_the_preferred_side() -> None:
    est = GaussianEstimator(3, 4, seed=0, flip_rate=0.0)
    a, b = np.array([3, 2, 2]), np.array([2, 2, 2, 1])
    x = np.array([[2, 0, 0, 1], [0, 2, 0, 0], [0, 0, 2, 0]])
    y = np.array([[0, 2, 0, 1], [2, 0, 0, 0], [0, 0, 2, 0]])
    gap = plan_gap(x, y)
    before = float(est.predictive(gap[None])[0])
    est.observe_comparison(a, b, x, y)
    assert abs(before - 0.5) < 1e-12  # the uniform prior: a coin toss
    assert float(est.predictive(gap[None])[0]) > 0.75 and float(est.direction() @ gap) > 0.0
    # the belief narrowed along the gap only
    sigma = est._sigma[0]
    assert float(gap @ sigma @ gap) < float(gap @ gap)
    other = np.zeros_like(gap)
    other[np.flatnonzero(gap == 0)[0]] = 1.0
    assert abs(float(other @ sigma @ other) - 1.0) < 1e-12


def test_it_learns_a_5x10_truth_from_comparisons_and_the_flip_rate_they_carry() -> None:
    m, n = 5, 10
    true = true_matrix(np.random.default_rng([3, m, n]), m, n)
    held = HeldOut(true, held_out_situations(m, n, 7)[:60])
    clean = GaussianEstimator(m, n, seed=1)
    noisy = GaussianEstimator(m, n, seed=1)
    start = held.scores(clean.matrix()).regret
    _teach(clean, true, 120, 0.0, seed=5)
    _teach(noisy, true, 120, 0.2, seed=5)
    assert held.scores(clean.matrix()).regret < 0.25 * start
    assert held.scores(noisy.matrix()).regret < 0.6 * start
    truth = reduced_vector(true) / np.linalg.norm(reduced_vector(true))
    assert float(clean.direction() @ truth) > float(noisy.direction() @ truth) - 0.05
    assert clean.comparison_flip_rate() < 0.03 and noisy.comparison_flip_rate() > 2 * clean.comparison_flip_rate()


def test_the_question_is_a_pair_of_plans_of_the_chosen_situation_near_a_coin_toss() -> None:
    rng = np.random.default_rng(4)
    est = GaussianEstimator(4, 6, seed=3)
    candidates = [situation(rng, 4, 6) for _ in range(10)]
    k, x, y = est.choose_comparison(candidates)
    a, b = candidates[k]
    for plan in (x, y):
        assert (plan.sum(axis=1) == a).all() and (plan.sum(axis=0) == b).all()
    assert not np.array_equal(x, y)
    p = float(est.predictive(plan_gap(x, y)[None])[0])
    assert 0.2 < p < 0.8
    index, plan = est.choose(candidates)
    a, b = candidates[index]
    assert (plan.sum(axis=1) == a).all() and (plan.sum(axis=0) == b).all()


def test_a_good_rating_and_a_correction_move_it_a_bad_rating_is_counted_only() -> None:
    m, n = 3, 4
    true = true_matrix(np.random.default_rng(8), m, n)
    a, b = np.array([3, 2, 4]), np.array([2, 3, 2, 2])
    best = dtp_plan(true, a, b)
    est = GaussianEstimator(m, n, seed=0)
    state = json.dumps(est.state())
    est.observe(a, b, best, False)
    assert est.unused_bad == 1 and est.observations == 1
    assert np.array_equal(est._mu, GaussianEstimator.from_state(json.loads(state))._mu)
    est.observe(a, b, best, True)
    truth = reduced_vector(true) / np.linalg.norm(reduced_vector(true))
    assert float(est.direction() @ truth) > 0.0
    shown = dtp_plan(-true, a, b)
    corrected = GaussianEstimator(m, n, seed=0)
    corrected.observe_correction(a, b, shown, best)
    assert float(corrected.predictive(plan_gap(best, shown)[None])[0]) > 0.7


def test_the_state_restores_the_same_future() -> None:
    m, n = 4, 5
    true = true_matrix(np.random.default_rng(1), m, n)
    prior = true + np.random.default_rng(2).normal(0.0, 3.0, size=true.shape)
    est = GaussianEstimator(m, n, prior=prior, seed=9)
    _teach(est, true, 12, 0.1, seed=3)
    copy = restore(json.loads(json.dumps(est.state())))
    assert isinstance(copy, GaussianEstimator)
    rng = np.random.default_rng(0)
    candidates = [situation(rng, m, n) for _ in range(8)]
    one, two = est.choose_comparison(candidates), copy.choose_comparison(candidates)
    assert one[0] == two[0] and np.array_equal(one[1], two[1]) and np.array_equal(one[2], two[2])
    assert np.array_equal(est.sample_matrices(3), copy.sample_matrices(3))
    assert np.array_equal(est.matrix(), copy.matrix())


def test_the_state_keeps_one_triangle_of_each_covariance_and_still_reads_a_full_one() -> None:
    m, n = 4, 6
    est = GaussianEstimator(m, n, seed=4)
    _teach(est, true_matrix(np.random.default_rng(5), m, n), 10, 0.1, seed=6)
    state = est.state()
    d, filters = est.d, est._sigma.shape[0]
    assert "sigma" not in state and state["sigma_upper"]["float64"] == [filters, d * (d + 1) // 2]
    full = {**state, "version": 2, "sigma": pack_array(est._sigma)}  # what version 2 stored
    del full["sigma_upper"]
    for kept in (state, full):
        copy = restore(json.loads(json.dumps(kept)))
        assert isinstance(copy, GaussianEstimator)
        assert np.array_equal(copy._sigma, est._sigma)  # bit for bit: Σ is symmetric
        assert np.array_equal(copy.matrix(), est.matrix())
    assert len(json.dumps(state)) < 0.6 * len(json.dumps(full))
    with pytest.raises(InvalidProblemError, match="sigma_upper"):
        restore({**state, "sigma_upper": pack_array(np.zeros((filters, 3)))})


def test_a_change_of_preferences_is_found_the_new_ones_learned_and_the_state_keeps_the_watch() -> None:
    m, n = 3, 4
    first = true_matrix(np.random.default_rng([0, m, n]), m, n)
    then = -first  # the operator now wants the opposite: every answer the belief is sure of comes out wrong
    watching = GaussianEstimator(m, n, seed=1, flip_rate=0.05)
    blind = GaussianEstimator(m, n, seed=1, flip_rate=0.05, change_threshold=float("inf"))
    for est in (watching, blind):
        _teach(est, first, 60, 0.05, seed=5)
    assert watching.changes == []
    _teach(watching, then, 3, 0.05, seed=6)
    copy = restore(json.loads(json.dumps(watching.state())))
    assert isinstance(copy, GaussianEstimator)
    for est in (watching, copy):
        _teach(est, then, 27, 0.05, seed=7)
    _teach(blind, then, 30, 0.05, seed=6)
    assert watching.changes and 60 < watching.changes[0] <= 75
    assert copy.changes == watching.changes and np.array_equal(copy.matrix(), watching.matrix())
    truth = reduced_vector(then) / np.linalg.norm(reduced_vector(then))
    assert float(watching.direction() @ truth) > 0.5 > float(blind.direction() @ truth)
    with pytest.raises(InvalidProblemError, match="change_threshold"):
        GaussianEstimator(m, n, change_threshold=0.0)


def test_a_covariance_rounding_left_indefinite_still_gives_draws() -> None:
    est = GaussianEstimator(3, 4, seed=0, flip_rate=0.1)
    est._sigma[0] = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, -1e-9])
    draws = est.sample_matrices(5)
    assert draws.shape == (5, 3, 4) and np.isfinite(draws).all()


def test_a_prior_near_the_truth_is_trusted_by_the_evidence() -> None:
    m, n = 4, 10
    true = true_matrix(np.random.default_rng(11), m, n)
    near = true + np.random.default_rng(12).normal(0.0, 1.0, size=true.shape)
    est = GaussianEstimator(m, n, prior=near, seed=0)
    truth = reduced_vector(true) / np.linalg.norm(reduced_vector(true))
    prior_cos = float(est.direction() @ truth)
    _teach(est, true, 20, 0.1, seed=2)
    # the strongest prior strengths explain the answers best and keep the estimate near the prior
    assert float(est.direction() @ truth) > prior_cos - 0.05
    weights = est.weights().reshape(-1, 4).sum(axis=0)  # per prior strength
    assert weights[2:].sum() > weights[:2].sum()


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda e: e.observe_comparison([1, 2], [1, 1, 1], np.eye(2, 3), np.eye(2, 3)), "supply"),
        (lambda e: e.observe_comparison([1, 1, 1], [1, 1, 1], np.eye(3), 2 * np.eye(3)), "other"),
        (lambda e: e.observe([1, 1, 1], [1, 1, 1], -np.eye(3), True), "plan"),
        (lambda e: e.choose_comparison([]), "candidates"),
        (lambda e: e.sample_matrices(-1), "count"),
    ],
)
def test_bad_input_is_one_clear_error_naming_the_field(call: object, field: str) -> None:
    est = GaussianEstimator(3, 3, seed=0)
    with pytest.raises(InvalidProblemError, match=field):
        call(est)  # type: ignore[operator]


def test_sizes_beyond_its_covariances_name_the_estimator_that_can() -> None:
    with pytest.raises(InvalidProblemError, match="bayes"):
        GaussianEstimator(2, MAX_D + 2)
    with pytest.raises(InvalidProblemError, match="flip_rate"):
        GaussianEstimator(3, 3, flip_rate=0.7)
