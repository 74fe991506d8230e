"""Questions about plans not flown, and the operator's own plans, through the console's HTTP API (as the page sends
them: token header, JSON body) against a real station in this process (:mod:`.stations`); the station's part — it
asks, the console answers — is played by awaiting the operator's ``ask`` / ``rate`` as the station does."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm_alloc.planning.decision import Question
from swarm_alloc.station.questions import QuestionRecord

from .stations import Console, console_of, spy_on_corrections

SUPPLY, DEMAND = [2, 2, 1], [1, 1, 1, 1, 1]


@pytest.fixture
async def console(tmp_path: Path) -> AsyncIterator[Console]:
    async with console_of(tmp_path) as console:
        yield console


def plan(*cells: tuple[int, int]) -> np.ndarray:
    x = np.zeros((3, 5), dtype=np.int64)
    for i, j in cells:
        x[i, j] += 1
    return x


def question(kind: str, cycle: int = 0) -> Question:
    plans = (plan((0, 0), (1, 1), (2, 3)),) if kind == "rating" else (
        plan((0, 0), (1, 1), (2, 3)), plan((0, 1), (1, 0), (2, 4)))
    return Question(kind=kind, cycle=cycle, t=12.0, supply=np.array(SUPPLY), demand=np.array(DEMAND), plans=plans,
                    expected_regret=0.07 if kind == "rating" else None)


async def asking(console: Console, q: Question) -> tuple[asyncio.Task[str], dict[str, Any]]:
    """The station asks ``q``; the question as the console's state shows it."""
    task = asyncio.ensure_future(console.operator.ask(q))
    await asyncio.sleep(0)
    shown = (await console.state())["question"]
    assert shown is not None
    return task, shown


@pytest.mark.parametrize("answer", ["good", "bad", "skip"])
async def test_a_rating_question_is_shown_as_not_flown_and_answered(console: Console, answer: str) -> None:
    task, shown = await asking(console, question("rating"))
    assert shown["kind"] == "rating" and shown["answers"] == ["good", "bad", "skip"]
    assert shown["plans"] == [question("rating").plans[0].tolist()] and shown["expected_regret"] == 0.07
    assert shown["class_names"] == ["inspect", "photo", "sample"] and len(shown["effects"]) == 1
    assert (await console.state())["review"] is None  # a question is not the rating of a flown plan
    status, body = await console.post("/api/answer", {"question": shown["id"], "answer": answer})
    assert (status, body) == (200, {"ok": True})
    assert await asyncio.wait_for(task, 5.0) == answer
    assert (await console.state())["question"] is None


@pytest.mark.parametrize("answer", ["first", "second", "skip"])
async def test_a_comparison_shows_both_plans_and_takes_first_second_or_skip(console: Console, answer: str) -> None:
    task, shown = await asking(console, question("comparison"))
    assert shown["kind"] == "comparison" and shown["answers"] == ["first", "second", "skip"]
    assert shown["plans"] == [x.tolist() for x in question("comparison").plans]
    status, _ = await console.post("/api/answer", {"question": shown["id"], "answer": answer})
    assert status == 200
    assert await asyncio.wait_for(task, 5.0) == answer


@pytest.mark.parametrize(
    ("kind", "body", "says"),
    [
        ("rating", {"answer": "first"}, "a rating question takes good, bad, skip, got 'first'"),
        ("comparison", {"answer": "good"}, "a comparison question takes first, second, skip, got 'good'"),
        ("comparison", {"answer": "lost"}, "takes first, second, skip"),
        ("rating", {"answer": 1}, "answer: expected a string"),
        ("rating", {}, "answer: expected a string"),
        ("rating", {"question": "1", "answer": "good"}, "question: expected the question's number"),
        ("rating", {"question": True, "answer": "good"}, "question: expected the question's number"),
    ],
)
async def test_a_bad_answer_is_a_400_saying_why_and_the_question_stays_asked(console: Console, kind: str,
                                                                              body: dict[str, Any], says: str) -> None:
    task, shown = await asking(console, question(kind))
    status, answer = await console.post("/api/answer", {"question": shown["id"], **body})
    assert status == 400 and says in answer["error"], answer
    assert not task.done() and (await console.state())["question"]["id"] == shown["id"]
    task.cancel()


async def test_an_unknown_question_is_a_404_and_a_second_answer_a_409(console: Console) -> None:
    status, answer = await console.post("/api/answer", {"question": 1, "answer": "good"})
    assert status == 404 and "never asked" in answer["error"]  # nothing asked yet
    task, shown = await asking(console, question("comparison"))
    for number in (0, shown["id"] + 1, 10**6):
        status, answer = await console.post("/api/answer", {"question": number, "answer": "first"})
        assert status == 404, (number, answer)
    assert (await console.post("/api/answer", {"question": shown["id"], "answer": "second"}))[0] == 200
    status, answer = await console.post("/api/answer", {"question": shown["id"], "answer": "first"})
    assert status == 409 and "no longer asked" in answer["error"]  # a second console's late click
    assert await task == "second"
    # the next question gets the next number; the old one stays answered
    task, again = await asking(console, question("rating"))
    assert again["id"] == shown["id"] + 1
    assert (await console.post("/api/answer", {"question": shown["id"], "answer": "good"}))[0] == 409
    task.cancel()


async def test_a_question_not_answered_in_time_is_lost(tmp_path: Path) -> None:
    async with console_of(tmp_path, rating_timeout_s=0.05) as console:
        assert await asyncio.wait_for(console.operator.ask(question("comparison")), 5.0) == "lost"
        assert console.operator.question is None
        assert "question_timed_out" in [e["kind"] for e in (await console.state())["events"]]


