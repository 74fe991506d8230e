"""The operator interface: the terminal operator shows the plan and reads good / bad / skip; sim wraps a model."""

from __future__ import annotations

import io
from collections.abc import Iterator

import numpy as np
from rich.console import Console

from swarm_alloc.station.operators import CliOperator, PlanReview, Question, SimOperator


def _review() -> PlanReview:
    flows = np.array([[2, 0, 1], [0, 1, 0]])
    return PlanReview(
        cycle=3, t=120.0, trigger="vehicle_lost", mode="normal", class_names=("survey", "deliver"),
        sysids=(1, 2, 3), supply=np.array([3, 2]), demand=np.array([2, 1, 1]), flows=flows, effect=7.25,
        estimate=np.ones((2, 3)), done=np.array([[1, 0, 0], [0, 0, 0]]), unserved=np.array([0, 1]), lost=(3,),
        notes=("drone 3 lost at t = 110 s",),
    )


def _answers(*lines: str) -> Iterator[str]:
    yield from lines
    raise EOFError


def _cli(*lines: str) -> tuple[CliOperator, io.StringIO]:
    out = io.StringIO()
    feed = _answers(*lines)
    return CliOperator(Console(file=out, width=120, color_system=None), ask=lambda _prompt: next(feed)), out


async def test_cli_operator_shows_situation_plan_and_effect_then_reads_the_answer() -> None:
    operator, out = _cli("b")
    assert await operator.rate(_review()) == "bad"
    screen = out.getvalue()
    for text in ("cycle 3", "vehicle_lost", "survey", "deliver", "drone 3", "7.25", "1✓", "drone 3 lost at"):
        assert text in screen, text


async def test_cli_operator_asks_again_on_a_bad_answer_and_skips_at_end_of_input() -> None:
    operator, out = _cli("maybe", " GOOD ")
    assert await operator.rate(_review()) == "good"
    assert "please answer g, b or s (got 'maybe')" in out.getvalue()
    operator, _ = _cli()
    assert await operator.rate(_review()) == "skip"


class _Model:
    def __init__(self, verdicts: list[bool | None]) -> None:
        self.verdicts = verdicts
        self.seen: list[np.ndarray] = []

    def rate(self, supply: np.ndarray, demand: np.ndarray, plan: np.ndarray) -> bool | None:
        self.seen.append(plan)
        return self.verdicts.pop(0)


async def test_sim_operator_maps_true_false_none_to_good_bad_lost() -> None:
    model = _Model([True, False, None])
    operator = SimOperator(model)
    assert [await operator.rate(_review()) for _ in range(3)] == ["good", "bad", "lost"]
    np.testing.assert_array_equal(model.seen[0], _review().flows)


def _question(kind: str) -> Question:
    first = np.array([[2, 0, 1], [0, 1, 0]])
    second = np.array([[0, 2, 1], [1, 0, 0]])
    plans = (first, second) if kind == "comparison" else (first,)
    return Question(kind=kind, cycle=4, t=130.0, supply=np.array([3, 2]), demand=np.array([2, 2, 1]), plans=plans,
                    expected_regret=0.08 if kind == "rating" else None)


async def test_cli_operator_marks_a_question_as_not_flown_and_shows_both_plans_of_a_comparison() -> None:
    operator, out = _cli("x", "2")
    operator.class_names, operator.sysids = ("survey", "deliver"), (1, 2, 3)
    assert await operator.ask(_question("comparison")) == "second"
    screen = out.getvalue()
    for text in ("question (not flown)", "which of these two plans", "plan 1", "plan 2", "survey", "drone 3"):
        assert text in screen, text
    assert "please answer 1, 2 or s (got 'x')" in screen
    operator, out = _cli("g")
    assert await operator.ask(_question("rating")) == "good"
    assert "would this plan be good here?" in out.getvalue() and "at least 8.0 %" in out.getvalue()
    operator, _ = _cli()
    assert await operator.ask(_question("comparison")) == "skip"
    assert await operator.correct(_review()) is None


async def test_sim_operator_answers_questions_and_corrects_only_plans_it_would_rate_bad() -> None:
    from swarm_alloc.learning.simulated_operator import SimulatedOperator

    truth = np.array([[1.0, 9.0, 1.0], [9.0, 1.0, 1.0]])
    model = SimulatedOperator(truth, seed=3)
    operator = SimOperator(model)
    worse, better = np.array([[1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 0], [1, 0, 0]])
    question = Question(kind="comparison", cycle=2, t=0.0, supply=np.array([1, 1]), demand=np.array([1, 1, 1]),
                        plans=(worse, better))
    assert await operator.ask(question) == "second"
    assert model.round == 3  # the question was asked in cycle 2: the operator's preferences of that cycle
    rating = Question(kind="rating", cycle=2, t=0.0, supply=np.array([1, 1]), demand=np.array([1, 1, 1]),
                      plans=(better,))
    assert await operator.ask(rating) == "good"
    review = PlanReview(
        cycle=3, t=0.0, trigger="period", mode="normal", class_names=("a", "b"), sysids=(1, 2, 3),
        supply=np.array([1, 1]), demand=np.array([1, 1, 1]), flows=worse, effect=0.0, estimate=truth,
        done=np.zeros((2, 3), np.int64), unserved=np.zeros(2, np.int64),
    )
    own = await operator.correct(review)
    assert own is not None and own.tolist() == better.tolist()
    assert await operator.correct(PlanReview(**{**review.__dict__, "flows": better})) is None
