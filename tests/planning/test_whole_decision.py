"""The whole decision: the extended problem, and the core that flies the best plan and asks about experiments."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.planning.decision import DecisionCore, Question
from swarm_alloc.planning.whole_decision import (
    WholeDecision,
    extend_matrix,
    extend_plan,
    extend_situation,
    strip_matrix,
    whole_plan,
)
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import is_optimal, reduced_vector

C = np.array([[9.0, 1.0, 5.0, 2.0], [1.0, 8.0, 2.0, 6.0], [4.0, 3.0, -2.0, 1.0]])


class Recorder:
    """An extended learner that plans with a fixed matrix, draws fixed samples and records what it is told."""

    name = "recorder"

    def __init__(self, value: np.ndarray, samples: Sequence[np.ndarray] = ()) -> None:
        self.value = extend_matrix(value)
        self.m, self.n = self.value.shape
        self.samples = [extend_matrix(s) for s in samples] or [self.value]
        self.seen: list[tuple[str, tuple[object, ...]]] = []
        self.experiment: np.ndarray | None = None

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None:
        self.seen.append(("rating", (np.asarray(supply), np.asarray(demand), np.asarray(plan), good)))

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike,
                           other: ArrayLike) -> None:
        self.seen.append(("comparison", (np.asarray(preferred), np.asarray(other))))

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike,
                           corrected: ArrayLike) -> None:
        self.seen.append(("correction", (np.asarray(shown), np.asarray(corrected))))

    def matrix(self) -> np.ndarray:
        return self.value

    def sample_matrices(self, count: int) -> np.ndarray:
        return np.stack([self.samples[k % len(self.samples)] for k in range(count)])

    def choose(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, np.ndarray]:
        self.seen.append(("choose", ()))
        a, b = candidates[0]
        value = self.value if self.experiment is None else extend_matrix(self.experiment)
        return 0, solve_transport(value, a, b).flows

    def choose_comparison(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, np.ndarray,
                                                                                            np.ndarray]:
        a, b = candidates[0]
        other = extend_matrix(self.experiment if self.experiment is not None else -strip_matrix(self.value))
        return 0, solve_transport(self.value, a, b).flows, solve_transport(other, a, b).flows

    def state(self) -> dict[str, object]:
        return {"name": self.name}


def test_the_extended_problem_reduces_to_c_itself_and_its_plans_balance() -> None:
    a, b = np.array([4, 3, 5]), np.array([2, 2, 2, 2])
    a_ext, b_ext = extend_situation(a, b)
    assert a_ext.sum() == b_ext.sum() == a.sum() + b.sum()
    assert reduced_vector(extend_matrix(C)).tolist() == C.ravel().tolist()
    x = whole_plan(C, a, b)
    x_ext = extend_plan(x, a, b)
    assert x_ext.sum(axis=1).tolist() == a_ext.tolist() and x_ext.sum(axis=0).tolist() == b_ext.tolist()
    assert is_optimal(x_ext, extend_matrix(C))
    assert strip_matrix(extend_matrix(C)).tolist() == C.tolist()


def test_the_best_whole_plan_leaves_work_worth_less_than_nothing_undone() -> None:
    # drone 3 can only do class 3 at −2 per unit: the DTP ships it anyway, the whole decision leaves it idle
    a, b = np.array([0, 0, 4]), np.array([0, 0, 2, 0])
    assert solve_transport(C, a, b).flows[2, 2] == 2
    assert whole_plan(C, a, b).sum() == 0


def test_a_plan_beyond_the_situation_cannot_be_extended() -> None:
    with pytest.raises(InvalidProblemError, match="row sums"):
        extend_plan(np.array([[3, 0], [0, 0]]), np.array([2, 2]), np.array([3, 3]))


def test_the_core_learns_the_field_situation_with_what_the_plan_leaves() -> None:
    inner = Recorder(C)
    core = DecisionCore(inner, whole_decision=True)
    a, b = np.array([4, 3, 5]), np.array([2, 2, 2, 2])
    decision = core.decide(a, b, t=0.0, trigger="start")
    assert decision.supply.tolist() == a.tolist() and decision.demand.tolist() == b.tolist()
    assert core.learn(decision, "bad")
    kind, (sa, _sb, plan, good) = inner.seen[-1]
    assert kind == "rating" and good is False
    assert np.asarray(sa).tolist() == extend_situation(a, b)[0].tolist()
    assert np.asarray(plan).tolist() == extend_plan(decision.flows, a, b).tolist()
    assert WholeDecision(inner).matrix().tolist() == C.tolist()


def test_an_experiment_over_the_budget_is_asked_about_and_the_best_plan_flies() -> None:
    inner = Recorder(C, samples=[C])
    inner.experiment = C[:, ::-1].copy()  # the learner's experiment: a plan of a quite different matrix
    core = DecisionCore(inner, mode="experiment", whole_decision=True, experiment_budget=0.02, candidates=1)
    a, b = np.array([4, 3, 5]), np.array([3, 3, 3, 3])
    decision = core.decide(a, b, t=5.0, trigger="start")
    assert decision.flows.tolist() == whole_plan(C, a, b).tolist()
    assert decision.choice is None and decision.question is not None
    question = decision.question
    assert question.kind == "rating" and question.expected_regret is not None and question.expected_regret > 0.02
    assert question.plans[0].tolist() == whole_plan(inner.experiment, a, b).tolist()
    assert core.learn_question(question, "good")
    assert inner.seen[-1][0] == "rating"


def test_an_experiment_within_the_budget_flies() -> None:
    inner = Recorder(C, samples=[C])
    inner.experiment = C * 1.01  # the same decisions: no expected regret
    core = DecisionCore(inner, mode="experiment", whole_decision=True, experiment_budget=0.02, candidates=1)
    decision = core.decide(np.array([4, 3, 5]), np.array([3, 3, 3, 3]), t=0.0, trigger="start")
    assert decision.choice == 0 and decision.question is None
    assert decision.expected_regret == pytest.approx(0.0)


def test_the_least_expected_regret_bounds_every_plans_over_the_same_draws() -> None:
    rng = np.random.default_rng(4)
    samples = [C + rng.normal(0.0, 3.0, C.shape) for _ in range(6)]
    core = DecisionCore(Recorder(C, samples=samples), whole_decision=True, regret_samples=6)
    a, b = np.array([4, 3, 5]), np.array([3, 3, 3, 3])
    draws, bests = core.regret_draws(a, b)
    bound = core.least_expected_regret(a, b, draws, bests)
    assert bound > 0.0  # the draws disagree: no plan is best for all of them
    plans = [whole_plan(c, a, b) for c in [*samples, C[:, ::-1]]]
    # plans that leave work undone, and one that does nothing
    plans += [np.minimum(x, rng.integers(0, 2, x.shape)) for x in plans] + [np.zeros_like(plans[0])]
    regrets = [core._mean_regret(draws, bests, x) for x in plans]
    assert min(regrets) >= bound - 1e-12
    assert regrets[0] == pytest.approx(core.expected_regret(a, b, plans[0]))  # the same draws, drawn again


def test_asking_no_ratings_the_core_chooses_no_experiment_when_none_could_fly() -> None:
    a, b = np.array([4, 3, 5]), np.array([3, 3, 3, 3])
    spread = Recorder(C, samples=[C, C[:, ::-1], C[::-1]])
    core = DecisionCore(spread, mode="experiment", whole_decision=True, experiment_budget=0.02, candidates=1,
                        rating_questions=False)
    decision = core.decide(a, b, t=0.0, trigger="start")
    assert ("choose", ()) not in spread.seen and core.skipped_experiments == 1
    assert decision.choice is None and decision.flows.tolist() == whole_plan(C, a, b).tolist()
    # the posterior sure of C: the best plan is within any budget, so an experiment is chosen, and flies
    sure = Recorder(C, samples=[C])
    sure.experiment = C * 1.01
    core = DecisionCore(sure, mode="experiment", whole_decision=True, experiment_budget=0.02, candidates=1,
                        rating_questions=False)
    decision = core.decide(a, b, t=0.0, trigger="start")
    assert ("choose", ()) in sure.seen and core.skipped_experiments == 0
    assert decision.choice == 0 and decision.expected_regret == pytest.approx(0.0)


def test_without_a_budget_every_experiment_flies_as_the_benchmark_protocol_says() -> None:
    inner = Recorder(C)
    inner.experiment = C[:, ::-1].copy()
    core = DecisionCore(inner, mode="experiment", whole_decision=True, candidates=1)
    decision = core.decide(np.array([4, 3, 5]), np.array([3, 3, 3, 3]), t=0.0, trigger="start")
    assert decision.choice == 0 and decision.question is None


def test_comparisons_and_corrections_reach_the_learner() -> None:
    inner = Recorder(C)
    core = DecisionCore(inner, whole_decision=True)
    a, b = np.array([4, 3, 5]), np.array([3, 3, 3, 3])
    decision = core.decide(a, b, t=0.0, trigger="start")
    question = core.compare(a, b, t=1.0)
    assert isinstance(question, Question) and question.kind == "comparison"
    assert core.learn_question(question, "second")
    kind, (preferred, other) = inner.seen[-1]
    assert np.asarray(other).tolist() == extend_plan(question.plans[0], a, b).tolist()
    assert kind == "comparison"
    assert np.asarray(preferred).tolist() == extend_plan(question.plans[1], a, b).tolist()
    assert not core.learn_question(question, "skip")
    with pytest.raises(InvalidProblemError, match="answer"):
        core.learn_question(question, "good")
    own = decision.flows.copy()
    i = int(np.argmax(own.sum(axis=1)))
    j = int(np.argmax(own[i]))
    own[i, j] -= 1  # one unit fewer: a plan for the same field
    flown = core.learn_correction(decision, own)
    assert flown.flows.tolist() == own.tolist() and flown.cycle == decision.cycle
    assert inner.seen[-1][0] == "correction"
    with pytest.raises(InvalidProblemError, match="corrected"):
        core.learn_correction(decision, own + 10)
