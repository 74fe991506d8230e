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


def offered(rng: np.random.Generator, m: int, n: int, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(a, b) for a, b in situations(rng, m, n, count)]


def test_bayes_choice_reports_what_it_evaluated_within_no_budget() -> None:
    est = BayesEstimator(3, 4, seed=2)
    assert est.last_choice is None
    k, _plan = est.choose(offered(np.random.default_rng(2), 3, 4, 6))
    report = est.last_choice
    assert report is not None and report.chosen == k and not report.budget_hit
    assert report.candidates == report.candidates_planned == 6 and report.plans_evaluated == report.plans >= 6
    assert report.particles == 500 and report.evaluated == report.plans * 500
    assert report.cells == report.evaluated * 12 and json.loads(json.dumps(report.as_dict())) == report.as_dict()


def test_bayes_choice_within_a_work_budget_tests_fewer_particles_then_fewer_plans_and_says_so() -> None:
    candidates = offered(np.random.default_rng(3), 3, 4, 8)
    full = BayesEstimator(3, 4, seed=3)
    full.choose(candidates)
    assert full.last_choice is not None
    plans = full.last_choice.plans
    fewer_particles = BayesEstimator(3, 4, seed=3, choose_budget=12 * plans * 200)
    fewer_particles.choose(candidates)
    report = fewer_particles.last_choice
    assert report is not None and report.budget_hit
    assert (report.particles, report.plans_evaluated) == (200, plans)
    fewer_plans = BayesEstimator(3, 4, seed=3, choose_budget=12 * 100 * 3)
    k, plan = fewer_plans.choose(candidates)
    report = fewer_plans.last_choice
    assert report is not None and report.budget_hit and (report.particles, report.plans_evaluated) == (100, 3)
    assert report.cells <= 12 * 100 * 3
    a, b = candidates[k]
    assert (plan.sum(axis=1) == a).all() and (plan.sum(axis=0) == b).all()
    # a work budget is deterministic: the same seed chooses the same again
    again = BayesEstimator(3, 4, seed=3, choose_budget=12 * 100 * 3)
    k2, plan2 = again.choose(candidates)
    assert k2 == k and np.array_equal(plan2, plan)


def test_bayes_choice_within_a_time_budget_still_answers_with_a_feasible_plan() -> None:
    candidates = offered(np.random.default_rng(4), 3, 4, 30)
    est = BayesEstimator(3, 4, seed=4, choose_budget_s=1e-9)
    k, plan = est.choose(candidates)
    report = est.last_choice
    assert report is not None and report.budget_hit and report.candidates_planned < report.candidates == 30
    a, b = candidates[k]
    assert (plan.sum(axis=1) == a).all() and (plan.sum(axis=0) == b).all()


def test_bayes_rejects_bad_budgets() -> None:
    for key, value in (("choose_budget", 0), ("choose_budget", float("nan")), ("choose_budget_s", -1.0)):
        with pytest.raises(InvalidProblemError, match=key):
            make_estimator("bayes", 3, 4, **{key: value})


def test_bayes_state_packs_its_particles_and_reads_a_version_1_state() -> None:
    rng = np.random.default_rng(6)
    true = true_matrix(rng, 3, 4)
    est = BayesEstimator(3, 4, prior=true + rng.normal(0, 3, (3, 4)), seed=6)
    for a, b in situations(rng, 3, 4, 6):
        plan = est.choose([(a, b)])[1]
        est.observe(a, b, plan, bool(rng.uniform() < 0.5))
    state = est.state()
    assert state["version"] == 3 and "fresh" not in state and set(state["particles"]) == {"float64", "base64"}
    # the format before: every array a nested list, the fresh prior draws stored
    old = dict(state, version=1)
    for key, array in (("particles", est._particles), ("counts", est._counts), ("logml_ref", est._logml_ref),
                       ("fresh", est._fresh)):
        old[key] = array.tolist()
    for copy in (restore(json.loads(json.dumps(state))), restore(json.loads(json.dumps(old)))):
        assert isinstance(copy, BayesEstimator)
        assert np.array_equal(copy._fresh, est._fresh) and np.array_equal(copy._particles, est._particles)
        assert copy.state() == state
