"""The decision core: the cycle without sockets or asyncio, on an injected clock (plain numbers)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators import make_estimator
from swarm_alloc.learning.simulated_operator import SimulatedOperator
from swarm_alloc.planning.decision import (
    DecisionCore,
    FleetState,
    TriggerRule,
    TriggerSettings,
    sub_situations,
)
from swarm_alloc.tp import solve_transport

C = np.array([[9.0, 1.0, 5.0, 2.0], [1.0, 8.0, 2.0, 6.0], [4.0, 3.0, 9.0, 1.0]])
SETTINGS = TriggerSettings(decision_period_s=60.0, min_cycle_s=10.0, demand_threshold=2.0)


def core(mode: str = "normal", prior: np.ndarray | None = C, seed: int = 1) -> DecisionCore:
    estimator = make_estimator("bayes", 3, 4, prior=prior, seed=seed)
    return DecisionCore(estimator, mode=mode, candidates=8, rng=np.random.default_rng(seed))


def state(t: float, *, events: frozenset[str] = frozenset(), levels: tuple[float, ...] = (5.0, 5.0, 5.0),
          done: tuple[float, ...] = (0.0, 0.0, 0.0), plan_done: bool = False, open_work: bool = True,
          flyable: bool = False) -> FleetState:
    return FleetState(t=t, events=events, levels=np.array(levels), done_since=np.array(done),
                      plan_done=lambda: plan_done, open_work=lambda: open_work, flyable=lambda: flyable)


def test_normal_mode_plans_the_dtp_of_the_estimate_and_shows_the_balanced_situation_it_serves() -> None:
    c = core()
    a, b = np.array([4, 3, 5]), np.array([2, 2, 2, 2])  # 12 units of work, 8 of capacity
    decision = c.decide(a, b, t=12.5, trigger="start")
    expected = solve_transport(c.estimate(), a, b)
    assert decision.flows.tolist() == np.asarray(expected.flows).tolist()
    assert decision.supply.tolist() == decision.flows.sum(axis=1).tolist()
    assert decision.demand.tolist() == b.tolist()
    assert decision.unserved.tolist() == (a - decision.flows.sum(axis=1)).tolist()
    assert decision.units == 8 and decision.cycle == 0 and decision.t == 12.5
    assert c.decide(a, b, t=20.0, trigger="period").cycle == 1


def test_experiment_mode_flies_a_feasible_plan_of_a_balanced_sub_situation_of_the_field() -> None:
    c = core("experiment", prior=None)
    a, b = np.array([4, 3, 5]), np.array([3, 2, 2, 3])
    for _ in range(5):
        d = c.decide(a, b, t=0.0, trigger="start")
        assert (d.flows >= 0).all()
        assert d.flows.sum(axis=1).tolist() == d.supply.tolist()
        assert d.flows.sum(axis=0).tolist() == d.demand.tolist()
        assert (d.supply <= a).all() and (d.demand <= b).all()


def test_nothing_to_do_plans_nothing() -> None:
    d = core().decide(np.zeros(3, np.int64), np.array([2, 2, 2, 2]), t=0.0, trigger="start")
    assert d.units == 0 and d.supply.tolist() == [0, 0, 0]


def test_a_late_answer_is_learned_for_the_cycle_it_was_asked_about() -> None:
    c = core(prior=None)
    first = c.decide(np.array([3, 3, 2]), np.array([2, 2, 2, 2]), t=0.0, trigger="start")
    c.decide(np.array([1, 4, 3]), np.array([2, 2, 2, 2]), t=60.0, trigger="period")
    seen: list[tuple[list[int], list[list[int]], bool]] = []
    original = c.estimator.observe

    def spy(supply, demand, plan, good):  # type: ignore[no-untyped-def]
        seen.append((np.asarray(supply).tolist(), np.asarray(plan).tolist(), good))
        original(supply, demand, plan, good)

    c.estimator.observe = spy  # type: ignore[method-assign]
    assert c.learn(first, "bad") is True
    assert seen == [(first.supply.tolist(), first.flows.tolist(), False)]
    assert c.learn(first, "skip") is False and c.learn(first, "lost") is False
    assert len(seen) == 1


def test_an_unknown_answer_is_refused() -> None:
    c = core()
    d = c.decide(np.array([3, 3, 2]), np.array([2, 2, 2, 2]), t=0.0, trigger="start")
    with pytest.raises(InvalidProblemError, match="answer: expected one of good, bad, skip, lost"):
        c.learn(d, None)  # type: ignore[arg-type]


def test_the_review_shows_the_effect_under_the_estimate_now_and_what_was_done() -> None:
    c = core()
    d = c.decide(np.array([3, 3, 2]), np.array([2, 2, 2, 2]), t=0.0, trigger="start")
    done = np.zeros((3, 4), np.int64)
    done[0, 0] = 1
    review = c.review(d, t=42.0, done=done, class_names=["a", "b", "c"], sysids=[1, 2, 3, 4], lost=[3])
    assert review.effect == pytest.approx(float((c.estimate() * d.flows).sum()))
    assert review.done.tolist() == done.tolist() and review.t == 42.0 and review.lost == (3,)
    assert review.open_units is not None and review.open_units.tolist() == [3, 3, 2]


def test_truthful_answers_through_the_core_teach_the_estimator() -> None:
    """The same loop the benchmark drives: exact ratings move coincidence up from a random prior."""
    rng = np.random.default_rng(4)
    c = core("experiment", prior=None, seed=4)
    operator = SimulatedOperator(C)
    from swarm_alloc.learning.scores import HeldOut, held_out_situations

    held = HeldOut(C, held_out_situations(3, 4, 9, 100))
    before = held.coincidence_of(c.estimator.direction())
    for k in range(40):
        a = rng.integers(1, 6, size=3)
        b = rng.multinomial(int(a.sum()) - 3, [0.25] * 4) + 1
        d = c.decide(a, b, t=float(k), trigger="period")
        verdict = operator.rate(d.supply, d.demand, d.flows)
        c.learn(d, "good" if verdict else "bad")
    assert held.coincidence_of(c.estimator.direction()) > max(0.5, before)


def test_sub_situations_are_balanced_and_within_the_field() -> None:
    rng = np.random.default_rng(0)
    a, b = np.array([4, 0, 6]), np.array([1, 5, 2, 2])
    for sa, sb in sub_situations(rng, a, b, 8, 12):
        assert sa.sum() == sb.sum() and 1 <= sa.sum() <= 8
        assert (sa <= a).all() and (sb <= b).all()


# -- the trigger rule, on an injected clock --------------------------------------------------------------


def test_before_any_plan_the_rule_says_start() -> None:
    assert TriggerRule(SETTINGS).check(state(0.0)) == "start"


def test_a_lost_drone_replans_at_once_and_the_period_after_its_time() -> None:
    rule = TriggerRule(SETTINGS)
    rule.planned(100.0, np.array([5.0, 5.0, 5.0]), units=6)
    assert rule.check(state(101.0, events=frozenset({"vehicle_lost"}))) == "vehicle_lost"
    rule.planned(101.0, np.array([5.0, 5.0, 5.0]), units=6)
    assert rule.check(state(160.0)) is None
    assert rule.check(state(161.0)) == "period"


def test_battery_waits_for_the_minimum_cycle_length_and_is_not_forgotten() -> None:
    rule = TriggerRule(SETTINGS)
    rule.planned(0.0, np.array([5.0, 5.0, 5.0]), units=6)
    assert rule.check(state(3.0, events=frozenset({"battery"}))) is None
    assert rule.check(state(9.0)) is None
    assert rule.check(state(10.0)) == "battery"
    assert rule.check(state(11.0)) is None  # taken: pending cleared


def test_the_fleets_own_completions_are_no_reason_to_replan_but_new_work_is() -> None:
    rule = TriggerRule(SETTINGS)
    rule.planned(0.0, np.array([5.0, 5.0, 5.0]), units=6)
    # 3 units of class 0 done and sensed as gone: explained by the plan's own progress
    assert rule.check(state(20.0, levels=(2.0, 5.0, 5.0), done=(3.0, 0.0, 0.0))) is None
    # the same drop with nothing done: the world changed
    assert rule.check(state(21.0, levels=(2.0, 5.0, 5.0))) == "demand"
    rule.planned(21.0, np.array([2.0, 5.0, 5.0]), units=6)
    # 3 new units of class 1 appeared
    assert rule.check(state(40.0, levels=(2.0, 8.0, 5.0))) == "demand"


def test_idle_when_the_plan_is_done_and_work_remains_and_work_when_it_can_be_planned() -> None:
    rule = TriggerRule(SETTINGS)
    rule.planned(0.0, np.array([5.0, 5.0, 5.0]), units=2)
    assert rule.check(state(15.0, levels=(4.0, 4.0, 5.0), done=(1.0, 1.0, 0.0), plan_done=True,
                            open_work=False)) is None
    assert rule.check(state(16.0, levels=(4.0, 4.0, 5.0), done=(1.0, 1.0, 0.0), plan_done=True)) == "idle"
    rule.planned(16.0, np.array([0.0, 0.0, 0.0]), units=0)
    assert rule.check(state(30.0, levels=(0.0, 0.0, 0.0))) is None
    assert rule.check(state(31.0, levels=(0.0, 0.0, 0.0), flyable=True)) == "work"
