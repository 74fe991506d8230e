"""The station against ArduPilot's own ArduCopter SITL (real flight code): the demo flown by 5 vehicles, a
vehicle killed mid-mission and its work re-planned, and ``swarm-alloc gcs`` against vehicles someone else
started (``swarm-alloc fleet arducopter``).

Each test's vehicles run in their own SITL instance range (``-I``: the binary binds fixed ports per instance),
at speedup 10. Without the binary these tests skip saying how to point them at one; with ``CI=true`` they fail.
"""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

from swarm_alloc.station.arducopter_fleet import ArduCopterFleet
from swarm_alloc.station.replay import run_replay

from ..processes import LineProcess
from .arducopter_support import arducopter_binary, ardupilot_demo, items_reached

SPEEDUP = 10.0


def test_the_demo_flies_on_five_arducopter_vehicles(tmp_path: Path) -> None:
    binary = arducopter_binary()
    result = run_replay("demo", seed=1, out_dir=tmp_path, duration=300.0, progress=False, fleet="arducopter",
                        arducopter=str(binary), speedup=SPEEDUP, first_instance=60)
    report = result.report
    summary = report["summary"]
    assert summary["failed_uploads"] == 0 and summary["uploads"] >= 5
    assert summary["units_done_fleet"] >= 5, summary
    reached = items_reached(tmp_path / "session.tlog")
    assert len([s for s in range(1, 6) if reached.get(s)]) >= 4, reached
    fleet = report["fleet"]
    assert fleet["lockstep"] is False and fleet["demand_truth"] is None and fleet["vehicles_heard"] == [1, 2, 3, 4, 5]
    started = {e["sysid"] for e in report["events"] if e["kind"] == "mission_started"}
    assert len(started) >= 4, report["events"][:20]
    # the vehicles' own words (STATUSTEXT) reach the station: "PreArm: Need Position Estimate" while the EKF waits
    # for GPS (if the first arm comes before it is ready: timing), "Auto mission changed" when a re-plan replaces
    # the mission flown
    said = {e["detail"]["text"] for e in report["events"] if e["kind"] == "vehicle_says"}
    assert said & {"PreArm: Need Position Estimate", "Auto mission changed, restarted command"}, said
    assert summary["demand_rmse_raw"] is None  # nothing sensed: no demand to score


def test_a_vehicle_killed_mid_mission_has_its_work_replanned(tmp_path: Path) -> None:
    binary = arducopter_binary()
    seen: dict[str, Any] = {"station": None, "pending": None, "killed_at": None, "later": set()}

    @contextlib.asynccontextmanager
    async def capture(station: Any) -> AsyncIterator[None]:
        seen["station"] = station
        yield

    def chaos(t: float, fleet: ArduCopterFleet) -> None:
        station = seen["station"]
        if station is None:
            return
        victim = station.tracks[2]
        open_units = {uid for uid in victim.seq_units.values() if uid not in station.done_by}
        if seen["killed_at"] is None and t >= 120.0 and open_units:
            seen["pending"] = open_units
            seen["killed_at"] = t
            fleet.kill(2)
        elif seen["killed_at"] is not None:
            for sysid, track in station.tracks.items():
                if sysid != 2:
                    seen["later"].update(track.seq_units.values())
            if _taken_over(seen) and station.duration_s > t + 10.0:
                station.duration_s = t + 10.0  # seen: the mission ends soon, however busy the machine was

    # a long mission, ended by ``chaos`` once another drone has drone 2's work: waits on the takeover, not on time
    result = run_replay(str(ardupilot_demo(tmp_path, 3)), seed=2, out_dir=tmp_path / "out", duration=600.0,
                        progress=False, fleet="arducopter", arducopter=str(binary), speedup=SPEEDUP,
                        first_instance=70, chaos=chaos, console=capture)
    report = result.report
    assert seen["killed_at"] is not None, "drone 2 never had open work to lose"
    lost = [e for e in report["events"] if e["kind"] == "vehicle_lost" and e["sysid"] == 2]
    assert lost and lost[0]["t"] >= seen["killed_at"]
    after = [c for c in report["cycles"] if c["t_start"] >= lost[0]["t"]]
    assert after and after[0]["trigger"] == "vehicle_lost", [(c["t_start"], c["trigger"]) for c in report["cycles"]]
    assert all(row[1] == 0 for c in after for row in c["flows"])  # drone 2 (column 1) gets nothing more
    assert 2 in report["summary"]["lost_drones"]
    assert _taken_over(seen), f"none of drone 2's open units {sorted(seen['pending'])} went to another drone"


