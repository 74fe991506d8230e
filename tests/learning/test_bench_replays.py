"""bench learning --parts replays: the figures read report.json's cycles right, the checks pass and fail where they
should, the estimator override reaches the station, and one short replay runs through the command."""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path
from typing import Any

import pytest

from swarm_alloc.bench.learning_replays import (
    ReplayTask,
    build_tasks,
    figures,
    format_replays,
    mission_text,
    run_replays_part,
    summarize_replays,
)
from swarm_alloc.cli import main


def fake_run(mission: str, estimator: str, seed: int, regret: list[float | None], plan: list[float | None],
             units: list[int], own: bool = False) -> dict[str, Any]:
    return {"task": {"mission": mission, "estimator": estimator, "seed": seed, "duration": None, "own": own},
            "m": 3, "n": 5,
            "estimator": estimator, "regret": regret, "plan_regret": plan, "units_planned": units,
            "coincidence": [0.1 * k for k in range(len(regret))]}


def test_figures_weight_the_flown_regret_by_units_and_skip_unscored_cycles() -> None:
    run = fake_run("demo", "bayes", 7, [0.2, None, 0.3, 0.05], [0.4, 0.1, None, 0.0], [1, 3, 2, 0])
    f = figures(run)
    assert f is not None
    assert f["prior"] == 0.2 and f["final"] == 0.05 and f["worst"] == 0.3
    assert f["flown"] == pytest.approx((0.4 * 1 + 0.1 * 3) / 4)
    assert f["coincidence"] == pytest.approx(0.3)
    assert figures(fake_run("demo", "bayes", 7, [None], [None], [0])) is None


def test_the_checks_count_the_seeds_that_pass() -> None:
    good = fake_run("demo", "bayes", 7, [0.2, 0.22, 0.08], [0.1, 0.1, 0.1], [2, 2, 2])
    bad = fake_run("demo", "bayes", 8, [0.2, 0.3, 0.15], [0.3, 0.3, 0.3], [2, 2, 2])
    seed = fake_run("demo", "seed", 7, [0.2, 0.2, 0.2], [0.2, 0.2, 0.2], [1, 1, 1])
    rows = summarize_replays([good, bad, seed])
    assert [(r["mission"], r["estimator"]) for r in rows] == [("demo", "bayes"), ("demo", "seed")]
    bayes, other = rows
    assert bayes["seeds"] == 2 and bayes["halved_passed"] == 1 and bayes["flown_passed"] == 1
    assert bayes["bounded_passed"] == 1  # 0.22 ≤ 1.25 × 0.2 but 0.3 is not
    assert bayes["curve"] == pytest.approx([0.2, 0.26, 0.115])
    assert other["halved_passed"] == 0 and other["flown_passed"] == 1 and other["bounded_passed"] == 1
    table = format_replays({"duration": "full missions", "rows": rows, "figure": None})
    assert "| demo | 3×5 | bayes | 2 | 20.00 | 11.50 | 20.00 | 26.00 | 0.200 | fail (1/2) | fail (1/2) | fail (1/2) |" \
        in table
    assert "| demo | 3×5 | seed | 1 | 20.00 | 20.00 | 20.00 | 20.00 | 0.200 | fail (0/1) | pass (1/1) | pass (1/1) |" \
        in table


def test_the_override_sets_the_estimator_and_drops_the_other_ones_options() -> None:
    seed = tomllib.loads(mission_text("survey-10", "seed"))
    assert seed["learning"]["estimator"] == "seed" and seed["learning"].get("options", {}) == {}
    own = tomllib.loads(mission_text("survey-10", "gaussian"))
    assert own["learning"]["estimator"] == "gaussian"
    tasks = build_tasks(("demo", "survey-10"), 3, 60.0)
    assert len(tasks) == 2 * 3 * 3 and {t.estimator for t in tasks} == {"bayes", "gaussian", "seed"}
    # each mission's own estimator first, and marked
    assert [(t.estimator, t.own) for t in tasks if t.mission == "demo"][::3] == [
        ("bayes", True), ("gaussian", False), ("seed", False)]
    assert [(t.estimator, t.own) for t in tasks if t.mission == "survey-10"][::3] == [
        ("gaussian", True), ("bayes", False), ("seed", False)]
    assert sorted({t.seed for t in tasks if t.mission == "demo"}) == [7, 8, 9]
    assert all(t.duration == 60.0 for t in tasks)


def test_the_part_draws_the_figure_from_its_runs(tmp_path: Path) -> None:
    def runner(task: ReplayTask) -> dict[str, Any]:
        return fake_run(task.mission, task.estimator, task.seed, [0.2, 0.1, 0.05], [0.1, 0.1, 0.1], [1, 1, 1],
                        own=task.own)

    args = argparse.Namespace(missions="demo,survey-10", seeds=2, quick=False, duration=None, jobs=2,
                              png=str(tmp_path / "learning.png"))
    result = run_replays_part(args, runner)
    assert [(r["mission"], r["estimator"], r["own"], r["seeds"]) for r in result["rows"]] == [
        ("demo", "bayes", True, 2), ("demo", "gaussian", False, 2), ("demo", "seed", False, 2),
        ("survey-10", "gaussian", True, 2), ("survey-10", "bayes", False, 2), ("survey-10", "seed", False, 2)]
    assert "| survey-10 | 3×5 | gaussian (own) | 2 |" in format_replays(result)
    assert result["figure"] == str(tmp_path / "learning-replays.png")
    assert Path(result["figure"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_one_short_replay_per_estimator_through_the_command(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "learning.png"
    args = ["bench", "learning", "--parts", "replays", "--missions", "demo", "--seeds", "1", "--duration", "150",
            "--jobs", "2", "--png", str(png), "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    rows = out["replays"]["rows"]
    assert [(r["mission"], r["estimator"], r["seeds"], r["scored"]) for r in rows] == [
        ("demo", "bayes", 1, 1), ("demo", "gaussian", 1, 1), ("demo", "seed", 1, 1)]
    for r in rows:
        assert 0.0 <= r["final"] <= 1.0 and r["prior"] >= 0.0 and r["worst"] >= r["prior"]
        assert len(r["curve"]) >= 2 and r["floor_answers"] is None  # 3×5: DESIGN §5 gives no floor
    assert (tmp_path / "learning-replays.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
