"""Never worse than the prior: truthful answers from a good prior, idle drones, the point estimate's candidates."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swarm_alloc.learning.estimators import BayesEstimator, SeedEstimator, make_estimator, restore
from swarm_alloc.learning.estimators.fixed import FixedEstimator
from swarm_alloc.learning.protocol import situation, true_matrix
from swarm_alloc.learning.scores import HeldOut
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.arrays import Floats, Ints
from swarm_alloc.tp.optimality import is_optimal, matrix_from_reduced, plan_normals, reduced_vector, unit

M, N, IDLE = 4, 10, 3


def idle_situation(rng: np.random.Generator) -> tuple[Ints, Ints]:
    """A protocol situation of M classes × (N − IDLE) drones, spread over N drones: IDLE of them have capacity 0."""
    a, b = situation(rng, M, N - IDLE)
    columns = np.sort(rng.choice(N, N - IDLE, replace=False))
    demand = np.zeros(N, dtype=np.int64)
    demand[columns] = b
    return a, demand


def turned_prior(rng: np.random.Generator, true: Floats, degrees: float) -> Floats:
    """A prior whose reduced vector is the truth's turned by ``degrees`` in a random plane."""
    r = reduced_vector(true)
    u = r / np.linalg.norm(r)
    step = rng.normal(size=u.size)
    step -= (step @ u) * u
    step /= np.linalg.norm(step)
    t = np.radians(degrees)
    return matrix_from_reduced(np.cos(t) * u + np.sin(t) * step, M, N, true + rng.normal(0.0, 1.0, true.shape))


def truthful_normal_run(seed: int, rounds: int) -> tuple[float, float, BayesEstimator]:
    """(held-out regret before, after ``rounds`` exact ratings of the estimate's own plans, the estimator)."""
    rng = np.random.default_rng(seed)
    true = true_matrix(rng, M, N)
    prior = turned_prior(rng, true, 12.0)
    held_rng = np.random.default_rng([seed, 77])
    held = HeldOut(true, [idle_situation(held_rng) for _ in range(100)])
    est = BayesEstimator(M, N, prior=prior, seed=seed)
    before = held.scores(est.matrix()).regret
    for _ in range(rounds):
        a, b = idle_situation(rng)
        x = solve_transport(est.matrix(), a, b).flows  # normal mode: the estimate's own DTP plan
        est.observe(a, b, x, is_optimal(x, true))  # ε = 0: the truth
    return before, held.scores(est.matrix()).regret, est


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_truthful_ratings_from_a_good_prior_do_not_raise_the_regret_with_idle_drones(seed: int) -> None:
    before, after, est = truthful_normal_run(seed, 66)
    assert after <= before, (before, after)
    # the estimate that plans explains the history at least as well as the prior's own direction
    prior_direction = est._prior.mean
    assert prior_direction is not None
    scores = est.log_posterior(np.stack([est.direction(), prior_direction]))
    assert scores[0] >= scores[1]
    likelihood = scores - est._prior.log_density(np.stack([est.direction(), prior_direction]))
    assert likelihood[0] >= likelihood[1] - 1e-9


def test_one_good_rating_does_not_flip_the_estimate_to_a_far_cone_fit() -> None:
    # the station's flip: the estimate jumped 11° → 76° from the truth after one good rating of an experiment
    rng = np.random.default_rng(4)
    true = true_matrix(rng, M, N)
    prior = turned_prior(rng, true, 12.0)
    est = BayesEstimator(M, N, prior=prior, seed=4)
    start = est.direction()
    for _ in range(8):
        a, b = idle_situation(rng)
        x = solve_transport(est.matrix(), a, b).flows
        est.observe(a, b, x, is_optimal(x, true))
    a, b = idle_situation(rng)
    est.observe(a, b, solve_transport(true, a, b).flows, True)  # the operator's own optimum, rated good
    cos = float(est.direction() @ start)
    assert np.degrees(np.arccos(min(1.0, cos))) < 25.0


def test_idle_drones_and_empty_classes_do_not_enter_the_seed_estimate() -> None:
    rng = np.random.default_rng(3)
    true = true_matrix(rng, M, N)
    est = SeedEstimator(M, N, prior=true, prior_weight=1e-9)
    for _ in range(10):
        # an empty class (row 2) and idle drones
        small_a, small_b = situation(rng, M - 1, N - IDLE)
        a = np.insert(small_a, 2, 0)
        b = np.zeros(N, dtype=np.int64)
        b[np.sort(rng.choice(N, N - IDLE, replace=False))] = small_b
        x = solve_transport(true, a, b).flows
        normals = plan_normals(x).reshape(-1, M - 1, N - 1)
        live = (a > 0)[:, None] & (b > 0)[None, :]
        # one normal per zero cell of a live row and a live column: none for the empty class's or idle drones'
        assert normals.shape[0] == int(((x == 0) & live).sum())
        assert not (normals[:, :, b[1:] == 0] == -1.0).any() and not (normals[:, a[1:] == 0, :] == -1.0).any()
    for _ in range(10):
        a, b = idle_situation(rng)
        x = solve_transport(true, a, b).flows
        est.observe(a, b, x, True)
    # the idle drones' columns of the estimate are the prior's, but for the constraints shared with live cells
    assert np.degrees(np.arccos(min(1.0, float(est.direction() @ unit(reduced_vector(true)))))) < 60.0


@pytest.mark.parametrize("name", ["bayes", "seed"])
def test_sample_matrices_are_posterior_draws_deterministic_from_the_state(name: str) -> None:
    rng = np.random.default_rng(2)
    true = true_matrix(rng, 3, 4)
    est = make_estimator(name, 3, 4, prior=true + rng.normal(0, 3, true.shape), seed=2)
    for _ in range(5):
        a, b = situation(rng, 3, 4)
        est.observe(a, b, solve_transport(true, a, b).flows, True)
    twin = restore(json.loads(json.dumps(est.state())))
    draws = est.sample_matrices(7)
    assert draws.shape == (7, 3, 4) and np.all(np.isfinite(draws))
    assert np.array_equal(draws, twin.sample_matrices(7))
    assert est.sample_matrices(0).shape == (0, 3, 4)
    if name == "seed":
        assert np.allclose(draws, est.matrix()[None])
    else:
        # draws of the posterior: not all the same, each a representative in the prior's units
        assert len({d.tobytes() for d in draws}) > 1


def test_fixed_estimator_samples_its_matrix() -> None:
    c = np.arange(6.0).reshape(2, 3)
    assert np.array_equal(FixedEstimator(2, 3, prior=c).sample_matrices(3), np.stack([c, c, c]))
