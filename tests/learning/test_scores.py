"""Held-out scores: the exact and the fast coincidence agree, regret and angle are what they say."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.protocol import situation, situations, true_matrix
from swarm_alloc.learning.scores import HeldOut, held_out_situations
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import reduced_vector


def test_the_truth_scores_perfectly() -> None:
    rng = np.random.default_rng(0)
    true = true_matrix(rng, 3, 4)
    held = HeldOut(true, held_out_situations(3, 4, 0, 50))
    s = held.scores(true * 2.0 + 1.0)
    assert s.coincidence == 1.0 and s.regret == 0.0 and s.angle < 1e-6
    assert held.coincidence_of(reduced_vector(true)) == 1.0


def test_fast_and_exact_coincidence_agree_for_generic_estimates() -> None:
    rng = np.random.default_rng(1)
    for m, n in [(2, 3), (3, 4), (5, 10)]:
        true = true_matrix(rng, m, n)
        held = HeldOut(true, held_out_situations(m, n, 1, 60))
        for noise in (1.0, 3.0):
            estimate = true + rng.normal(0, noise, (m, n))
            assert held.coincidence_of(estimate) == pytest.approx(held.scores(estimate).coincidence)


def test_regret_is_the_mean_relative_loss() -> None:
    rng = np.random.default_rng(2)
    true = true_matrix(rng, 2, 3)
    cases = situations(rng, 2, 3, 20)
    held = HeldOut(true, cases)
    estimate = rng.uniform(0, 10, (2, 3))
    expected = []
    for a, b in cases:
        best = solve_transport(true, a, b).objective
        got = (true * solve_transport(estimate, a, b).flows).sum()
        expected.append((best - got) / best)
    assert held.scores(estimate).regret == pytest.approx(np.mean(expected))
    assert held.scores(-true).regret > 0.0


def test_held_out_situations_follow_the_protocol() -> None:
    cases = held_out_situations(5, 10, 7)
    assert len(cases) == 300
    for a, b in cases:
        assert a.min() >= 1 and a.max() <= 9 and b.min() >= 1 and a.sum() == b.sum() >= 10
    assert all(np.array_equal(x[0], y[0]) for x, y in zip(cases, held_out_situations(5, 10, 7), strict=True))
    a, b = situation(np.random.default_rng(0), 2, 3)
    assert a.sum() == b.sum()


def test_rejects_a_wrong_shape() -> None:
    held = HeldOut(np.ones((2, 3)), [(np.array([1, 2]), np.array([1, 1, 1]))])
    with pytest.raises(InvalidProblemError):
        held.scores(np.ones((3, 3)))
    with pytest.raises(InvalidProblemError):
        HeldOut(np.ones((2, 3)), [])
