"""The great-circle move samples the half-space answers' posterior exactly (the Bayesian learner's handle on
comparisons in high dimension)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.learning.estimators.great_circle import HalfSpaces, circle_move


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

