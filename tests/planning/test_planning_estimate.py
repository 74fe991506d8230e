"""The estimate that plans: the candidate the posterior expects to decide best, the prior included."""

from __future__ import annotations

import numpy as np

from swarm_alloc.learning.protocol import situations
from swarm_alloc.planning.planning_estimate import PlanningEstimate
from swarm_alloc.tp import solve_transport

RNG = np.random.default_rng(4)
TRUTH = RNG.uniform(0, 10, size=(3, 4))
PRIOR = TRUTH + RNG.normal(0, 1.0, size=(3, 4))


def best(values: object, a: object, b: object) -> np.ndarray:
    return np.stack([solve_transport(value, a, b).flows for value in np.asarray(values)])


def chooser() -> PlanningEstimate:
    chosen = PlanningEstimate(3, 4, PRIOR, best, np.random.default_rng(1))
    for a, b in situations(np.random.default_rng(2), 3, 4, 6):
        chosen.remember(a, b)
    return chosen


def test_an_estimate_the_posterior_expects_to_decide_worse_than_the_prior_does_not_plan() -> None:
    chosen = chooser()
    wrong = -TRUTH  # the estimator's newest point estimate, far off
    planned = chosen.choose(wrong, lambda count: np.repeat(TRUTH[None], count, axis=0))
    assert planned is not None and np.array_equal(planned, PRIOR)
    assert chosen.last_scores[1] > chosen.last_scores[0]


def test_an_estimate_the_posterior_expects_to_decide_better_replaces_the_prior_and_then_stays() -> None:
    chosen = chooser()
    planned = chosen.choose(TRUTH, lambda count: np.repeat(TRUTH[None], count, axis=0))
    assert np.array_equal(planned, TRUTH) and chosen.last_scores[1] < 1e-12
    # a newer estimate that decides no better does not move it (the hysteresis)
    same = chosen.choose(TRUTH * 2.0, lambda count: np.repeat(TRUTH[None], count, axis=0))
    assert np.array_equal(same, TRUTH)
