"""The particle learner's change detector: a change of preferences is found from comparisons alone (the station's
default question), and none is declared while the operator keeps their preferences."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.learning.estimators import BayesEstimator, make_estimator
from swarm_alloc.learning.protocol import true_matrix
from swarm_alloc.learning.scores import held_out_situations
from swarm_alloc.learning.simulated_operator import Drift, SimulatedOperator
from swarm_alloc.planning.adaptive_loop import AdaptiveLoop

CHANGE_AT = 60


def run(seed: int, answer: str, drift: bool, rounds: int = 100) -> tuple[BayesEstimator, list[float]]:
    """3×4, ε = 0.1, experiment mode: the estimator after ``rounds`` answers and the coincidence per round."""
    true = true_matrix(np.random.default_rng([seed, 3, 4]), 3, 4)
    operator = SimulatedOperator(true, error=0.1, drift=[Drift(at=CHANGE_AT)] if drift else [], seed=seed)
    estimator = make_estimator("bayes", 3, 4, seed=seed)
    assert isinstance(estimator, BayesEstimator)
    loop = AdaptiveLoop(estimator, operator, mode="experiment", answer=answer,
                        held_out=held_out_situations(3, 4, 1000 + seed), exact_at=[], seed=seed)
    return estimator, [float(r.coincidence or 0.0) for r in loop.run(rounds)]


@pytest.mark.parametrize("seed", [4, 8])
def test_a_change_is_found_from_comparisons_alone_and_the_new_preferences_learned(seed: int) -> None:
    estimator, coincidence = run(seed, "comparison", drift=True)
    assert coincidence[CHANGE_AT - 2] >= 0.9  # learned the first preferences
    assert coincidence[CHANGE_AT] < 0.5  # the operator now wants something else
    # found within 15 answers (before comparisons fed the detector: never)
    assert len(estimator.changes) == 1 and CHANGE_AT < estimator.changes[0] <= CHANGE_AT + 15
    assert min(coincidence[-5:]) >= 0.9  # and the new preferences learned


@pytest.mark.parametrize("answer", ["comparison", "rating"])
def test_no_change_is_declared_while_the_operator_keeps_their_preferences(answer: str) -> None:
    estimator, coincidence = run(2, answer, drift=False)
    assert estimator.changes == [] and coincidence[-1] >= 0.9


def test_a_recent_window_finds_a_change_the_long_window_learned_past() -> None:
    # truth 5: the detector's window began at answer 7, so its fresh start had learned the first preferences and
    # predicted the answers after the change like the posterior; it found the change 40 answers late (at 100)
    estimator, coincidence = run(5, "comparison", drift=True)
    assert CHANGE_AT < estimator.changes[0] <= CHANGE_AT + 12
    assert min(coincidence[-10:]) >= 0.9
    # the windows are kept in the state, and a restored estimator goes on with them
    assert estimator._recent
    restored = BayesEstimator.from_state(estimator.state())
    assert [(w.start, w.score) for w in restored._recent] == [(w.start, w.score) for w in estimator._recent]
    assert all(np.array_equal(a.loglik, b.loglik) for a, b in zip(restored._recent, estimator._recent, strict=True))
