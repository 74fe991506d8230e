"""The study's tables (CSV, readable by ``pandas.read_csv``), built from the finished results under ``DIR``.

``cycles.csv``   one row per replay and decision cycle: the task (mission, configuration and one column per
                 grid axis, seed) and the cycle (trigger, rating, coincidence, regret, angle, objective, units,
                 uploads, retries, failed uploads, demand RMSE; a, b, X as JSON arrays)
``replays.csv``  one row per task of the study: its status (``ok`` / ``failed``), the error of a failed one,
                 and the replay's summary (cycles, ratings, final coincidence / regret / angle, work done,
                 uploads, retries, lost drones, cycles until its coincidence stays ≥ 0.95)
``timing.csv``   one row per task: attempts, the code digest that ran it, worker, wall seconds, speed over real
                 time

The first two are a function of the study file and the seeds alone: the same seeds give byte-identical files.
Wall-clock figures live only in ``timing.csv``. Rows are in the study's task order (mission, configuration,
seed), empty cells are missing values, floats are written to full precision.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm_alloc.study.spec import Study, TaskSpec

CYCLE_COLUMNS = (
    "cycle", "t_start", "t_end", "trigger", "mode", "rating", "coincidence", "regret", "plan_regret", "angle_deg",
    "objective", "effect", "units_planned", "units_done", "uploads", "retries", "failed_uploads", "supply_total",
    "demand_total", "unserved_total", "lost_drones", "demand_rmse_raw", "demand_rmse_smoothed", "supply", "demand",
    "flows",
)
REPLAY_COLUMNS = (
    "status", "error", "cycles", "ratings_good", "ratings_bad", "ratings_skip", "ratings_lost", "first_coincidence",
    "final_coincidence", "final_regret", "final_angle_deg", "cycles_to_95", "units_done_fleet", "units_total",
    "uploads", "upload_retries", "failed_uploads", "lost_drones", "demand_rmse_raw", "demand_rmse_smoothed",
    "mission_time_s",
)
TIMING_COLUMNS = ("task_id", "status", "attempts", "code", "worker", "wall_s", "replay_wall_s", "speed_x")


def task_columns(study: Study) -> list[str]:
    """The columns that say which replay a row belongs to: ids, mission, configuration, each axis, seed."""
    axes = [a if a not in ("task_id", "mission", "config", "seed", *CYCLE_COLUMNS, *REPLAY_COLUMNS)
            else f"grid.{a}" for a in study.axes]
    return ["study", "task_id", "mission", "config", *axes, "seed"]


def _task_cells(study: Study, task: TaskSpec) -> list[Any]:
    return [study.name, task.task_id, task.mission, task.config, *(task.params.get(a) for a in study.axes),
            task.seed]


def cycle_rows(study: Study, task: TaskSpec, report: Mapping[str, Any]) -> list[list[Any]]:
    """The ``cycles.csv`` rows of one finished replay."""
    rows = []
    head = _task_cells(study, task)
    for c in report.get("cycles", []):
        uploads = c.get("uploads") or []
        rows.append([
            *head, c.get("cycle"), c.get("t_start"), c.get("t_end"), c.get("trigger"), c.get("mode"),
            c.get("rating"), c.get("coincidence"), c.get("regret"), c.get("plan_regret"), c.get("angle_deg"),
            c.get("objective"), c.get("effect"), c.get("units_planned"), c.get("units_done"), len(uploads),
            c.get("retries"), c.get("failed_uploads"), _total(c.get("supply")), _total(c.get("demand")),
            _total(c.get("unserved")), len(c.get("lost") or []), c.get("demand_rmse_raw"),
            c.get("demand_rmse_smoothed"), _json(c.get("supply")), _json(c.get("demand")), _json(c.get("flows")),
        ])
    return rows


def cycles_to(values: Sequence[float | None], level: float = 0.95) -> int | None:
    """The first cycle (1-based) from which ``values`` stay ≥ ``level`` to the end; None if never
    (:func:`swarm_alloc.learning.scores.rounds_to` on the cycle axis; a missing value counts as below)."""
    import numpy as np

    from swarm_alloc.learning.scores import rounds_to

    if not values:
        return None
    curve = np.array([-math.inf if v is None else float(v) for v in values])
    return rounds_to(curve, level)


def replay_row(study: Study, task: TaskSpec, record: Mapping[str, Any] | None, failure: str | None) -> list[Any]:
    """The ``replays.csv`` row of one task: finished (``record``), failed (``failure``) or neither (not run)."""
    head = _task_cells(study, task)
    if record is None:
        return [*head, "failed" if failure else "not run", failure or "", *([None] * (len(REPLAY_COLUMNS) - 2))]
    summary = record["report"].get("summary", {})
    cycles = record["report"].get("cycles", [])
    return [
        *head, "ok", "", summary.get("cycles"), summary.get("ratings_good"), summary.get("ratings_bad"),
        summary.get("ratings_skip"), summary.get("ratings_lost"), summary.get("first_coincidence"),
        summary.get("final_coincidence"), summary.get("final_regret"), summary.get("final_angle_deg"),
        cycles_to([c.get("coincidence") for c in cycles]), summary.get("units_done_fleet"),
        summary.get("units_total"), summary.get("uploads"), summary.get("upload_retries"),
        summary.get("failed_uploads"), len(summary.get("lost_drones") or []), summary.get("demand_rmse_raw"),
        summary.get("demand_rmse_smoothed"), summary.get("mission_time_s"),
    ]


def timing_row(task: TaskSpec, record: Mapping[str, Any] | None, failure: Mapping[str, Any] | None) -> list[Any]:
    source = record if record is not None else failure
    status = "ok" if record is not None else "failed" if failure is not None else "not run"
    if source is None:
        return [task.task_id, status, None, None, None, None, None, None]
    timing = (record or {}).get("report", {}).get("timing", {})
    return [task.task_id, status, source.get("attempts"), source.get("code"), source.get("worker"),
            source.get("wall_s"), timing.get("wall_s"), timing.get("speed_x")]


def write_tables(
    study: Study,
    out_dir: Path,
    records: Mapping[str, Mapping[str, Any]],
    failures: Mapping[str, Mapping[str, Any]],
) -> dict[str, Path]:
    """Write ``cycles.csv``, ``replays.csv`` and ``timing.csv`` for every task of ``study``.

    ``records`` maps a task's key to its finished result, ``failures`` to its last failure (an ``error`` string).
    """
    columns = task_columns(study)
    cycles: list[list[Any]] = []
    replays: list[list[Any]] = []
    timing: list[list[Any]] = []
    for task in study.tasks:
        record = records.get(task.key)
        failure = failures.get(task.key) if record is None else None
        if record is not None:
            cycles += cycle_rows(study, task, record["report"])
        replays.append(replay_row(study, task, record, None if failure is None else str(failure.get("error"))))
        timing.append(timing_row(task, record, failure))
    paths = {
        "cycles": out_dir / "cycles.csv",
        "replays": out_dir / "replays.csv",
        "timing": out_dir / "timing.csv",
    }
    _write_csv(paths["cycles"], [*columns, *CYCLE_COLUMNS], cycles)
    _write_csv(paths["replays"], [*columns, *REPLAY_COLUMNS], replays)
    _write_csv(paths["timing"], list(TIMING_COLUMNS), timing)
    return paths


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of one of the study's tables as dicts of strings (``""`` = missing)."""
    with path.open(newline="", encoding="utf-8") as stream:
        return list(csv.DictReader(stream))


def _write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    partial = path.with_name(path.name + ".partial")
    with partial.open("w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(header)
        for row in rows:
            writer.writerow([_cell(v) for v in row])
    partial.replace(path)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, list | dict):
        return _json(value)
    return str(value)


def _json(value: Any) -> str:
    return "" if value is None else json.dumps(value, separators=(",", ":"))


def _total(values: Any) -> float | None:
    if not isinstance(values, list):
        return None
    return sum(v for v in values if isinstance(v, int | float))
