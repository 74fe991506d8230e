"""The real ``swarm-alloc gcs`` process against a real ``sitl_mock`` fleet (both subprocesses, loopback):
``kill -9`` at a random moment loses no acknowledged rating, and ``--resume`` goes on learning from there."""

from __future__ import annotations

import json
import signal
import sqlite3
import time
from pathlib import Path

import numpy as np
import pytest

from sitl_mock.process import start_fleet
from swarm_alloc.mission import find_mission, load_mission
from swarm_alloc.station.scenario_export import write_scenario

from ..processes import LineProcess

pytestmark = pytest.mark.timeout(240)

SPEEDUP = 20.0


def acknowledged(gcs: LineProcess) -> list[int]:
    """Rating ids the station acknowledged in the lines read so far."""
    return [int(line.split("rating ")[1].split()[0]) for line in gcs.seen if " acknowledged:" in line]


def _fast_mission(tmp_path: Path) -> Path:
    text = find_mission("demo").read_text().replace("decision_period_s = 60.0", "decision_period_s = 20.0")
    path = tmp_path / "demo-fast.toml"
    path.write_text(text)
    return path


def _run_until(db: Path, mission: Path, *, resume: bool, ratings: int, rng: np.random.Generator,
               scenario: Path) -> tuple[LineProcess, list[int]]:
    args = ["gcs", "--connect", "udpin:127.0.0.1:0", "--mission", str(mission), "--operator", "sim", "--db", str(db),
            "--speedup", str(SPEEDUP), "--wait", "30"]
    gcs = LineProcess.swarm_alloc(*args, *(["--resume"] if resume else []))
    try:
        port = int(gcs.wait_for(r"listening on \S+:(\d+)").group(1))
        with start_fleet(["--scenario", str(scenario), "--gcs", f"127.0.0.1:{port}", "--speedup", str(SPEEDUP),
                          "--status-s", "0"]):
            for _ in range(ratings):
                gcs.wait_for(" acknowledged:", timeout=90)
            time.sleep(float(rng.uniform(0.0, 0.5)))  # kill at a random moment, mid-cycle or mid-commit
            gcs.kill9()
    finally:
        gcs.stop()  # a test that failed before the kill leaves no station running
    return gcs, acknowledged(gcs)


def test_kill_9_of_the_gcs_loses_no_acknowledged_rating_and_resume_goes_on_learning(tmp_path: Path) -> None:
    rng = np.random.default_rng(99)
    mission = _fast_mission(tmp_path)
    scenario = tmp_path / "scenario.toml"
    write_scenario(load_mission(mission), scenario, seed=load_mission(mission).seed)
    db = tmp_path / "gcs.db"

    first, acked = _run_until(db, mission, resume=False, ratings=3, rng=rng, scenario=scenario)
    assert first.popen.returncode == -signal.SIGKILL
    with sqlite3.connect(db) as raw:
        stored = {row[0] for row in raw.execute("SELECT id FROM ratings")}
        last_state = raw.execute("SELECT state_json FROM estimator_states ORDER BY id DESC LIMIT 1").fetchone()[0]
        (before,) = raw.execute("SELECT COUNT(*) FROM ratings").fetchone()
    assert set(acked) <= stored, f"acknowledged but lost: {sorted(set(acked) - stored)}"
    assert len(acked) >= 3

    second, acked_again = _run_until(db, mission, resume=True, ratings=2, rng=rng, scenario=scenario)
    assert any(line.startswith("resumed session 1:") for line in second.seen), second.seen[:5]
    with sqlite3.connect(db) as raw:
        sessions = raw.execute("SELECT id, resumed_from FROM sessions ORDER BY id").fetchall()
        stored = {row[0] for row in raw.execute("SELECT id FROM ratings")}
        start_state = raw.execute(
            "SELECT state_json FROM estimator_states WHERE session_id = 2 AND rating_id IS NULL"
        ).fetchone()[0]
        cycles = [row[0] for row in raw.execute("SELECT cycle FROM plans ORDER BY id")]
    assert sessions == [(1, None), (2, 1)]
    assert set(acked) | set(acked_again) <= stored
    assert len(stored) >= before + 2
    # the resumed station starts from exactly the estimator state the killed one had committed last
    assert json.loads(start_state) == json.loads(last_state)
    # and goes on counting cycles where the first session stopped
    assert cycles == sorted(cycles) and len(set(cycles)) == len(cycles)
