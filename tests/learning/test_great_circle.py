"""The great-circle move samples the half-space answers' posterior exactly (the Bayesian learner's handle on
comparisons in high dimension)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.learning.estimators.directions import vmf_mean_cosine
from swarm_alloc.learning.estimators.great_circle import HalfSpaces, circle_move, slice_move


def _family(normals: np.ndarray, flip: float) -> HalfSpaces:
    return HalfSpaces(normals, np.ones(normals.shape[0]), np.log(np.array([[1.0 - flip], [flip]])), np.zeros(1))


def _uniform(rng: np.random.Generator, k: int, d: int) -> np.ndarray:
    x = rng.normal(size=(k, d))
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def test_one_flipped_half_space_keeps_its_posterior_share() -> None:
    # posterior mass of {g·c ≥ 0} is (1 − ε) / (1 − ε + ε) = 0.75 at ε = 0.25, whatever the start
    rng = np.random.default_rng(1)
    g = np.array([[0.3, -0.5, 0.8]])
    family = _family(g, 0.25)
    particles = _uniform(rng, 4000, 3)
    for _ in range(15):
        particles = circle_move(rng, particles, family)
    assert np.allclose(np.linalg.norm(particles, axis=1), 1.0)
    assert float((particles @ g[0] >= 0).mean()) == pytest.approx(0.75, abs=0.03)


def test_confident_answers_gather_every_particle_inside_their_intersection_and_spread_it() -> None:
    rng = np.random.default_rng(2)
    d = 20
    normals = _uniform(rng, 12, d) + 0.6 * np.eye(d)[0]  # a cone around e_0
    family = _family(normals, 1e-6)
    particles = _uniform(rng, 500, d)
    for _ in range(30):
        particles = circle_move(rng, particles, family)
    inside = (particles @ normals.T >= 0).all(axis=1)
    assert inside.mean() > 0.99
    # spread, not collapsed on one point
    assert float(np.linalg.norm(particles.mean(axis=0))) < 0.99



def test_slice_moves_reach_and_keep_a_von_mises_fisher_target_from_far_away() -> None:
    # the target's mean cosine to its centre is A_d(κ); particles that start 90° away must get there, and stay
    rng = np.random.default_rng(3)
    d, kappa = 10, 40.0
    mu = np.eye(d)[0]
    particles = np.repeat(np.eye(d)[1][None, :], 2000, axis=0)

    def log_target(c: np.ndarray) -> np.ndarray:
        return kappa * (c @ mu)

    logp = log_target(particles)
    for _ in range(60):
        particles, logp = slice_move(rng, particles, log_target, logp)
    assert np.allclose(np.linalg.norm(particles, axis=1), 1.0)
    assert np.allclose(logp, log_target(particles))
    assert float((particles @ mu).mean()) == pytest.approx(vmf_mean_cosine(d, kappa), abs=0.01)
    # centred on μ, the start forgotten: no mean component off the centre
    assert float(np.linalg.norm(particles[:, 1:].mean(axis=0))) < 0.03


def test_slice_moves_from_one_point_spread_inside_a_narrow_set_and_never_leave_it() -> None:
    # a 1° cap in d = 36 (the width of a 5×10 posterior's intersection of cones): a random walk or a 3° cloud
    # misses it; slice moves started at one point inside fill it
    rng = np.random.default_rng(4)
    d = 36
    centre = np.eye(d)[0]
    cap = np.cos(np.radians(1.0))

    def log_target(c: np.ndarray) -> np.ndarray:
        return np.where(c @ centre >= cap, 0.0, -np.inf)

    particles = np.repeat(centre[None, :], 500, axis=0)
    logp = log_target(particles)
    for _ in range(20):
        particles, logp = slice_move(rng, particles, log_target, logp)
        assert bool(np.all(particles @ centre >= cap))
    angles = np.degrees(np.arccos(np.clip(particles @ centre, -1.0, 1.0)))
    # uniform on a cap in high dimension: almost all of its area lies near the rim
    assert float(np.median(angles)) > 0.9
    assert len({tuple(np.round(p, 9)) for p in particles}) == 500
