"""The SQLite store: what goes in comes out, the schema is versioned, and a kill -9 loses no acknowledged rating."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from swarm_alloc.station.store import SCHEMA_VERSION, Store, StoreError

RATER = Path(__file__).with_name("rater_process.py")


def _session(store: Store, **overrides: object) -> int:
    fields: dict[str, object] = dict(mission="demo", mission_sha256="ab" * 32, estimator="bayes", m=2, n=3, seed=7)
    fields.update(overrides)
    return store.start_session(**fields)  # type: ignore[arg-type]


def _plan(store: Store, session_id: int, cycle: int = 0) -> int:
    return store.record_plan(
        session_id, cycle=cycle, t=10.0 * cycle, trigger="period", mode="normal", supply=[2, 1], demand=[1, 1, 1],
        flows=[[1, 1, 0], [0, 0, 1]], objective=4.5, estimate=[[1.0, 2.0, 0.5], [0.0, 1.0, 3.0]], sysids=[1, 2, 3],
    )


def test_a_rating_round_trips_with_its_situation_plan_and_estimator_state(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        sid = _session(store, initial_state={"prior": [1, 2]})
        pid = _plan(store, sid)
        rid = store.record_rating(
            sid, pid, t=12.5, answer="bad", supply=[2, 1], demand=[1, 1, 1], flows=[[1, 1, 0], [0, 0, 1]],
            effect=4.5, operator="cli", estimator="bayes", estimator_state={"weights": [0.25, 0.75]},
        )
    with Store.open(tmp_path / "s.db") as store:
        (rating,) = store.ratings([sid])
        assert rating.id == rid and rating.plan_id == pid and rating.answer == "bad" and rating.operator == "cli"
        np.testing.assert_array_equal(rating.flows, [[1, 1, 0], [0, 0, 1]])
        np.testing.assert_array_equal(rating.supply, [2, 1])
        assert store.latest_estimator_state([sid]) == ("bayes", {"weights": [0.25, 0.75]})
        (plan,) = store.plans([sid])
        np.testing.assert_allclose(plan.estimate, [[1.0, 2.0, 0.5], [0.0, 1.0, 3.0]])
        assert plan.sysids == (1, 2, 3)


def test_uploads_and_events_are_kept(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        sid = _session(store)
        pid = _plan(store, sid)
        store.record_uploads(pid, [(1, 7, True, 1, 0.02, None), (2, 5, False, 3, 1.5, "timeout")])
        store.record_event(sid, 3.0, "vehicle_lost", 2, {"after_s": 5})
        uploads = store.uploads(pid)
        assert [(u.sysid, u.ok, u.attempts, u.error) for u in uploads] == [(1, True, 1, None), (2, False, 3, "timeout")]
        (event,) = store.events([sid])
        assert (event.kind, event.sysid, event.detail) == ("vehicle_lost", 2, {"after_s": 5})


def test_numpy_values_are_stored_as_plain_json_and_non_finite_state_survives(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        sid = _session(store, config={"seed": np.int64(7), "scale": np.float32(0.5), "ok": np.bool_(True)})
        pid = _plan(store, sid)
        store.record_event(sid, 1.0, "note", None, {"done": np.arange(3), "pair": (np.int32(1), np.float64(2.5))})
        state = {"logml_ref": np.array([-np.inf, 0.25]), "missing": np.nan, "counts": np.zeros(2, dtype=np.int64)}
        store.record_rating(
            sid, pid, t=2.0, answer="good", supply=np.array([2, 1]), demand=np.array([1, 1, 1]),
            flows=np.array([[1, 1, 0], [0, 0, 1]]), effect=np.float64(1.5), operator="sim", estimator="bayes",
            estimator_state=state,
        )
        with pytest.raises(TypeError, match="not JSON-serializable: set"):
            store.record_event(sid, 3.0, "bad", None, {"what": {1, 2}})
    with Store.open(tmp_path / "s.db") as store:
        assert store.session(sid).config == {"seed": 7, "scale": 0.5, "ok": True}
        (event,) = store.events([sid])
        assert event.detail == {"done": [0, 1, 2], "pair": [1, 2.5]}
        name, restored = store.latest_estimator_state([sid])  # type: ignore[misc]
        assert name == "bayes" and restored["logml_ref"] == [-np.inf, 0.25] and restored["counts"] == [0, 0]
        assert np.isnan(restored["missing"])
        assert store.count("events", [sid]) == 1 and store.last_cycle([sid]) == 0 and store.last_cycle([]) == -1


def test_a_plan_is_rated_once_and_answers_are_checked(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        sid = _session(store)
        pid = _plan(store, sid)
        kwargs: dict[str, object] = dict(
            t=1.0, supply=[2, 1], demand=[1, 1, 1], flows=[[1, 1, 0], [0, 0, 1]], effect=0.0, operator="sim",
            estimator="bayes", estimator_state=None,
        )
        with pytest.raises(StoreError, match="answer must be one of good, bad, skip, lost"):
            store.record_rating(sid, pid, answer="maybe", **kwargs)  # type: ignore[arg-type]
        store.record_rating(sid, pid, answer="skip", **kwargs)  # type: ignore[arg-type]
        with pytest.raises(StoreError, match=f"rating of plan {pid}"):
            store.record_rating(sid, pid, answer="good", **kwargs)  # type: ignore[arg-type]
        assert [r.answer for r in store.ratings([sid])] == ["skip"]


def test_resumed_sessions_form_a_lineage(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        first = _session(store)
        second = _session(store, resumed_from=first)
        third = _session(store, resumed_from=second)
        assert store.lineage(third) == [first, second, third]
        _plan(store, first, cycle=4)
        assert store.last_cycle(store.lineage(third)) == 4


def test_schema_is_versioned_and_a_newer_database_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    with Store.open(path) as store:
        assert store.schema_version == SCHEMA_VERSION
    with sqlite3.connect(path) as raw:
        raw.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    with pytest.raises(StoreError, match="newer than this program's"):
        Store.open(path)


def test_wal_mode_is_on(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db"):
        pass
    with sqlite3.connect(tmp_path / "s.db") as raw:
        assert raw.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_a_file_that_is_not_sqlite_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "notes.db"
    path.write_text("these are not the droids\n" * 100)
    with pytest.raises(StoreError, match=r"notes\.db: not a usable SQLite database"):
        Store.open(path)
    with pytest.raises(StoreError, match="its folder does not exist"):
        Store.open(tmp_path / "missing" / "s.db")


def _run_and_kill(db: Path, seed: int, rng: np.random.Generator) -> list[int]:
    """Start the rater, let it acknowledge a random number of ratings, kill -9 it at a random moment."""
    process = subprocess.Popen(
        [sys.executable, str(RATER), str(db), str(seed)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert process.stdout is not None
    acked: list[int] = []
    wanted = int(rng.integers(2, 25))
    deadline = time.monotonic() + 120
    while len(acked) < wanted and time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            break
        acked.append(int(line.split()[1]))
    time.sleep(float(rng.uniform(0.0, 0.02)))  # land the kill anywhere, mid-transaction included
    os.kill(process.pid, signal.SIGKILL)
    rest, err = process.communicate(timeout=30)
    assert process.returncode == -signal.SIGKILL, err
    acked += [int(line.split()[1]) for line in rest.splitlines() if line.startswith("ack ")]
    assert len(acked) >= wanted, f"the rater acknowledged only {len(acked)} ratings: {err}"
    return acked


def test_kill_9_at_any_moment_loses_no_acknowledged_rating(tmp_path: Path) -> None:
    db = tmp_path / "station.db"
    rng = np.random.default_rng(20261214)
    all_acked: list[int] = []
    for round_ in range(5):
        all_acked += _run_and_kill(db, round_, rng)
        with Store.open(db) as store:
            sessions = [s.id for s in store.sessions()]
            stored = {r.id for r in store.ratings(sessions)}
            missing = sorted(set(all_acked) - stored)
            assert not missing, f"acknowledged ratings lost after kill -9 #{round_ + 1}: {missing}"
            # every stored rating has its estimator state written in the same transaction
            assert store.count("estimator_states", sessions) == len(stored)
    assert len(all_acked) >= 10
