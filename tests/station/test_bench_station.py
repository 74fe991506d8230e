"""``swarm-alloc bench station`` runs against a real fleet and reports the cycle figures (no speed asserted)."""

from __future__ import annotations

import json

import pytest

from swarm_alloc import cli
from swarm_alloc.bench.station import widened_mission_text
from swarm_alloc.mission import find_mission, parse_mission


def test_the_widened_mission_is_valid_with_unique_drones() -> None:
    mission = parse_mission(widened_mission_text(find_mission("survey-10").read_text(), 23), "widened.toml")
    assert mission.n == 23
    assert [d.sysid for d in mission.drones] == list(range(1, 24))
    assert len({(d.home.lat, d.home.lon) for d in mission.drones}) == 23


@pytest.mark.timeout(240)
def test_bench_station_times_cycles_that_upload_missions(capsys: pytest.CaptureFixture[str]) -> None:
    status = cli.main(
        ["bench", "station", "--drones", "12", "--cycles", "2", "--gap", "4", "--replay-s", "0", "--json"]
    )
    assert status == 0
    figures = json.loads(capsys.readouterr().out)
    cycle = figures["cycle"]
    assert cycle["drones"] == 12 and cycle["cycles"] == 2
    assert 0 < cycle["p50_s"] <= cycle["p95_s"] <= cycle["max_s"]
    assert cycle["mean_units_planned"] > 0 and cycle["mean_missions_uploaded"] > 0
    # the last rating's commit comes after the new cycle's missions are started, and is timed there
    assert cycle["parts"]["store_rating"]["mean_s"] == 0.0
    assert cycle["after_parts"]["store_rating"]["mean_s"] > 0.0
    assert len(cycle["after_parts_per_cycle"]) == 2 and 0.0 <= cycle["after_p50_s"] <= cycle["after_max_s"]
    # the widened survey-10 learns with the station's default, not the learner survey-10 keeps for its ten drones
    assert cycle["estimator"] == "bayes" and cycle["note"] is None


def test_bench_station_times_the_learner_asked_for(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "station", "--drones", "12", "--cycles", "1", "--gap", "4", "--replay-s", "0", "--json"]
    assert cli.main([*argv, "--estimator", "gaussian"]) == 0
    assert json.loads(capsys.readouterr().out)["cycle"]["estimator"] == "gaussian"


def test_the_widened_mission_copies_classes_and_who_serves_them() -> None:
    base = find_mission("survey-10").read_text()
    mission = parse_mission(widened_mission_text(base, 20, 10), "widened.toml")
    names = [c.name for c in mission.classes]
    assert mission.m == 10 and names[:4] == ["survey", "inspect", "map", "sample"] and names[4] == "survey-2"
    assert len({(c.area.center.lat, c.area.center.lon) for c in mission.classes}) == 10
    scout = mission.drones[0]  # serves survey and map only: their copies too
    assert [names[i] for i in scout.capabilities] == ["survey", "map", "survey-2", "map-2", "survey-3"]
    assert widened_mission_text(base, 20, 4) == widened_mission_text(base, 20)
    with pytest.raises(ValueError, match="classes"):
        widened_mission_text(base, 20, 3)
