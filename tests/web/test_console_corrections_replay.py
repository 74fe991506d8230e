"""The operator's own plan from the console, end to end on a lockstep ``sitl_mock`` fleet: for the running cycle it
is learned as a correction and flown (the drones' missions uploaded again), for an ended cycle awaiting its rating
it is learned through the core and not flown (:mod:`.replays`)."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from .replays import ConsoleReplay, an_edit, mission_with
from .stations import spy_on_corrections

pytestmark = pytest.mark.timeout(420)


def test_the_operators_plan_flies_for_the_running_cycle_and_is_learned_for_an_ended_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:
    learned = spy_on_corrections(monkeypatch)
    mission = mission_with(tmp_path, 'estimator = "bayes"\nmode = "normal"\nprior = "value-model"\n')
    replay = ConsoleReplay(mission, tmp_path / "out", seed=3, duration=300.0)

    # 1. the running cycle: the operator's plan replaces the flying one
    def correct_running(state: dict[str, Any]) -> tuple[int, list[list[int]], list[list[int]]] | None:
        replay.answer_all(state)
        plan = state["plan"]
        if plan is None or not plan["units_planned"] or plan["corrected"]:
            return None
        edit = an_edit(plan["flows"], plan["demand"])
        status, answer = replay.post("/api/override", {"cycle": plan["cycle"], "flows": edit})
        if status == 409:
            return None  # the cycle ended under the request: try the next one
        assert status == 200 and answer["flown"] is True and answer["correction"] is True, answer
        return plan["cycle"], plan["flows"], edit

    flown_cycle, shown, edit = replay.until(correct_running, "a running cycle to correct")
    shown_now = replay.until(lambda s: s["plan"] if s["plan"] and s["plan"]["cycle"] == flown_cycle else
                             {"ended": True}, "the corrected plan in the state")
    if "flows" in shown_now:
        assert shown_now["flows"] == edit and shown_now["corrected"] and shown_now["corrected_from"] == shown

    # 2. an ended cycle waiting for its rating: learned through the core, not flown, the rating is "skip"
    def correct_ended(state: dict[str, Any]) -> tuple[int, list[list[int]], list[list[int]]] | None:
        review = state["review"]
        if state["question"] is not None:
            replay.post("/api/answer", {"question": state["question"]["id"], "answer": "skip"})
        if review is None or review["cycle"] == flown_cycle:
            return None
        edit = an_edit(review["flows"], review["demand"])
        status, answer = replay.post("/api/override", {"cycle": review["cycle"], "flows": edit})
        assert status == 200 and answer["flown"] is False and answer["shown_plan_rated"] == "skip", answer
        return review["cycle"], review["flows"], edit

    ended_cycle, ended_shown, ended_edit = replay.until(correct_ended, "an ended cycle's rating")
    report = replay.finish()

    cycles = {c["cycle"]: c for c in report["cycles"]}
    flown = cycles[flown_cycle]
    assert flown["corrected_from"] == shown and flown["flows"] == edit and flown["rating"] == "skip"
    assert flown["units_planned"] == sum(map(sum, edit))
    # the drones were sent the operator's plan: every upload went through, and a drone got items iff it has work
    by_drone = np.asarray(edit).sum(axis=0)
    assert flown["uploads"] and all(u["ok"] for u in flown["uploads"]), flown["uploads"]
    sysids = report["mission"]["sysids"]
    for upload in flown["uploads"]:
        assert (upload["items"] > 0) == (by_drone[sysids.index(upload["sysid"])] > 0), upload
    ended = cycles[ended_cycle]
    assert ended["corrected_from"] is None and ended["flows"] == ended_shown and ended["rating"] == "skip"
    # both learned as corrections, through the core (extended by the whole decision), nothing else
    assert [([r[1:] for r in s[1:]], [r[1:] for r in c[1:]]) for _, _, s, c in learned] == [
        (shown, edit), (ended_shown, ended_edit)]
    with sqlite3.connect(tmp_path / "out" / "station.db") as db:
        kinds = [k for (k,) in db.execute("SELECT kind FROM events WHERE kind IN ('correction', 'demonstration')")]
        ratings = dict(db.execute("SELECT p.cycle, r.answer FROM ratings r JOIN plans p ON p.id = r.plan_id"))
    assert kinds == ["correction", "correction"]
    assert ratings[flown_cycle] == "skip" and ratings[ended_cycle] == "skip"
