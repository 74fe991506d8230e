"""A person answers when they do: the station keeps flying meanwhile, and a late answer is learned for the cycle it
was asked about. A real lockstep ``sitl_mock`` fleet (subprocess, loopback UDP) and the real store."""

from __future__ import annotations

import asyncio
import json
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from swarm_alloc.planning.decision import Answer, PlanReview, Question
from swarm_alloc.station.replay import run_replay

pytestmark = pytest.mark.timeout(240)

PLANNED = re.compile(r"cycle\s+(\d+) \(")


class SlowPerson:
    """Answers cycle 0 only once the station has planned cycle 2; every later question at once."""

    name = "slow"
    interactive = True

    def __init__(self) -> None:
        self.asked: list[int] = []
        self.questions: list[int] = []
        self.planned: list[int] = []
        self.ready: asyncio.Event | None = None

    def log(self, line: str) -> None:
        match = PLANNED.search(line)
        if match and "planned" in line:
            self.planned.append(int(match.group(1)))
            if int(match.group(1)) >= 2 and self.ready is not None:
                self.ready.set()

    async def rate(self, review: PlanReview) -> Answer:
        self.asked.append(review.cycle)
        if review.cycle == 0:
            self.ready = asyncio.Event()
            if max(self.planned, default=0) >= 2:
                self.ready.set()
            try:
                await asyncio.wait_for(self.ready.wait(), 60.0)
            except TimeoutError:
                return "lost"
            return "bad"
        return "good"

    async def ask(self, question: Question) -> str:
        """Questions about plans not flown are skipped (this person only rates what flies)."""
        self.questions.append(question.cycle)
        return "skip"

    async def correct(self, review: PlanReview) -> None:
        return None


def test_the_station_flies_on_while_an_answer_is_pending_and_learns_it_for_its_own_cycle(tmp_path: Path) -> None:
    person = SlowPerson()
    run_replay("demo", seed=5, out_dir=tmp_path, duration=200.0, progress=False, operator=person, log=person.log)
    report = json.loads((tmp_path / "report.json").read_text())
    cycles = report["cycles"]
    assert len(cycles) >= 3
    assert cycles[0]["rating"] == "bad"  # the late answer, on its own cycle
    assert all(c["rating"] in ("good", "skip") for c in cycles[1:])
    assert person.asked == [c["cycle"] for c in cycles if c["units_planned"] > 0]
    with sqlite3.connect(tmp_path / "station.db") as db:
        db.row_factory = sqlite3.Row
        first = db.execute(
            "SELECT r.t AS answered, r.flows_json AS flows, p.cycle AS cycle"
            " FROM ratings r JOIN plans p ON p.id = r.plan_id ORDER BY r.id LIMIT 1"
        ).fetchone()
    assert first["cycle"] == 0
    assert np.array_equal(np.asarray(json.loads(first["flows"])), np.asarray(cycles[0]["flows"]))
    # answered after two more cycles were planned: the station kept stepping (and re-planning) meanwhile
    assert first["answered"] >= cycles[2]["t_start"]
