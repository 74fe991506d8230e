"""The station chooses the estimate that plans between cycles (DecisionCore.refresh): the same calls as when the
next decision chooses it first, so the same plans follow."""

from __future__ import annotations

import numpy as np

from swarm_alloc.learning.estimators import make_estimator
from swarm_alloc.planning.decision import DecisionCore

C = np.array([[9.0, 1.0, 5.0, 2.0], [1.0, 8.0, 2.0, 6.0], [4.0, 3.0, 9.0, 1.0]])


def run(refresh: bool) -> tuple[list[np.ndarray], list[np.ndarray], dict[str, object]]:
    """Ten cycles as the station runs them — decide; the question: compare, learn its answer, (refresh); the cycle's
    end: its review (the estimate now), learn its rating — and what they planned."""
    estimator = make_estimator("bayes", 3, 4, prior=C, seed=3)
    core = DecisionCore(
        estimator, mode="experiment", candidates=6, rng=np.random.default_rng(3), conservative=True, prior=C
    )
    rng = np.random.default_rng(4)
    flows, estimates = [], []
    for cycle in range(10):
        a, b = rng.integers(1, 5, 3), rng.integers(1, 4, 4)
        decision = core.decide(a, b, t=10.0 * cycle, trigger="period")
        flows.append(decision.flows)
        estimates.append(decision.estimate)
        question = core.compare(a, b, t=10.0 * cycle)
        if question is not None:
            core.learn_question(question, "first" if cycle % 2 else "second")
        if refresh:
            core.refresh()
        estimates.append(core.estimate())  # the review's
        core.learn(decision, "good" if cycle % 3 else "bad")
    return flows, estimates, estimator.state()


def test_refreshing_between_cycles_changes_no_plan_and_no_estimator_state() -> None:
    lazy, eager = run(refresh=False), run(refresh=True)
    assert all(np.array_equal(x, y) for x, y in zip(lazy[0], eager[0], strict=True))
    assert all(np.array_equal(x, y) for x, y in zip(lazy[1], eager[1], strict=True))
    assert lazy[2] == eager[2]
    assert any(not np.array_equal(lazy[1][0], e) for e in lazy[1][1:])  # the estimate that plans did move


def test_refresh_chooses_only_after_an_answer() -> None:
    estimator = make_estimator("bayes", 3, 4, prior=C, seed=3)
    core = DecisionCore(estimator, mode="normal", rng=np.random.default_rng(3), conservative=True, prior=C)
    decision = core.decide(np.array([2, 2, 2]), np.array([1, 2, 2, 1]), t=0.0, trigger="start")
    assert core.planning is not None
    calls: list[int] = []
    choose = core.planning.choose
    core.planning.choose = lambda *args: calls.append(1) or choose(*args)  # type: ignore[method-assign]
    core.refresh()
    assert calls == []  # nothing learned since the decision chose it
    core.learn(decision, "bad")
    core.refresh()
    core.refresh()
    assert calls == [1]
    core.estimate()
    assert calls == [1]
