"""Replays over a lossy link are reproducible: the link's timeouts run on the fleet's virtual time (the station
lets it pass while its uploads and commands wait), so the same seed gives the same report however fast the
machine runs — and a timeout costs no wall time."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm_alloc.mission import find_mission
from swarm_alloc.station.replay import run_replay
from swarm_alloc.station.report import without_timing

pytestmark = pytest.mark.timeout(300)


def short_lossy_link(folder: Path) -> Path:
    """lossy-link in 4 minutes: its faults (20 % loss, duplicates, reordering, delays, a sensor failure, a burst
    of units, charlie lost, a blackout) moved into the first 240 s."""
    text = find_mission("lossy-link").read_text()
    for old, new in (
        ("duration_s = 1800.0", "duration_s = 240.0"),
        ("t_s = 930.0", "t_s = 100.0"),
        ("at_s = 900.0", "at_s = 120.0"),
        ("at_s = 600.0", "at_s = 60.0"),
        ("start_s = 1300.0", "start_s = 170.0"),
    ):
        assert old in text, old
        text = text.replace(old, new)
    path = folder / "lossy-short.toml"
    path.write_text(text.replace('name = "lossy-link"', 'name = "lossy-short"'))
    return path


def test_a_lossy_link_replay_with_the_same_seed_gives_the_same_report(tmp_path: Path) -> None:
    mission = short_lossy_link(tmp_path)
    reports = []
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        run_replay(str(mission), seed=seed, out_dir=tmp_path / name, progress=False)
        reports.append(json.loads((tmp_path / name / "report.json").read_text()))
    first, second, other = reports
    assert without_timing(first) == without_timing(second)
    assert without_timing(first) != without_timing(other)
    summary = first["summary"]
    assert summary["mission_time_s"] == pytest.approx(240.0)
    assert summary["upload_retries"] > 0 and summary["failed_uploads"] == 0  # packets were lost, and re-sent
    assert summary["lost_drones"] == [3]
    assert summary["units_done_fleet"] > 0
    # virtual time passed while the station waited for lost answers
    assert first["timing"]["lockstep_wait_steps"] > 0
    assert all("replan_wall_s" not in cycle for cycle in first["cycles"])