async def test_the_console_corrects_no_new_plan_before_it_flies(console: Console) -> None:
    decision, _ = console.ended_cycle(SUPPLY, DEMAND)
    assert await console.operator.correct(console.review(decision)) is None


async def test_ratings_take_good_bad_skip_only_and_a_rating_not_asked_is_a_409(console: Console) -> None:
    decision, _ = console.ended_cycle(SUPPLY, DEMAND)
    rated = asyncio.ensure_future(console.operator.rate(console.review(decision)))
    await asyncio.sleep(0)
    status, answer = await console.post("/api/rate", {"cycle": decision.cycle, "answer": "first"})
    assert status == 400 and "good, bad or skip" in answer["error"]
    assert (await console.post("/api/rate", {"cycle": decision.cycle + 1, "answer": "good"}))[0] == 409
    assert (await console.post("/api/rate", {"cycle": decision.cycle, "answer": "good"}))[0] == 200
    assert await rated == "good"


# -- the operator's own plan for an ended cycle ------------------------------------------------------------------


def swapped(x: list[list[int]], capabilities: list[tuple[int, ...]]) -> list[list[int]]:
    """``x`` with two drones trading a unit of two classes (each able to do the other's)."""
    m, n = len(x), len(x[0])
    for i in range(m):
        for i2 in range(m):
            for j in range(n):
                for k in range(n):
                    if i != i2 and j != k and x[i][j] and x[i2][k] and i in capabilities[k] and i2 in capabilities[j]:
                        y = [row[:] for row in x]
                        y[i][j] -= 1
                        y[i2][k] -= 1
                        y[i][k] += 1
                        y[i2][j] += 1
                        return y
    raise AssertionError(f"no swap in {x}")


async def test_the_operators_plan_for_an_ended_cycle_is_learned_through_the_core_not_flown(
    console: Console, monkeypatch: pytest.MonkeyPatch,
) -> None:
    learned = spy_on_corrections(monkeypatch)
    decision, record = console.ended_cycle(SUPPLY, DEMAND)
    capabilities = [tuple(d.capabilities) for d in console.station.mission.drones]
    edit = swapped(decision.flows.tolist(), capabilities)
    rated = asyncio.ensure_future(console.operator.rate(console.review(decision)))
    await asyncio.sleep(0)
    status, answer = await console.post("/api/override", {"cycle": decision.cycle, "flows": edit})
    assert status == 200, answer
    assert answer == {"ok": True, "correction": True, "flown": False, "shown_plan_rated": "skip"}
    assert await rated == "skip"  # the correction is the answer: the shown plan is not rated again
    # learned once, through the core's whole decision: the field's situation and both plans, extended
    assert len(learned) == 1
    supply, demand, shown, corrected = learned[0]
    assert supply[1:] == SUPPLY and demand[1:] == DEMAND
    assert [row[1:] for row in shown[1:]] == decision.flows.tolist()
    assert [row[1:] for row in corrected[1:]] == edit
    [event] = console.events("correction")
    assert event["flown"] is False and event["shown"] == decision.flows.tolist() and event["corrected"] == edit
    assert console.events("demonstration") == []
    assert record.flows == decision.flows.tolist()  # the record of what flew is left as it was


async def test_an_unchanged_plan_for_an_ended_cycle_rates_it_good(console: Console,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    learned = spy_on_corrections(monkeypatch)
    decision, _ = console.ended_cycle(SUPPLY, DEMAND)
    rated = asyncio.ensure_future(console.operator.rate(console.review(decision)))
    await asyncio.sleep(0)
    status, answer = await console.post("/api/override", {"cycle": decision.cycle, "flows": decision.flows.tolist()})
    assert status == 200 and answer["shown_plan_rated"] == "good"
    assert await rated == "good" and learned == []


async def test_a_plan_for_no_cycle_asked_or_flying_is_a_409_and_an_infeasible_one_a_400(
    console: Console, monkeypatch: pytest.MonkeyPatch,
) -> None:
    spy_on_corrections(monkeypatch)
    decision, _ = console.ended_cycle(SUPPLY, DEMAND)
    rated = asyncio.ensure_future(console.operator.rate(console.review(decision)))
    await asyncio.sleep(0)
    flows = decision.flows.tolist()
    status, answer = await console.post("/api/override", {"cycle": decision.cycle + 7, "flows": flows})
    assert status == 409 and "neither flying nor waiting for its rating" in answer["error"]
    too_many = [row[:] for row in flows]
    too_many[0][0] += 5
    status, answer = await console.post("/api/override", {"cycle": decision.cycle, "flows": too_many})
    assert status == 400 and "units planned" in answer["error"]
    assert not rated.done()
    rated.cancel()


async def test_each_cycle_shows_its_experiment_correction_and_questions(console: Console) -> None:
    asked = QuestionRecord.of(question("comparison"))
    asked.answer, asked.t_answered = "second", 20.0
    console.ended_cycle(SUPPLY, DEMAND, experiment=True, expected_regret=0.015, questions=[asked])
    corrected_from = plan((0, 0), (1, 1), (2, 3)).tolist()
    console.ended_cycle(SUPPLY, DEMAND, corrected_from=corrected_from)
    first, second = (await console.state())["ratings"][-2:]
    assert (first["experiment"], first["expected_regret"], first["corrected"]) == (True, 0.015, False)
    assert first["questions"] == [{"kind": "comparison", "answer": "second", "t_asked": 12.0, "t_answered": 20.0,
                                   "expected_regret": None, "plans": 2}]
    assert (second["experiment"], second["corrected"], second["corrected_from"]) == (False, True, corrected_from)
    assert second["questions"] == []
