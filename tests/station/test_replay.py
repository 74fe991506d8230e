"""End-to-end replays: the sitl_mock fleet (a real subprocess on loopback, lockstep virtual time), the station,
the simulated operator and the store — a few decision cycles each, so that CI stays fast."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest
from pymavlink import mavutil

from swarm_alloc.mission import find_mission
from swarm_alloc.station.replay import run_replay
from swarm_alloc.station.report import without_timing

pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def short_replay(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay")
    run_replay("demo", seed=3, out_dir=out, duration=150.0, progress=False)
    return out


def test_short_replay_writes_a_report_with_one_record_per_cycle(short_replay: Path) -> None:
    report = json.loads((short_replay / "report.json").read_text())
    assert report["format"] == "swarm-alloc-report/1"
    cycles = report["cycles"]
    assert len(cycles) >= 2
    assert [c["cycle"] for c in cycles] == list(range(len(cycles)))
    for c in cycles:
        assert c["rating"] in ("good", "bad", "skip", "lost")
        assert 0.0 <= c["coincidence"] <= 1.0 and c["regret"] >= 0.0 and 0.0 <= c["angle_deg"] <= 180.0
        assert c["t_end"] >= c["t_start"]
        assert all(u["ok"] for u in c["uploads"]), c["uploads"]
        assert sum(map(sum, c["flows"])) == c["units_planned"]
        assert c["demand_rmse_smoothed"] is not None
    assert cycles[0]["trigger"] == "start"
    assert report["summary"]["cycles"] == len(cycles)
    assert report["summary"]["mission_time_s"] == pytest.approx(150.0)
    # the fleet completed work, and the station saw it complete (MISSION_ITEM_REACHED, then the next item)
    assert report["summary"]["units_done_fleet"] > 0
    assert report["summary"]["units_done_seen_by_station"] > 0
    # smoothing helps at the demo's noise
    assert report["summary"]["demand_rmse_smoothed"] < report["summary"]["demand_rmse_raw"]


def test_every_rating_of_the_report_is_in_the_store_with_its_estimator_state(short_replay: Path) -> None:
    report = json.loads((short_replay / "report.json").read_text())
    with sqlite3.connect(short_replay / "station.db") as db:
        answers = [row[0] for row in db.execute("SELECT answer FROM ratings ORDER BY id")]
        states = db.execute("SELECT COUNT(*) FROM estimator_states WHERE rating_id IS NOT NULL").fetchone()[0]
        uploads = db.execute("SELECT COUNT(*) FROM uploads").fetchone()[0]
    assert answers == [c["rating"] for c in report["cycles"]]
    assert states == len(answers)
    assert uploads == sum(len(c["uploads"]) for c in report["cycles"])


def test_replay_writes_tlog_mission_files_and_html(short_replay: Path) -> None:
    log = mavutil.mavlink_connection(str(short_replay / "session.tlog"))
    kinds = set()
    while (message := log.recv_match()) is not None:
        kinds.add(message.get_type())
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "NAMED_VALUE_FLOAT", "MISSION_ITEM_INT", "MISSION_ACK"} <= kinds
    waypoints = sorted((short_replay / "missions").glob("drone-*.waypoints"))
    plans = sorted((short_replay / "missions").glob("drone-*.plan"))
    assert waypoints and len(waypoints) == len(plans)
    assert waypoints[0].read_text().startswith("QGC WPL 110\n")
    assert json.loads(plans[0].read_text())["fileType"] == "Plan"
    page = (short_replay / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 4


def test_the_same_seed_gives_the_same_report(tmp_path: Path) -> None:
    reports = []
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        run_replay("demo", seed=seed, out_dir=tmp_path / name, duration=70.0, progress=False)
        reports.append(json.loads((tmp_path / name / "report.json").read_text()))
    assert without_timing(reports[0]) == without_timing(reports[1])
    assert without_timing(reports[0]) != without_timing(reports[2])
    assert reports[0]["timing"]["lockstep_steps_ahead"] > 50  # the fleet stepped while the station worked


def test_a_lost_drone_is_noticed_and_its_work_replanned_within_5_s(tmp_path: Path) -> None:
    text = find_mission("demo").read_text()
    mission = tmp_path / "demo-loses-2.toml"
    mission.write_text(text + "\n[[faults.vehicle_lost]]\nsysid = 2\nat_s = 40.0\n")
    result = run_replay(str(mission), seed=3, out_dir=tmp_path / "out", duration=90.0, progress=False)
    report = result.report
    lost_events = [e for e in report["events"] if e["kind"] == "vehicle_lost"]
    assert [e["sysid"] for e in lost_events] == [2]
    detected = lost_events[0]["t"]
    assert 40.0 + 5.0 <= detected <= 40.0 + 5.0 + 2.0  # 5 s without a HEARTBEAT (+ one look)
    replans = [c for c in report["cycles"] if c["trigger"] == "vehicle_lost"]
    assert len(replans) == 1
    replan = replans[0]
    assert replan["t_start"] - detected <= 5.0
    column = report["mission"]["sysids"].index(2)
    assert replan["demand"][column] == 0 and all(row[column] == 0 for row in replan["flows"])
    assert 2 in replan["lost"]
    assert replan["units_planned"] > 0  # the others took work on
