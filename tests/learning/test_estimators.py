"""The inverse-TP estimators: eq. (14) by hand, learning from the operator, persistence, the protocol."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators import BayesEstimator, SeedEstimator, make_estimator, restore
from swarm_alloc.learning.estimators.base import Estimator
from swarm_alloc.learning.protocol import situations, true_matrix
from swarm_alloc.learning.scores import HeldOut, held_out_situations
from swarm_alloc.learning.simulated_operator import SimulatedOperator
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import reduced_vector

R2 = 1 / np.sqrt(2)


def test_seed_eq_14_on_hand_worked_2x3_plans() -> None:
    prior = np.array([[0.0, 0.0, 0.0], [0.0, 3.0, 4.0]])  # c̃0 = (3, 4), e^0 = (0.6, 0.8)
    est = SeedEstimator(2, 3, prior=prior, prior_weight=2.0)
    assert np.allclose(est.direction(), [0.6, 0.8])
    # X = [[2,0,0],[0,1,1]]: normals (1,0), (0,1), (1/√2, 1/√2) → v = (1 + 1/√2, 1 + 1/√2), β = ||v||
    est.observe([2, 2], [2, 1, 1], [[2, 0, 0], [0, 1, 1]], good=True)
    total = 2.0 * np.array([0.6, 0.8]) + np.array([1 + R2, 1 + R2])
    assert np.allclose(est.direction(), total / np.linalg.norm(total))
    # a bad rating is discarded
    est.observe([2, 2], [2, 1, 1], [[0, 1, 1], [2, 0, 0]], good=False)
    assert np.allclose(est.direction(), total / np.linalg.norm(total))
    # X = [[1,1,0],[1,0,1]]: normals (0,1), (−1,0) → v = (−1, 1)
    est.observe([2, 2], [2, 1, 1], [[1, 1, 0], [1, 0, 1]], good=True)
    total = total + np.array([-1.0, 1.0])
    assert np.allclose(est.direction(), total / np.linalg.norm(total))
    assert (est.observations, est.used) == (3, 2)
    assert np.allclose(reduced_vector(est.matrix()) / np.linalg.norm(reduced_vector(est.matrix())), est.direction())


def demonstrations(name: str, count: int, seed: int) -> tuple[float, float]:
    """Coincidence before and after an estimator saw ``count`` of the operator's own optimal plans, rated good."""
    rng = np.random.default_rng(seed)
    true = true_matrix(rng, 3, 4)
    held = HeldOut(true, held_out_situations(3, 4, seed, 100))
    op = SimulatedOperator(true, seed=seed)
    est = make_estimator(name, 3, 4, seed=seed)
    before = held.scores(est.matrix()).coincidence
    for a, b in situations(rng, 3, 4, count):
        est.observe(a, b, op.best_plan(a, b), True)
    return before, held.scores(est.matrix()).coincidence


@pytest.mark.parametrize("name", ["seed", "bayes"])
def test_estimator_that_sees_the_operators_own_plans_improves(name: str) -> None:
    results = [demonstrations(name, 30, seed) for seed in (1, 2, 3)]
    before = np.mean([r[0] for r in results])
    after = np.mean([r[1] for r in results])
    assert after > before + 0.2, (before, after)


def experiment_run(name: str, seed: int, rounds: int) -> float:
    rng = np.random.default_rng(seed)
    true = true_matrix(rng, 3, 4)
    held = HeldOut(true, held_out_situations(3, 4, seed, 100))
    op = SimulatedOperator(true, error=0.1, seed=seed)
    est = make_estimator(name, 3, 4, seed=seed)
    for _ in range(rounds):
        candidates = situations(rng, 3, 4, 20)
        k, plan = est.choose(candidates)
        a, b = candidates[k]
        assert (plan.sum(axis=1) == a).all() and (plan.sum(axis=0) == b).all()
        rating = op.rate(a, b, plan)
        assert rating is not None
        est.observe(a, b, plan, rating)
    return held.scores(est.matrix()).coincidence


def test_bayes_beats_the_seed_estimator_on_a_fixed_seed_set() -> None:
    seeds = (0, 1, 2)
    bayes = np.mean([experiment_run("bayes", s, 30) for s in seeds])
    seed = np.mean([experiment_run("seed", s, 30) for s in seeds])
    assert bayes > seed + 0.2, (bayes, seed)
    assert bayes > 0.7


def test_bayes_learns_the_error_rates() -> None:
    rng = np.random.default_rng(4)
    true = true_matrix(rng, 2, 3)
    op = SimulatedOperator(true, type_one=0.25, type_two=0.02, seed=4)
    est = BayesEstimator(2, 3, seed=4)
    for t, (a, b) in enumerate(situations(rng, 2, 3, 150)):
        # every other plan shown is the worst one: bad plans are what type-I errors are measured on
        plan = est.choose([(a, b)])[1] if t % 2 else solve_transport(true, a, b, maximize=False).flows
        rating = op.rate(a, b, plan)
        assert rating is not None
        est.observe(a, b, plan, rating)
    e1, e2 = est.error_rates()
    assert 0.15 < e1 < 0.35 and e2 < 0.08, (e1, e2)


@pytest.mark.parametrize("name", ["seed", "bayes"])
def test_state_restores_exactly(name: str) -> None:
    rng = np.random.default_rng(9)
    true = true_matrix(rng, 3, 4)
    op = SimulatedOperator(true, error=0.1, seed=9)
    est = make_estimator(name, 3, 4, prior=true + rng.normal(0, 3, (3, 4)), seed=9)
    for a, b in situations(rng, 3, 4, 12):
        plan = est.choose([(a, b)])[1]
        est.observe(a, b, plan, bool(op.rate(a, b, plan)))
    copy = restore(json.loads(json.dumps(est.state())))
    assert isinstance(copy, Estimator)
    assert np.array_equal(copy.matrix(), est.matrix())
    candidates = situations(rng, 3, 4, 5)
    k1, p1 = est.choose(candidates)
    k2, p2 = copy.choose(candidates)
    assert k1 == k2 and np.array_equal(p1, p2)
    a, b = candidates[k1]
    est.observe(a, b, p1, False)
    copy.observe(a, b, p2, False)
    assert np.array_equal(copy.matrix(), est.matrix())
    assert copy.state() == est.state()


def test_make_estimator_rejects_unknown_names_and_options() -> None:
    with pytest.raises(InvalidProblemError, match="estimator"):
        make_estimator("oracle", 3, 4)
    with pytest.raises(InvalidProblemError):
        make_estimator("bayes", 3, 4, type_one=0.7)
    with pytest.raises(InvalidProblemError):
        make_estimator("seed", 3, 4, no_such_option=1)
    with pytest.raises(InvalidProblemError):
        make_estimator("bayes", 1, 4)
    with pytest.raises(InvalidProblemError):
        restore({"name": "nobody"})


def test_observe_rejects_malformed_input() -> None:
    est = make_estimator("bayes", 2, 3)
    with pytest.raises(InvalidProblemError, match="plan"):
        est.observe([2, 2], [2, 1, 1], [[1, 1], [1, 1]], True)
    with pytest.raises(InvalidProblemError, match="supply"):
        est.observe([2, -2], [2, 1, 1], [[2, 0, 0], [0, 1, 1]], True)
    with pytest.raises(InvalidProblemError, match="candidates"):
        est.choose([])
