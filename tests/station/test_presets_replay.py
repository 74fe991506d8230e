"""Preset models end to end: a model kept by an earlier session, and a new session whose first answers fit it —
on the sitl_mock fleet (a real subprocess, lockstep virtual time), the station, the simulated operator, the store."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from swarm_alloc.station.replay import run_replay
from swarm_alloc.station.session import resolve_mission, simulated_operator
from swarm_alloc.station.store import Store

pytestmark = pytest.mark.timeout(300)


def _keep(store: Store, mission: str, matrix: np.ndarray, operator: str = "sim") -> int:
    m, n = matrix.shape
    session = store.start_session(mission=mission, mission_sha256="0" * 64, estimator="bayes", m=m, n=n, seed=0)
    return store.save_model(session, operator=operator, matrix=matrix, answers=200, t=0.0, final=True)


def test_a_session_whose_first_answers_fit_a_kept_model_switches_to_it_and_says_so(tmp_path: Path) -> None:
    mission = resolve_mission("demo")
    _, truth = simulated_operator(mission, 2)
    rng = np.random.default_rng(0)
    earlier = tmp_path / "earlier.db"
    with Store.open(earlier) as store:
        _keep(store, "demo", rng.uniform(0, 10, size=truth.matrix.shape))  # someone else's preference
        kept = _keep(store, "demo", np.asarray(truth.matrix))  # what this operator wanted last time
    out = tmp_path / "replay"
    run_replay("demo", seed=2, out_dir=out, duration=600.0, progress=False, models_from=earlier)
    report = json.loads((out / "report.json").read_text())
    switches = [e for e in report["events"] if e["kind"] == "preset_switch"]
    assert switches, "the first answers come from the kept model's preference"
    assert switches[0]["detail"]["model"] == kept and switches[0]["detail"]["reason"] == "start"
    assert switches[0]["detail"]["message"]
    regrets = [c["regret"] for c in report["cycles"] if c["t_start"] > switches[0]["t"]]
    assert regrets and regrets[-1] < report["cycles"][0]["regret"]
    with Store.open(out / "station.db") as store:
        sessions = store.sessions()
        latest = store.models("sim", "demo", every=True)
    assert any(model.session_id == sessions[-1].id for model in latest), "the session keeps what it learned"


def test_with_no_model_that_fits_the_session_does_not_switch(tmp_path: Path) -> None:
    mission = resolve_mission("demo")
    _, truth = simulated_operator(mission, 2)
    earlier = tmp_path / "earlier.db"
    with Store.open(earlier) as store:
        _keep(store, "demo", -np.asarray(truth.matrix))  # the opposite preference
    out = tmp_path / "replay"
    run_replay("demo", seed=2, out_dir=out, duration=400.0, progress=False, models_from=earlier)
    report = json.loads((out / "report.json").read_text())
    assert not [e for e in report["events"] if e["kind"] == "preset_switch"]
