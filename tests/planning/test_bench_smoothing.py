"""``swarm-alloc bench smoothing``: smoothed demand is closer to the truth than raw, on the same runs."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from swarm_alloc import cli
from swarm_alloc.bench.smoothing import compare, plan_regret, realized_value, simulate_demand
from swarm_alloc.mission import find_mission, load_mission


def short_demo(duration_s: float = 600.0):  # type: ignore[no-untyped-def]
    mission = load_mission(find_mission("demo"))
    return replace(mission, timing=replace(mission.timing, duration_s=duration_s))


def test_the_same_seed_gives_the_same_run_and_another_seed_another() -> None:
    mission = short_demo(300.0)
    first, again, other = simulate_demand(mission, 3), simulate_demand(mission, 3), simulate_demand(mission, 4)
    assert np.array_equal(first.truth, again.truth)
    assert np.array_equal(first.estimates["stream"], again.estimates["stream"])
    assert not np.array_equal(first.estimates["raw"], other.estimates["raw"])
    assert first.truth.shape == (mission.timing.cycles, mission.m)


def test_streamed_kalman_beats_raw_readings_at_the_demos_noise() -> None:
    summary = compare(short_demo(), [0, 1])
    raw = summary["estimates"]["raw"]
    for name in ("stream", "count"):
        assert summary["estimates"][name]["rmse"] < raw["rmse"]
        assert summary["estimates"][name]["regret"] <= raw["regret"]


def test_regret_counts_work_planned_for_units_that_are_not_there() -> None:
    value = np.array([[2.0, 1.0], [1.0, 3.0]])
    flows = np.array([[2, 0], [0, 2]])
    assert realized_value(value, flows, np.array([2.0, 2.0])) == pytest.approx(10.0)
    assert realized_value(value, flows, np.array([1.0, 2.0])) == pytest.approx(8.0)
    truth = np.array([[2.0, 2.0]])
    assert plan_regret(value, truth, truth, np.array([2, 2])) == pytest.approx(0.0)
    assert plan_regret(value, truth, np.array([[4.0, 0.0]]), np.array([2, 2])) > 0.0


def test_the_command_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    status = cli.main(["bench", "smoothing", "--duration", "240", "--seeds", "1", "--json"])
    assert status == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["estimates"]) == {"raw", "snapshot", "stream", "count"}
    assert report["mission"] == "demo" and report["noise_sigma"] == pytest.approx(1.5)
