"""Answers beyond good/bad (issue 12): comparisons and corrections, the operator simulated inline."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators import BayesEstimator, SeedEstimator, restore
from swarm_alloc.learning.estimators.fixed import FixedEstimator
from swarm_alloc.learning.protocol import situations, true_matrix
from swarm_alloc.learning.scores import HeldOut, held_out_situations
from swarm_alloc.tp import solve_transport

EPS = 0.1


def compare_run(seed: int, rounds: int, m: int = 3, n: int = 4) -> tuple[float, float]:
    """(coincidence, regret) after ``rounds`` chosen comparisons answered by C* with flips at rate EPS."""
    rng = np.random.default_rng(seed)
    true = true_matrix(rng, m, n)
    held = HeldOut(true, held_out_situations(m, n, seed, 100))
    est = BayesEstimator(m, n, seed=seed)
    flips = np.random.default_rng([seed, 5])
    for _ in range(rounds):
        candidates = situations(rng, m, n, 10)
        k, x, y = est.choose_comparison(candidates)
        a, b = candidates[k]
        assert (x.sum(axis=1) == a).all() and (y.sum(axis=0) == b).all()
        prefer_x = bool((true * x).sum() >= (true * y).sum()) != bool(flips.uniform() < EPS)
        est.observe_comparison(a, b, *((x, y) if prefer_x else (y, x)))
    scores = held.scores(est.matrix())
    return scores.coincidence, scores.regret


def test_chosen_comparisons_teach_a_3x4_matrix_from_a_random_prior() -> None:
    results = [compare_run(seed, 40) for seed in (0, 1)]
    assert np.mean([c for c, _ in results]) >= 0.9, results


def test_corrections_teach_more_than_the_plan_rated_bad() -> None:
    rng = np.random.default_rng(4)
    true = true_matrix(rng, 3, 4)
    held = HeldOut(true, held_out_situations(3, 4, 4, 100))
    est = BayesEstimator(3, 4, seed=4)
    before = held.scores(est.matrix()).coincidence
    for _ in range(20):
        candidates = situations(rng, 3, 4, 10)
        k, x = est.choose(candidates)
        a, b = candidates[k]
        best = solve_transport(true, a, b)
        if (true * x).sum() >= best.objective - 1e-9:
            est.observe(a, b, x, True)
        else:
            est.observe_correction(a, b, x, best.flows)
    assert held.scores(est.matrix()).coincidence > max(0.8, before)


def test_comparisons_and_corrections_are_part_of_the_state() -> None:
    rng = np.random.default_rng(6)
    true = true_matrix(rng, 3, 4)
    est = BayesEstimator(3, 4, seed=6)
    for a, b in situations(rng, 3, 4, 6):
        x = solve_transport(true, a, b).flows
        y = solve_transport(true + rng.normal(0, 4, true.shape), a, b).flows
        est.observe_comparison(a, b, x, y)
        est.observe_correction(a, b, y, x)
    state = json.loads(json.dumps(est.state()))
    assert state["version"] == 3 and len(state["diffs"]) >= 6
    twin = restore(state)
    a, b = situations(rng, 3, 4, 1)[0]
    for e in (est, twin):
        e.observe_comparison(a, b, solve_transport(true, a, b).flows, solve_transport(-true, a, b).flows)
    assert np.array_equal(est.direction(), twin.direction())
    assert np.array_equal(est.sample_matrices(3), twin.sample_matrices(3))
    # a version-2 state (no comparisons) still restores
    old = dict(state, version=2)
    for key in ("diffs", "diff_times", "cmp_counts"):
        old.pop(key)
    assert restore(old).observations == est.observations - 1


def test_a_comparison_of_plans_for_another_situation_is_refused() -> None:
    est = BayesEstimator(2, 3, seed=0)
    with pytest.raises(InvalidProblemError, match="preferred"):
        est.observe_comparison([2, 2], [2, 1, 1], [[2, 0, 0], [0, 1, 0]], [[2, 0, 0], [0, 1, 1]])


def test_the_seed_estimator_takes_a_correction_as_a_good_plan_and_refuses_comparisons() -> None:
    a, b = [2, 2], [2, 1, 1]
    shown, corrected = [[0, 1, 1], [2, 0, 0]], [[2, 0, 0], [0, 1, 1]]
    est, twin = SeedEstimator(2, 3, seed=1), SeedEstimator(2, 3, seed=1)
    est.observe_correction(a, b, shown, corrected)
    twin.observe(a, b, corrected, True)
    assert np.array_equal(est.direction(), twin.direction()) and est.used == 1
    with pytest.raises(InvalidProblemError, match="bayes"):
        est.observe_comparison(a, b, corrected, shown)
    with pytest.raises(InvalidProblemError, match="bayes"):
        est.choose_comparison([(a, b)])


def test_the_fixed_estimator_ignores_comparisons_and_corrections() -> None:
    est = FixedEstimator(1, 3, prior=[[1.0, 2.0, 3.0]])
    est.observe_comparison([3], [1, 1, 1], [[1, 1, 1]], [[1, 1, 1]])
    est.observe_correction([3], [1, 1, 1], [[1, 1, 1]], [[1, 1, 1]])
    assert est.ignored == 2 and np.array_equal(est.matrix(), [[1.0, 2.0, 3.0]])
    index, x, y = est.choose_comparison([([3], [1, 1, 1])])
    assert index == 0 and np.array_equal(x, y)
