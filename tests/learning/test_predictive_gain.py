"""The expected predictive information of an answer (EPIG), and the comparison it chooses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_alloc.learning.estimators.comparisons import most_telling_pair
from swarm_alloc.learning.estimators.predictive_gain import plan_worths, predictive_bits
from swarm_alloc.learning.protocol import situations
from swarm_alloc.tp import solve_transport


def h(p: float) -> float:
    return 0.0 if p in (0.0, 1.0) else -(p * math.log2(p) + (1 - p) * math.log2(1 - p))


def test_an_answer_that_decides_a_target_tells_one_bit_and_a_split_beside_it_none() -> None:
    labels = [np.array([0, 0, 1, 1])]
    likelihood = np.array([[1.0, 1.0, 0.0, 0.0], [1.0, 0.0, 1.0, 0.0], [0.9, 0.9, 0.1, 0.1]])
    bits = predictive_bits(likelihood, labels)
    # the second splits the draws in half as well, but along what does not change the plan
    assert bits == pytest.approx([1.0, 0.0, 1.0 - h(0.1)])
    # averaged over targets: a second target the answers say nothing about halves it
    assert predictive_bits(likelihood, [*labels, np.zeros(4, dtype=np.int64)]) == pytest.approx(bits / 2)


def test_the_bits_are_the_mutual_information_counted_out() -> None:
    rng = np.random.default_rng(3)
    likelihood = rng.uniform(size=(5, 40))
    labels = [rng.integers(0, 3, 40), rng.integers(2, 6, 40)]
    expected = []
    for q in likelihood:
        total = 0.0
        for label in labels:
            p_yes = q.mean()
            for plan in np.unique(label):
                p_plan = float((label == plan).mean())
                for p_joint, p_answer in ((q[label == plan].sum() / 40, p_yes), ((1 - q)[label == plan].sum() / 40,
                                                                              1 - p_yes)):
                    total += p_joint * math.log2(p_joint / (p_answer * p_plan))
        expected.append(total / len(labels))
    assert predictive_bits(likelihood, labels) == pytest.approx(expected)


def test_the_pair_chosen_is_two_plans_of_one_candidate_and_none_without_two() -> None:
    rng = np.random.default_rng(5)
    sample = rng.normal(size=(200, 6))
    sample /= np.linalg.norm(sample, axis=1, keepdims=True)
    plans = []
    for a, b in situations(rng, 3, 4, 6):
        distinct: dict[bytes, np.ndarray] = {}
        for c in sample[:12]:
            value = np.zeros((3, 4))
            value[1:, 1:] = c.reshape(2, 3)
            x = solve_transport(value, a, b).flows
            distinct.setdefault(x.tobytes(), x)
        plans.append(list(distinct.values()))
    chosen = most_telling_pair(sample, plans, 0.1)
    assert chosen is not None
    k, x, y = chosen
    keys = {p.tobytes() for p in plans[k]}
    assert x.tobytes() in keys and y.tobytes() in keys and not np.array_equal(x, y)
    # the worths: each direction's worth of each plan at each candidate (the reduced plan)
    for distinct, worth in zip(plans, plan_worths(sample, plans), strict=True):
        expected = np.array([[float(c @ p[1:, 1:].ravel()) for p in distinct] for c in sample])
        assert worth == pytest.approx(expected)
        assert np.array_equal(worth.argmax(axis=1), expected.argmax(axis=1))
    assert most_telling_pair(sample, [[plans[0][0]], [plans[1][0]]], 0.1) is None
