"""Questions about plans not flown, and corrections that fly, end to end: the sitl_mock fleet (a real subprocess,
lockstep virtual time), the station, the simulated operator and the store."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from swarm_alloc.mission import find_mission
from swarm_alloc.station.replay import run_replay

pytestmark = pytest.mark.timeout(300)


def _mission(tmp: Path, learning: str) -> Path:
    text = Path(find_mission("demo")).read_text()
    head, _, _ = text.partition("[learning]")
    path = tmp / "demo-questions.toml"
    path.write_text(head + "[learning]\n" + learning)
    return path


@pytest.fixture(scope="module")
def asked(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("questions")
    mission = _mission(tmp, 'estimator = "bayes"\nmode = "experiment"\nprior = "value-model"\ncandidates = 8\n'
                            'questions = ["rating", "comparison"]\nquestions_per_hour = 3600\ncorrections = true\n')
    run_replay(str(mission), seed=2, out_dir=tmp / "out", duration=240.0, progress=False)
    return tmp / "out"


def _fits(plan: np.ndarray, supply: list[int], demand: list[int]) -> bool:
    return bool((plan >= 0).all() and (plan.sum(axis=1) <= supply).all() and (plan.sum(axis=0) <= demand).all())


def test_questions_about_plans_not_flown_are_asked_in_turn_and_answered(asked: Path) -> None:
    report = json.loads((asked / "report.json").read_text())
    questions = [q for c in report["cycles"] for q in c["questions"]]
    kinds = [q["kind"] for q in questions]
    assert "comparison" in kinds
    for q in questions:
        plans = [np.array(x) for x in q["plans"]]
        assert len(plans) == (2 if q["kind"] == "comparison" else 1)
        assert all(_fits(x, q["supply"], q["demand"]) for x in plans)
        allowed = ("first", "second", "lost") if q["kind"] == "comparison" else ("good", "bad", "lost")
        assert q["answer"] in allowed and q["t_answered"] >= q["t_asked"]
        assert len(q["plan_regrets"]) == len(plans)
    assert report["summary"]["questions"] == len(questions)
    with sqlite3.connect(asked / "station.db") as db:
        stored = db.execute("SELECT COUNT(*) FROM events WHERE kind = 'question'").fetchone()[0]
        states = db.execute("SELECT COUNT(*) FROM estimator_states WHERE rating_id IS NULL AND t > 0").fetchone()[0]
    assert stored == len(questions)
    assert states == len(questions), "each answer is committed with the estimator's state after it (--resume)"


def test_a_corrected_plan_is_the_one_flown_and_is_not_rated_again(asked: Path) -> None:
    report = json.loads((asked / "report.json").read_text())
    corrected = [c for c in report["cycles"] if c["corrected_from"] is not None]
    assert corrected, "the simulated operator rates most early plans bad, so some must have been corrected"
    for c in corrected:
        flows = np.array(c["flows"])
        assert flows.tolist() != c["corrected_from"]
        assert _fits(flows, c["field_supply"], c["field_demand"])
        assert sum(map(sum, c["flows"])) == c["units_planned"]
        assert all(u["ok"] for u in c["uploads"]) and c["rating"] == "skip"
        # the drones were sent the corrected plan: each drone's uploaded items cover its own units
        by_drone = flows.sum(axis=0)
        for upload in c["uploads"]:
            j = report["mission"]["sysids"].index(upload["sysid"])
            assert (upload["items"] > 0) == (by_drone[j] > 0)
    assert report["summary"]["corrections"] == len(corrected)