def _taken_over(seen: dict[str, Any]) -> set[int]:
    """Drone 2's units open when it was killed that another drone was given or did."""
    done_by = seen["station"].done_by
    return {uid for uid in seen["pending"] if uid in seen["later"] or done_by.get(uid) not in (None, 2)}


def test_gcs_flies_arducopter_vehicles_someone_else_started(tmp_path: Path) -> None:
    binary = arducopter_binary()
    mission = ardupilot_demo(tmp_path, 3)
    tlog = tmp_path / "gcs.tlog"
    gcs = LineProcess.swarm_alloc("gcs", "--connect", "udpin:127.0.0.1:0", "--mission", str(mission), "--operator",
                                  "sim", "--speedup", str(SPEEDUP), "--duration", "200", "--db",
                                  str(tmp_path / "gcs.db"), "--tlog", str(tlog))
    fleet: LineProcess | None = None
    try:
        port = gcs.wait_for(r"listening on udpin:127\.0\.0\.1:(\d+)", timeout=60).group(1)
        fleet = LineProcess.swarm_alloc("fleet", "arducopter", "--arducopter", str(binary), "--gcs",
                                        f"127.0.0.1:{port}", "--mission", str(mission), "--speedup", str(SPEEDUP),
                                        "--instance", "80")
        fleet.wait_for(r"fleet ready: 3 vehicles", timeout=30)
        gcs.wait_for(r"cycle +0 \(start\): .* → [1-9]\d* units planned, 3/3 uploads ok", timeout=90)
        gcs.wait_for(r"^done: ", timeout=120)
        assert gcs.popen.wait(30) == 0
    finally:
        gcs.stop()
        if fleet is not None:
            fleet.stop()
    assert fleet is not None and fleet.popen.returncode == 0
    reached = items_reached(tlog)
    assert all(reached.get(sysid) for sysid in (1, 2, 3)), reached


def test_the_station_flies_arducopter_vehicles_over_a_link_losing_ten_percent(tmp_path: Path) -> None:
    binary = arducopter_binary()
    mission = ardupilot_demo(tmp_path, 3)
    mission.write_text(mission.read_text() + "\n[faults]\nloss = 0.1\n")
    # 360 s of mission (36 s of wall time at speedup 10): room for a unit to be finished on a busy machine, where
    # the SITL's own simulated time runs slower than asked
    result = run_replay(str(mission), seed=3, out_dir=tmp_path / "out", duration=360.0, progress=False,
                        fleet="arducopter", arducopter=str(binary), speedup=SPEEDUP, first_instance=100)
    report = result.report
    relay = report["fleet"]["relay"]
    for direction in ("up", "down"):  # about one datagram in ten was lost each way
        share = relay["dropped"][direction] / (relay["dropped"][direction] + relay["passed"][direction])
        assert 0.05 < share < 0.15, relay
    summary = report["summary"]
    assert summary["uploads"] >= 3 and summary["failed_uploads"] <= 1, summary
    reached = items_reached(tmp_path / "out" / "session.tlog")
    assert len([s for s in (1, 2, 3) if reached.get(s)]) >= 2, reached
    assert summary["units_done_fleet"] >= 1
