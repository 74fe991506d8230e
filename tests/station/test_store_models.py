"""The store keeps the models sessions learned (per operator and mission) as presets for later sessions: what is
saved comes back exactly, most recent first, one per lineage of sessions; a version-1 database is migrated and
keeps its rows; bad input is one clear error and writes nothing."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm_alloc.learning.presets import Preset, PresetBank
from swarm_alloc.station import store as store_module
from swarm_alloc.station.store import SCHEMA_VERSION, Store, StoreError

C = np.array([[0.1, 1.0 / 3.0, 7.5], [-2.25, 1e-300, 9.999999999999998]])


def _session(store: Store, mission: str = "demo", m: int = 2, n: int = 3, resumed_from: int | None = None) -> int:
    return store.start_session(mission=mission, mission_sha256="ab" * 32, estimator="bayes", m=m, n=n, seed=7,
                               resumed_from=resumed_from)


def test_a_saved_model_comes_back_exactly_after_reopening(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    with Store.open(path) as store:
        sid = _session(store)
        model_id = store.save_model(sid, operator="ana", matrix=C, answers=12, t=340.5, final=True)
    with Store.open(path) as store:
        (model,) = store.models("ana", "demo")
        assert model.id == model_id and model.session_id == sid and model.final
        assert (model.operator, model.mission, model.m, model.n, model.answers, model.t) == ("ana", "demo", 2, 3,
                                                                                           12, 340.5)
        assert model.matrix.dtype == np.float64 and np.array_equal(model.matrix, C)  # bit for bit
        assert model.label == f"ana · demo · session {sid} · 12 answers"
        assert model.created > 0
        assert store.model(model_id).label == model.label


def test_models_are_listed_most_recent_first_one_per_session_and_bounded(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        sessions = [_session(store) for _ in range(4)]
        saved: dict[int, list[int]] = {}
        for sid in sessions:
            saved[sid] = [store.save_model(sid, operator="ana", matrix=C + j, answers=10 * j, t=float(j),
                                           final=j == 2) for j in range(3)]
            store.save_model(sid, operator="ben", matrix=C, answers=1, t=0.0)  # another operator
        other = _session(store, mission="survey-10")
        store.save_model(other, operator="ana", matrix=C, answers=1, t=0.0)  # another mission
        listed = store.models("ana", "demo")
        assert [m.id for m in listed] == [saved[sid][2] for sid in reversed(sessions)]  # the final one of each
        assert all(m.final and m.answers == 20 for m in listed)
        assert [m.id for m in store.models("ana", "demo", limit=2)] == [saved[sessions[3]][2], saved[sessions[2]][2]]
        every = store.models("ana", "demo", every=True, limit=1000)
        assert len(every) == 12 and [m.id for m in every] == sorted((m.id for m in every), reverse=True)
        assert {m.operator for m in store.models("ben", "demo")} == {"ben"}
        assert [m.session_id for m in store.models("ana", "survey-10")] == [other]
        assert store.models("carl", "demo") == []


def test_a_resumed_session_stands_for_the_sessions_it_continued(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        first = _session(store)
        store.save_model(first, operator="ana", matrix=C, answers=30, t=1.0, final=True)
        second = _session(store, resumed_from=first)
        newest = store.save_model(second, operator="ana", matrix=C + 1, answers=60, t=2.0, final=True)
        fresh = _session(store)
        other = store.save_model(fresh, operator="ana", matrix=C - 1, answers=5, t=3.0, final=True)
        third = _session(store, resumed_from=second)  # started, nothing saved yet: its ancestors still count
        assert third > 0
        assert [m.id for m in store.models("ana", "demo")] == [other, newest]


def test_the_listing_can_ask_for_one_shape(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        small, big = _session(store), _session(store, m=3, n=4)
        store.save_model(small, operator="ana", matrix=C, answers=1, t=0.0)
        wide = store.save_model(big, operator="ana", matrix=np.ones((3, 4)), answers=1, t=0.0)
        assert [m.id for m in store.models("ana", "demo", shape=(3, 4))] == [wide]
        assert len(store.models("ana", "demo")) == 2


def test_stored_models_feed_a_preset_bank(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        for k in range(3):
            store.save_model(_session(store), operator="ana", matrix=C * (k + 1) + np.eye(2, 3) * k, answers=k,
                             t=0.0, label=f"ana, morning {k}")
        presets = [Preset.of(m) for m in store.models("ana", "demo", shape=(2, 3))]
    assert [p.label for p in presets] == ["ana, morning 2", "ana, morning 1", "ana, morning 0"]
    assert [p.key for p in presets] == [3, 2, 1]
    assert PresetBank(presets).shape == (2, 3)


def test_a_saved_model_is_on_disk_before_save_returns(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    writer = Store.open(path)
    sid = _session(writer)
    model_id = writer.save_model(sid, operator="ana", matrix=C, answers=3, t=1.0)
    with sqlite3.connect(path) as raw:  # another connection, the writer still open (as if it were killed now)
        (count,) = raw.execute("SELECT COUNT(*) FROM models WHERE id = ?", (model_id,)).fetchone()
    writer.close()
    assert count == 1


# -- migration ----------------------------------------------------------------------------------------------


def _version_1_database(path: Path) -> None:
    """A database exactly as the version-1 schema made it, with a session, a plan, a rating and a state."""
    raw = sqlite3.connect(path, isolation_level=None)
    raw.execute("PRAGMA journal_mode=WAL")
    raw.executescript(f"BEGIN IMMEDIATE;{store_module._MIGRATIONS[1]}PRAGMA user_version=1;COMMIT;")
    raw.execute("INSERT INTO sessions (created, mission, mission_sha256, estimator, m, n, seed, config_json)"
                " VALUES (1.0, 'demo', 'ab', 'bayes', 2, 3, 7, '{}')")
    raw.execute("INSERT INTO plans (session_id, cycle, t, trigger, mode, supply_json, demand_json, flows_json,"
                " objective, estimate_json, sysids_json) VALUES (1, 0, 0.0, 'start', 'normal', '[2,1]', '[1,1,1]',"
                " '[[1,1,0],[0,0,1]]', 4.5, '[[1.0,2.0,0.5],[0.0,1.0,3.0]]', '[1,2,3]')")
    raw.execute("INSERT INTO ratings (session_id, plan_id, t, created, answer, supply_json, demand_json, flows_json,"
                " effect, operator) VALUES (1, 1, 5.0, 2.0, 'good', '[2,1]', '[1,1,1]', '[[1,1,0],[0,0,1]]', 4.5,"
                " 'ana')")
    raw.execute("INSERT INTO estimator_states (session_id, rating_id, t, estimator, state_json)"
                " VALUES (1, 1, 5.0, 'bayes', '{\"k\":1}')")
    raw.close()


def _tables(path: Path) -> dict[str, str]:
    with sqlite3.connect(path) as raw:
        return dict(raw.execute("SELECT name, sql FROM sqlite_master WHERE sql IS NOT NULL").fetchall())


def test_a_version_1_database_is_migrated_and_keeps_its_rows(tmp_path: Path) -> None:
    path = tmp_path / "old.db"
    _version_1_database(path)
    before = _tables(path)
    assert "models" not in before
    with Store.open(path) as store:
        assert store.schema_version == SCHEMA_VERSION == 2
        (rating,) = store.ratings([1])
        assert rating.answer == "good" and rating.operator == "ana"
        np.testing.assert_array_equal(store.plans([1])[0].estimate, [[1.0, 2.0, 0.5], [0.0, 1.0, 3.0]])
        assert store.latest_estimator_state([1]) == ("bayes", {"k": 1})
        assert store.models("ana", "demo") == []
        model_id = store.save_model(1, operator="ana", matrix=C, answers=1, t=5.0, final=True)
    after = _tables(path)
    assert {name: sql for name, sql in after.items() if name in before} == before  # the old tables untouched
    with Store.open(path) as store:  # and it opens again, as version 2, with the model
        assert store.schema_version == 2 and [m.id for m in store.models("ana", "demo")] == [model_id]


# -- bad input ----------------------------------------------------------------------------------------------

GOOD: dict[str, Any] = dict(operator="ana", matrix=C, answers=3, t=1.0)


@pytest.mark.parametrize(
    ("change", "says"),
    [
        (dict(matrix=np.ones((3, 2))), r"model\.matrix: expected shape \(2, 3\)"),
        (dict(matrix=[[1.0, np.nan, 0.0], [0.0, 0.0, 0.0]]), r"model\.matrix: expected finite entries"),
        (dict(matrix="C"), r"model\.matrix: expected a numeric \(2, 3\) matrix"),
        (dict(answers=-1), r"model\.answers: expected an integer ≥ 0"),
        (dict(answers=True), r"model\.answers"),
        (dict(answers=2.5), r"model\.answers"),
        (dict(operator=""), r"model\.operator: expected a non-empty one-line name"),
        (dict(operator="a\nb"), r"model\.operator"),
        (dict(t=float("inf")), r"model\.t: expected finite station-clock seconds"),
        (dict(label="two\nlines"), r"model\.label"),
        (dict(label="x" * 201), r"model\.label: expected a non-empty line of at most 200"),
        (dict(final=1), r"model\.final: expected True or False"),
    ],
)
def test_a_bad_model_is_one_clear_error_and_writes_nothing(tmp_path: Path, change: dict[str, Any], says: str) -> None:
    with Store.open(tmp_path / "s.db") as store:
        sid = _session(store)
        with pytest.raises(StoreError, match=says) as caught:
            store.save_model(sid, **{**GOOD, **change})
        assert str(caught.value).startswith(str(tmp_path / "s.db")) and "\n" not in str(caught.value)
        assert store.models("ana", "demo", every=True) == []


def test_a_model_of_no_session_is_refused(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        with pytest.raises(StoreError, match="no session 9"):
            store.save_model(9, **GOOD)
        with pytest.raises(StoreError, match=r"model\.session_id"):
            store.save_model("1", **GOOD)  # type: ignore[arg-type]
        with pytest.raises(StoreError, match="no model 4"):
            store.model(4)


@pytest.mark.parametrize(
    ("kwargs", "says"),
    [
        (dict(limit=0), r"limit: expected an integer in 1 … 1000"),
        (dict(limit=1001), r"limit"),
        (dict(shape=(2,)), r"shape: expected \(m, n\)"),
        (dict(shape=(2, 0)), r"shape"),
    ],
)
def test_a_bad_listing_is_one_clear_error(tmp_path: Path, kwargs: dict[str, Any], says: str) -> None:
    with Store.open(tmp_path / "s.db") as store, pytest.raises(StoreError, match=says):
        store.models("ana", "demo", **kwargs)


def test_a_damaged_model_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    with Store.open(path) as store:
        model_id = store.save_model(_session(store), **GOOD)
    with sqlite3.connect(path) as raw:
        raw.execute("UPDATE models SET matrix_json = '[[1,2' WHERE id = ?", (model_id,))
    with Store.open(path) as store, pytest.raises(StoreError, match=f"model {model_id} is damaged"):
        store.models("ana", "demo")
