"""The summary's arithmetic on made-up results: seed means over ragged curves, cycles to 95 %, recovery after
a drift, failures in the tables and the page."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from swarm_alloc.study import parse_study
from swarm_alloc.study.summary import config_rows, mean_curve, render_summary
from swarm_alloc.study.table import cycles_to, read_csv, write_tables

ROOT = Path(__file__).resolve().parents[2]
TEXT = ('schema = "swarm-alloc/study"\nversion = 1\nname = "t"\nmissions = ["drift"]\nseeds = [1, 2]\n'
        '[grid]\n"learning.estimator" = ["seed", "bayes"]\n')


def record(task: Any, curve: list[float | None], retries: int = 0) -> dict[str, Any]:
    cycles = [{"cycle": k, "coincidence": c, "retries": 0, "uploads": [], "supply": [1], "demand": [1]}
              for k, c in enumerate(curve)]
    summary = {"cycles": len(curve), "final_coincidence": curve[-1], "upload_retries": retries, "failed_uploads": 0}
    return {"key": task.key, "wall_s": 1.0, "attempts": 1, "code": "current",
            "report": {"cycles": cycles, "summary": summary}}


def test_mean_curve_stops_where_fewer_than_half_the_seeds_reach() -> None:
    mean, spread = mean_curve([[0.0, 1.0, 1.0], [1.0, 1.0], [0.5]])
    assert mean.tolist() == [0.5, 1.0]
    assert math.isclose(spread[0], np.std([0.0, 1.0, 0.5]))
    assert mean_curve([])[0].size == 0


def test_cycles_to_95_is_the_first_cycle_from_which_the_curve_stays_up() -> None:
    assert cycles_to([0.1, 0.96, 0.5, 0.95, 0.99]) == 4
    assert cycles_to([0.96, 0.97]) == 1
    assert cycles_to([0.1, 0.2]) is None
    assert cycles_to([0.96, None]) is None  # a missing last value is not "up"


def test_rows_tables_and_page_from_made_up_results(tmp_path: Path) -> None:
    study = parse_study(TEXT, "t.toml", base=ROOT)
    seed_tasks = [t for t in study.tasks if t.config == "estimator=seed"]
    bayes_tasks = [t for t in study.tasks if t.config == "estimator=bayes"]
    up = [0.2] * 5 + [0.96] * 15 + [0.3] * 3 + [0.97] * 17  # up at 6, down at the drift (20), up at 24
    records = {seed_tasks[0].key: record(seed_tasks[0], up, retries=2),
               seed_tasks[1].key: record(seed_tasks[1], up, retries=4),
               bayes_tasks[0].key: record(bayes_tasks[0], [0.1] * 40)}
    failures = {bayes_tasks[1].key: {"error": "StationError: no vehicle answered", "attempts": 2}}
    rows = {r["config"]: r for r in config_rows(study, records, failures)}
    seed, bayes = rows["estimator=seed"], rows["estimator=bayes"]
    assert (seed["finished"], seed["failed"], bayes["finished"], bayes["failed"]) == (2, 0, 1, 1)
    assert seed["drift_at"] == 20
    assert seed["cycles_to_95"] == 24
    assert seed["cycles_to_recover"] == 4
    assert seed["upload_retries"] == (3.0, 1.0)
    assert bayes["cycles_to_95"] is None and bayes["cycles_to_recover"] is None
    paths = write_tables(study, tmp_path, records, failures)
    replays = read_csv(paths["replays"])
    assert [r["status"] for r in replays] == ["ok", "ok", "ok", "failed"]
    assert replays[3]["error"] == "StationError: no vehicle answered"
    assert replays[0]["cycles_to_95"] == "24"
    assert len(read_csv(paths["cycles"])) == 40 * 3
    page = render_summary(study, records, failures)
    assert "StationError: no vehicle answered" in page and "4 (drift at 20)" in page
    assert "versions of the code" not in page
    records[seed_tasks[0].key]["code"] = "older"
    assert "computed by 2 versions of the code" in render_summary(study, records, failures)
