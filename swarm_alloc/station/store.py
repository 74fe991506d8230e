"""The ground station's persistent store: SQLite in WAL mode.

What is kept (one database file, any number of sessions):

    sessions           one row per run of the station (mission, its SHA-256, estimator, m × n, seed,
                       ``resumed_from`` when ``--resume`` continued an earlier session)
    plans              every plan made: cycle number, time (s, station clock), trigger, mode,
                       supply a (m,), demand b (n,), flows X (m, n), objective Σ ĉ·x, estimate Ĉ (m, n), sysids
    uploads            every mission upload: plan, sysid, item count, ok, attempts, seconds, error
    ratings            every rating: the plan it rates, the answer (good / bad / skip / lost), the situation
                       {a, b} and plan X it was given on, the effect L(X) shown, who rated
    estimator_states   the estimator's ``state()`` (JSON) after each rating, and the one a session starts from
    events             anything else worth a line: vehicle found/lost, triggers, upload failures, …
    models             game matrices C (m, n) sessions learned, per operator and mission: the presets a later
                       session may start from or switch back to (:mod:`~swarm_alloc.station.stored_models`)

Durability contract: :meth:`Store.record_rating` writes the rating *and* the estimator state after it in one
transaction and returns only after that transaction has committed (``synchronous=FULL``: the WAL is synced to
disk) and has been copied into the database file (a passive checkpoint): a rating is acknowledged to the
operator only once it has a rating id, so a ``kill -9`` at any moment loses no acknowledged rating, and a WAL
damaged later holds none. A killed process leaves the WAL behind; the next open recovers it.

Checked on open (:meth:`Store.open`), each refusal one :class:`StoreError` naming the file and what to do:
the path is a regular file (not ``/dev/null``, not a folder); the WAL, read before SQLite touches it
(:func:`check_wal`), holds no committed transaction that SQLite would silently drop (SQLite applies the
frames up to the first one whose checksum fails and ignores the rest — after a flipped bit, the rest
includes acknowledged ratings); the file is SQLite, from this schema or an older one; ``PRAGMA quick_check``
finds the pages and b-trees whole (``integrity_check`` also compares every index with its table: 4–5× the
time on a store of many small rows); and the store can be written (a read-only file or folder).

The schema is versioned with ``PRAGMA user_version`` (:data:`SCHEMA_VERSION`); a database from a newer version
is refused with :class:`StoreError`, one from an older version is migrated in place (1 → 2 adds ``models``, and
changes no table a version-1 file has).

Arrays are stored as JSON lists (small: m × n ≤ a few thousand cells). Times are the station clock's seconds
(the fleet's virtual time in a replay, monotonic time against a real fleet) plus a wall-clock ``created``
stamp where useful.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import stat
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import StoreError as StoreError  # defined in errors; still importable from here
from swarm_alloc.station.jsonable import jsonable
from swarm_alloc.station.stored_models import (
    SCHEMA_V2,
    ModelRecord,
    check_listing,
    check_model,
    model_from_row,
    newest_per_lineage,
)
from swarm_alloc.station.wal_check import check_wal

#: the schema version written into ``PRAGMA user_version``
SCHEMA_VERSION = 2

#: answers a rating may carry; ``lost`` = the operator's answer never arrived (feedback channel lost it)
Answer = Literal["good", "bad", "skip", "lost"]
ANSWERS: tuple[str, ...] = ("good", "bad", "skip", "lost")

_SCHEMA_V1 = """
CREATE TABLE sessions (
    id INTEGER PRIMARY KEY,
    created REAL NOT NULL,
    mission TEXT NOT NULL,
    mission_sha256 TEXT NOT NULL,
    estimator TEXT NOT NULL,
    m INTEGER NOT NULL,
    n INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    resumed_from INTEGER REFERENCES sessions(id),
    config_json TEXT NOT NULL DEFAULT '{}'
);
CREATE TABLE plans (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    cycle INTEGER NOT NULL,
    t REAL NOT NULL,
    trigger TEXT NOT NULL,
    mode TEXT NOT NULL,
    supply_json TEXT NOT NULL,
    demand_json TEXT NOT NULL,
    flows_json TEXT NOT NULL,
    objective REAL NOT NULL,
    estimate_json TEXT NOT NULL,
    sysids_json TEXT NOT NULL
);
CREATE INDEX plans_by_session ON plans(session_id, cycle);
CREATE TABLE uploads (
    id INTEGER PRIMARY KEY,
    plan_id INTEGER NOT NULL REFERENCES plans(id),
    sysid INTEGER NOT NULL,
    items INTEGER NOT NULL,
    ok INTEGER NOT NULL,
    attempts INTEGER NOT NULL,
    seconds REAL NOT NULL,
    error TEXT
);
CREATE TABLE ratings (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    plan_id INTEGER NOT NULL UNIQUE REFERENCES plans(id),
    t REAL NOT NULL,
    created REAL NOT NULL,
    answer TEXT NOT NULL CHECK (answer IN ('good', 'bad', 'skip', 'lost')),
    supply_json TEXT NOT NULL,
    demand_json TEXT NOT NULL,
    flows_json TEXT NOT NULL,
    effect REAL NOT NULL,
    operator TEXT NOT NULL
);
CREATE INDEX ratings_by_session ON ratings(session_id);
CREATE TABLE estimator_states (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    rating_id INTEGER REFERENCES ratings(id),
    t REAL NOT NULL,
    estimator TEXT NOT NULL,
    state_json TEXT NOT NULL
);
CREATE INDEX states_by_session ON estimator_states(session_id, id);
CREATE TABLE events (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    t REAL NOT NULL,
    kind TEXT NOT NULL,
    sysid INTEGER,
    detail_json TEXT NOT NULL DEFAULT '{}'
);
CREATE INDEX events_by_session ON events(session_id, t);
"""

#: migrations: version reached → the SQL that gets there from the version before it
_MIGRATIONS: dict[int, str] = {1: _SCHEMA_V1, 2: SCHEMA_V2}


@dataclass(frozen=True)
class SessionRecord:
    """One row of ``sessions``."""

    id: int
    created: float
    mission: str
    mission_sha256: str
    estimator: str
    m: int
    n: int
    seed: int
    resumed_from: int | None
    config: dict[str, Any]


@dataclass(frozen=True)
class PlanRecord:
    """One row of ``plans``; arrays as numpy (supply (m,), demand (n,), flows (m, n) int64, estimate (m, n))."""

    id: int
    session_id: int
    cycle: int
    t: float
    trigger: str
    mode: str
    supply: np.ndarray
    demand: np.ndarray
    flows: np.ndarray
    objective: float
    estimate: np.ndarray
    sysids: tuple[int, ...]


@dataclass(frozen=True)
class RatingRecord:
    """One row of ``ratings``: the answer with the situation {a, b} and plan X it was given on."""

    id: int
    session_id: int
    plan_id: int
    t: float
    answer: str
    supply: np.ndarray
    demand: np.ndarray
    flows: np.ndarray
    effect: float
    operator: str


@dataclass(frozen=True)
class UploadRecord:
    """One row of ``uploads``."""

    id: int
    plan_id: int
    sysid: int
    items: int
    ok: bool
    attempts: int
    seconds: float
    error: str | None


@dataclass(frozen=True)
class EventRecord:
    """One row of ``events``."""

    id: int
    session_id: int
    t: float
    kind: str
    sysid: int | None
    detail: dict[str, Any]


#: strings in dicts at least this long go into the JSON text as they are when they need no escaping (json's own
#: escape scan of a 200-drone estimator's packed particles, 13 MB of base64, was most of storing its state)
VERBATIM_CHARS = 65_536


def _dumps(value: Any) -> str:
    """``value`` as compact JSON with sorted keys, the text of ``json.dumps`` character for character."""
    verbatim: list[str] = []
    hidden = _hide_verbatim(value, verbatim)
    text = _plain_dumps(hidden)
    for k, string in enumerate(verbatim):
        marker = json.dumps(_marker(k))
        if text.count(marker) != 1:  # a string of the value itself looks like a marker: write it the plain way
            return _plain_dumps(value)
        text = text.replace(marker, f'"{string}"')
    return text


def _plain_dumps(value: Any) -> str:
    # NaN and infinities stay (json writes NaN / Infinity and reads them back): estimator states hold them
    return json.dumps(value, separators=(",", ":"), sort_keys=True, default=jsonable)


def _marker(k: int) -> str:
    return f"\x00verbatim {k}\x00"


def _hide_verbatim(value: Any, verbatim: list[str]) -> Any:
    """``value`` with each long string of its (nested) dicts that JSON writes as it is — printable ASCII without
    quotes or backslashes, as base64 is — replaced by a marker; the strings are appended to ``verbatim``."""
    if type(value) is not dict:
        return value
    out: dict[Any, Any] = {}
    for key, item in value.items():
        if type(item) is str and len(item) >= VERBATIM_CHARS and _writes_as_is(item):
            out[key] = _marker(len(verbatim))
            verbatim.append(item)
        else:
            out[key] = _hide_verbatim(item, verbatim)
    return out


def _writes_as_is(string: str) -> bool:
    """Whether ``json.dumps`` writes the string's characters unchanged (printable ASCII but ``"`` and ``\\``)."""
    if not string.isascii():
        return False
    codes = np.frombuffer(string.encode("ascii"), dtype=np.uint8)
    return not bool(((codes < 0x20) | (codes > 0x7E) | (codes == 0x22) | (codes == 0x5C)).any())


def _array(value: ArrayLike) -> list[Any]:
    listed: list[Any] = np.asarray(value).tolist()
    return listed


class Store:
    """The SQLite store of one ground station. Use :meth:`open`; a context manager closes it.

    All writes are synchronous and short; each ``record_*`` call is one committed transaction.
    """

    def __init__(self, connection: sqlite3.Connection, path: str) -> None:
        connection.row_factory = sqlite3.Row  # rows are read by column name
        self._db = connection
        self.path = path

    # -- opening -------------------------------------------------------------------------------------------

    @classmethod
    def open(cls, path: str | Path) -> Store:
        """Open (creating or migrating) the database at ``path``; ``":memory:"`` for a throwaway store.

        Refuses a store it cannot use safely with :class:`StoreError` (see the module docstring).
        """
        where = str(path)
        if where != ":memory:":
            _check_path(where)
        connection: sqlite3.Connection | None = None
        try:
            connection = sqlite3.connect(where, isolation_level=None, timeout=10.0)
            connection.row_factory = sqlite3.Row
            connection.execute("PRAGMA journal_mode=WAL")
            connection.execute("PRAGMA synchronous=FULL")
            connection.execute("PRAGMA foreign_keys=ON")
            version = int(connection.execute("PRAGMA user_version").fetchone()["user_version"])
            if version > SCHEMA_VERSION:
                raise StoreError(
                    where,
                    f"schema version {version} is newer than this program's {SCHEMA_VERSION}: "
                    "open it with that version, or use another file",
                )
            if where != ":memory:":
                _quick_check(connection, where)
                connection.execute("BEGIN IMMEDIATE")  # can it be written? (a read-only file or folder cannot)
                connection.execute("ROLLBACK")
            store = cls(connection, where)
            store._migrate(version)
        except sqlite3.Error as error:
            if connection is not None:
                connection.close()
            raise StoreError(where, _explain(error)) from None
        except StoreError:
            if connection is not None:
                connection.close()
            raise
        return store

    def _migrate(self, version: int) -> None:
        for target in range(version + 1, SCHEMA_VERSION + 1):
            # one script = one transaction: the schema and its version number land together or not at all
            self._db.executescript(f"BEGIN IMMEDIATE;{_MIGRATIONS[target]}PRAGMA user_version={target};COMMIT;")

    def close(self) -> None:
        """Close the connection (idempotent)."""
        self._db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.close()

    @property
    def schema_version(self) -> int:
        return int(self._db.execute("PRAGMA user_version").fetchone()["user_version"])

    def _transaction(self) -> _Transaction:
        return _Transaction(self._db, self.path)

    # -- sessions ------------------------------------------------------------------------------------------

    def start_session(
        self,
        *,
        mission: str,
        mission_sha256: str,
        estimator: str,
        m: int,
        n: int,
        seed: int,
        resumed_from: int | None = None,
        config: dict[str, Any] | None = None,
        initial_state: dict[str, Any] | None = None,
        t: float = 0.0,
    ) -> int:
        """Add a session (and, if given, the estimator state it starts from); returns its id."""
        with self._transaction():
            cursor = self._db.execute(
                "INSERT INTO sessions (created, mission, mission_sha256, estimator, m, n, seed, resumed_from,"
                " config_json) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (time.time(), mission, mission_sha256, estimator, m, n, seed, resumed_from, _dumps(config or {})),
            )
            session_id = int(cursor.lastrowid or 0)
            if initial_state is not None:
                self._db.execute(
                    "INSERT INTO estimator_states (session_id, rating_id, t, estimator, state_json)"
                    " VALUES (?, NULL, ?, ?, ?)",
                    (session_id, t, estimator, _dumps(initial_state)),
                )
        return session_id

    def session(self, session_id: int) -> SessionRecord:
        row = self._db.execute("SELECT * FROM sessions WHERE id = ?", (session_id,)).fetchone()
        if row is None:
            raise StoreError(self.path, f"no session {session_id}")
        return _session(row)

    def sessions(self) -> list[SessionRecord]:
        return [_session(row) for row in self._db.execute("SELECT * FROM sessions ORDER BY id")]

    def latest_session(self) -> SessionRecord | None:
        row = self._db.execute("SELECT * FROM sessions ORDER BY id DESC LIMIT 1").fetchone()
        return None if row is None else _session(row)

    def lineage(self, session_id: int) -> list[int]:
        """The session ids from the first one this session resumed (transitively) up to itself."""
        chain = [session_id]
        seen = {session_id}
        while True:
            parent = self.session(chain[-1]).resumed_from
            if parent is None or parent in seen:
                return chain[::-1]
            chain.append(parent)
            seen.add(parent)

    # -- plans, uploads, events ----------------------------------------------------------------------------

    def record_plan(
        self,
        session_id: int,
        *,
        cycle: int,
        t: float,
        trigger: str,
        mode: str,
        supply: ArrayLike,
        demand: ArrayLike,
        flows: ArrayLike,
        objective: float,
        estimate: ArrayLike,
        sysids: Sequence[int],
    ) -> int:
        """Store one plan; returns its id."""
        with self._transaction():
            cursor = self._db.execute(
                "INSERT INTO plans (session_id, cycle, t, trigger, mode, supply_json, demand_json, flows_json,"
                " objective, estimate_json, sysids_json) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    session_id,
                    cycle,
                    float(t),
                    trigger,
                    mode,
                    _dumps(_array(supply)),
                    _dumps(_array(demand)),
                    _dumps(_array(flows)),
                    float(objective),
                    _dumps(_array(estimate)),
                    _dumps([int(s) for s in sysids]),
                ),
            )
            return int(cursor.lastrowid or 0)

    def record_uploads(self, plan_id: int, uploads: Sequence[tuple[int, int, bool, int, float, str | None]]) -> None:
        """Store the uploads of one plan: (sysid, items, ok, attempts, seconds, error) each, one transaction."""
        with self._transaction():
            self._db.executemany(
                "INSERT INTO uploads (plan_id, sysid, items, ok, attempts, seconds, error)"
                " VALUES (?, ?, ?, ?, ?, ?, ?)",
                [(plan_id, int(s), int(k), int(ok), int(a), float(sec), err) for s, k, ok, a, sec, err in uploads],
            )

    def record_event(
        self,
        session_id: int,
        t: float,
        kind: str,
        sysid: int | None = None,
        detail: dict[str, Any] | None = None,
        *,
        estimator: str | None = None,
        estimator_state: dict[str, Any] | None = None,
    ) -> int:
        """Store one event (with the estimator's state after it, for an answer that is not a rating: committed
        together, and what ``--resume`` starts from); returns its id."""
        with self._transaction():
            cursor = self._db.execute(
                "INSERT INTO events (session_id, t, kind, sysid, detail_json) VALUES (?, ?, ?, ?, ?)",
                (session_id, float(t), kind, sysid, _dumps(detail or {})),
            )
            if estimator_state is not None:
                self._db.execute(
                    "INSERT INTO estimator_states (session_id, rating_id, t, estimator, state_json)"
                    " VALUES (?, NULL, ?, ?, ?)",
                    (session_id, float(t), estimator or "", _dumps(estimator_state)),
                )
            return int(cursor.lastrowid or 0)

    # -- ratings and estimator state -----------------------------------------------------------------------

    def record_rating(
        self,
        session_id: int,
        plan_id: int,
        *,
        t: float,
        answer: str,
        supply: ArrayLike,
        demand: ArrayLike,
        flows: ArrayLike,
        effect: float,
        operator: str,
        estimator: str,
        estimator_state: dict[str, Any] | None,
    ) -> int:
        """Store a rating and the estimator state after it in ONE transaction; returns the rating id.

        The id is returned only after the commit (synchronous=FULL): it is the acknowledgement. A plan is
        rated at most once (a second rating of the same plan raises :class:`StoreError`).
        """
        if answer not in ANSWERS:
            raise StoreError(self.path, f"rating answer must be one of {', '.join(ANSWERS)}, got {answer!r}")
        state_json = None if estimator_state is None else _dumps(estimator_state)
        try:
            with self._transaction():
                cursor = self._db.execute(
                    "INSERT INTO ratings (session_id, plan_id, t, created, answer, supply_json, demand_json,"
                    " flows_json, effect, operator) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        session_id,
                        plan_id,
                        float(t),
                        time.time(),
                        answer,
                        _dumps(_array(supply)),
                        _dumps(_array(demand)),
                        _dumps(_array(flows)),
                        float(effect),
                        operator,
                    ),
                )
                rating_id = int(cursor.lastrowid or 0)
                if state_json is not None:
                    self._db.execute(
                        "INSERT INTO estimator_states (session_id, rating_id, t, estimator, state_json)"
                        " VALUES (?, ?, ?, ?, ?)",
                        (session_id, rating_id, float(t), estimator, state_json),
                    )
        except sqlite3.IntegrityError as error:
            raise StoreError(self.path, f"cannot store the rating of plan {plan_id}: {error}") from None
        self.checkpoint()
        return rating_id

    def checkpoint(self) -> None:
        """Copy the WAL's committed transactions into the database file (passive: never waits for a reader)."""
        try:
            self._db.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
        except sqlite3.Error as error:
            raise StoreError(self.path, _explain(error)) from None

    def latest_estimator_state(self, session_ids: Sequence[int]) -> tuple[str, dict[str, Any]] | None:
        """The newest (estimator name, state) stored for any of ``session_ids``, or None."""
        if not session_ids:
            return None
        marks = ",".join("?" * len(session_ids))
        row = self._db.execute(
            f"SELECT estimator, state_json FROM estimator_states WHERE session_id IN ({marks})"
            " ORDER BY id DESC LIMIT 1",
            tuple(session_ids),
        ).fetchone()
        if row is None:
            return None
        try:
            state: dict[str, Any] = json.loads(row["state_json"])
        except ValueError as error:  # bytes damaged inside a page: quick_check sees pages, not their content
            raise StoreError(
                self.path, f"the latest estimator state is damaged ({error}): start from a backup or a new file"
            ) from None
        if not isinstance(state, dict):
            raise StoreError(
                self.path,
                f"the latest estimator state is damaged (a JSON {type(state).__name__}, "
                "expected an object): start from a backup or a new file",
            )
        return str(row["estimator"]), state

    # -- models: presets for later sessions ----------------------------------------------------------------

    def save_model(
        self,
        session_id: int,
        *,
        operator: str,
        matrix: ArrayLike,
        answers: int,
        t: float,
        label: str | None = None,
        final: bool = False,
    ) -> int:
        """Keep the matrix C (m, n) session ``session_id`` learned for ``operator`` (on the session's mission) from
        ``answers`` answers, at station-clock ``t`` s; ``final``: the session's last estimate, else a periodic
        one; ``label`` defaults to "operator · mission · session N · K answers". One committed transaction,
        checkpointed like a rating; returns the model id. Bad input: one StoreError naming the field."""
        if isinstance(session_id, bool) or not isinstance(session_id, int):
            raise StoreError(self.path, f"model.session_id: expected a session id, got {session_id!r}")
        if not isinstance(final, bool):
            raise StoreError(self.path, f"model.final: expected True or False, got {final!r}")
        record = self.session(session_id)
        try:
            rows, text = check_model(record, operator=operator, matrix=matrix, answers=answers, t=t, label=label)
        except ValueError as error:
            raise StoreError(self.path, str(error)) from None
        with self._transaction():
            cursor = self._db.execute(
                "INSERT INTO models (session_id, operator, mission, m, n, matrix_json, answers, t, created, label,"
                " final) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    session_id,
                    operator,
                    record.mission,
                    record.m,
                    record.n,
                    _dumps(rows),
                    int(answers),
                    float(t),
                    time.time(),
                    text,
                    int(final),
                ),
            )
            model_id = int(cursor.lastrowid or 0)
        self.checkpoint()
        return model_id

    def models(
        self,
        operator: str,
        mission: str,
        *,
        shape: tuple[int, int] | None = None,
        limit: int = 20,
        every: bool = False,
    ) -> list[ModelRecord]:
        """The models kept for ``operator`` on ``mission`` (of ``shape`` (m, n) if given), most recent first, at
        most ``limit`` (1 … 1000). By default one per lineage of sessions: each session's newest model (its final
        one once it ended), a session left out when a later session that resumed it has one; ``every``: all."""
        try:
            check_listing(operator, mission, limit, shape)
        except ValueError as error:
            raise StoreError(self.path, str(error)) from None
        where = "operator = ? AND mission = ?"
        args: list[object] = [operator, mission]
        if shape is not None:
            where, args = where + " AND m = ? AND n = ?", [*args, shape[0], shape[1]]
        if every:
            ids = [
                int(r["id"])
                for r in self._db.execute(
                    f"SELECT id FROM models WHERE {where} ORDER BY id DESC LIMIT ?", (*args, limit)
                )
            ]
        else:
            newest = [
                (int(r["id"]), int(r["session_id"]))
                for r in self._db.execute(
                    f"SELECT MAX(id) AS id, session_id FROM models WHERE {where} GROUP BY session_id ORDER BY id DESC",
                    tuple(args),
                )
            ]
            sessions = self._db.execute("SELECT id, resumed_from FROM sessions")
            parents = {int(r["id"]): r["resumed_from"] for r in sessions}
            ids = newest_per_lineage(newest, parents)[:limit]
        return [self.model(model_id) for model_id in ids]

    def model(self, model_id: int) -> ModelRecord:
        """One kept model (StoreError if there is none, or if its matrix is damaged)."""
        row = self._db.execute("SELECT * FROM models WHERE id = ?", (model_id,)).fetchone()
        if row is None:
            raise StoreError(self.path, f"no model {model_id}")
        try:
            return model_from_row(row)
        except (TypeError, ValueError) as error:  # bytes damaged inside a page: quick_check sees pages only
            raise StoreError(
                self.path, f"model {model_id} is damaged ({error}): save it again, or use a backup"
            ) from None

    # -- reading back --------------------------------------------------------------------------------------

    def plans(self, session_ids: Sequence[int]) -> list[PlanRecord]:
        return [_plan(row) for row in self._select("plans", session_ids)]

    def ratings(self, session_ids: Sequence[int]) -> list[RatingRecord]:
        return [_rating(row) for row in self._select("ratings", session_ids)]

    def events(self, session_ids: Sequence[int]) -> list[EventRecord]:
        return [_event(row) for row in self._select("events", session_ids)]

    def uploads(self, plan_id: int) -> list[UploadRecord]:
        rows = self._db.execute("SELECT * FROM uploads WHERE plan_id = ? ORDER BY id", (plan_id,))
        return [
            UploadRecord(
                id=r["id"],
                plan_id=r["plan_id"],
                sysid=r["sysid"],
                items=r["items"],
                ok=bool(r["ok"]),
                attempts=r["attempts"],
                seconds=r["seconds"],
                error=r["error"],
            )
            for r in rows
        ]

    def count(self, table: str, session_ids: Sequence[int]) -> int:
        if table not in ("plans", "ratings", "events", "estimator_states"):
            raise StoreError(self.path, f"no table {table!r} to count")
        marks = ",".join("?" * len(session_ids)) or "NULL"
        row = self._db.execute(
            f"SELECT COUNT(*) AS count FROM {table} WHERE session_id IN ({marks})", tuple(session_ids)
        ).fetchone()
        return int(row["count"])

    def last_cycle(self, session_ids: Sequence[int]) -> int:
        """The highest cycle number planned in these sessions, −1 when none."""
        marks = ",".join("?" * len(session_ids)) or "NULL"
        row = self._db.execute(
            f"SELECT MAX(cycle) AS last FROM plans WHERE session_id IN ({marks})", tuple(session_ids)
        ).fetchone()
        return -1 if row["last"] is None else int(row["last"])

    def _select(self, table: str, session_ids: Sequence[int]) -> Iterator[sqlite3.Row]:
        marks = ",".join("?" * len(session_ids)) or "NULL"
        yield from self._db.execute(
            f"SELECT * FROM {table} WHERE session_id IN ({marks}) ORDER BY id", tuple(session_ids)
        )


class _Transaction:
    """``BEGIN IMMEDIATE`` … ``COMMIT`` (or ``ROLLBACK`` on an exception) on an autocommit connection."""

    def __init__(self, db: sqlite3.Connection, path: str) -> None:
        self._db = db
        self._path = path

    def __enter__(self) -> None:
        try:
            self._db.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as error:
            raise StoreError(self._path, _explain(error)) from None

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        if kind is None:
            try:
                self._db.execute("COMMIT")
            except sqlite3.Error as failure:
                _rollback(self._db)
                raise StoreError(self._path, _explain(failure)) from None
            return
        _rollback(self._db)
        if isinstance(error, sqlite3.Error) and not isinstance(error, sqlite3.IntegrityError):
            raise StoreError(self._path, _explain(error)) from None  # the disk filled up, went away, …


def _rollback(db: sqlite3.Connection) -> None:
    if db.in_transaction:
        with contextlib.suppress(sqlite3.Error):  # SQLite rolled back already (an I/O error ends the transaction)
            db.execute("ROLLBACK")


# -- checks on open ------------------------------------------------------------------------------------------

#: SQLite's result codes → what the store's user should read (and do)
_EXPLAINED = {
    "SQLITE_READONLY": "read-only ({error}): the station writes every plan and rating into it; make the file and "
    "its folder writable (SQLite adds -wal and -shm files there), or use another file",
    "SQLITE_NOTADB": "not a usable SQLite database ({error}): use a station database, or a new file",
    "SQLITE_CORRUPT": "damaged ({error}): keep it for inspection and start from a backup or a new file "
    "(`sqlite3 FILE .recover` may salvage its rows)",
    "SQLITE_CANTOPEN": "cannot be opened ({error}): check the path, and that the file and its folder are "
    "writable (SQLite adds -wal and -shm files there)",
    "SQLITE_BUSY": "in use by another process ({error}): stop the other station, or use another file",
    "SQLITE_FULL": "cannot be written: the disk is full ({error})",
    "SQLITE_IOERR": "cannot be read or written ({error}): check the disk, or use another file",
}


def _explain(error: sqlite3.Error) -> str:
    """One line for a SQLite error: what is wrong with the store and what to do."""
    name = (getattr(error, "sqlite_errorname", None) or "").split("_")
    for length in (2, 1):  # SQLITE_IOERR_WRITE → SQLITE_IOERR
        template = _EXPLAINED.get("_".join(name[:length]))
        if template is not None:
            return template.format(error=error)
    if "file is not a database" in str(error):
        return _EXPLAINED["SQLITE_NOTADB"].format(error=error)
    return f"not a usable SQLite database ({error})"


def _check_path(path: str) -> None:
    """The store's folder exists, the path is a regular file (or nothing yet), and its WAL drops no commit."""
    if not Path(path).parent.is_dir():
        raise StoreError(path, "its folder does not exist")
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as error:
        raise StoreError(path, f"cannot be read ({error.strerror}): check the path and its permissions") from None
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a device or other special file"
        raise StoreError(path, f"not a regular file ({kind}): the store must be a file of its own; use a file path")
    try:  # SQLite falls back to reading a file it may not write, and fails only at the first commit
        os.close(os.open(path, os.O_RDWR))
    except OSError as error:
        raise StoreError(path, _EXPLAINED["SQLITE_READONLY"].format(error=error.strerror)) from None
    wal = check_wal(path + "-wal")
    if wal.lost_commits:
        name = Path(path).name + "-wal"
        where = f"at frame {wal.damaged_frame} of {wal.frames}" if wal.header_ok else "in its header"
        raise StoreError(
            path,
            f"its write-ahead log {name} is damaged {where}: SQLite would silently drop the committed "
            f"transactions after that ({wal.lost_commits} or more); keep a copy of both files, then restore a "
            f"backup, or move {name} aside to open the store as of its last checkpoint",
        )


def _quick_check(connection: sqlite3.Connection, path: str) -> None:
    """``PRAGMA quick_check`` (every page and b-tree, not index contents); StoreError with its first finding."""
    rows = connection.execute("PRAGMA quick_check(100)").fetchall()
    findings = [line for row in rows for line in str(row[0]).splitlines() if line and not line.startswith("***")]
    if findings != ["ok"]:
        more = f"; {len(findings)} findings in all" if len(findings) > 1 else ""
        raise StoreError(
            path,
            f"damaged (PRAGMA quick_check: {findings[0]}{more}): keep it for inspection and start "
            "from a backup or a new file (`sqlite3 FILE .recover` may salvage its rows)",
        )


def _session(row: sqlite3.Row) -> SessionRecord:
    return SessionRecord(
        id=row["id"],
        created=row["created"],
        mission=row["mission"],
        mission_sha256=row["mission_sha256"],
        estimator=row["estimator"],
        m=row["m"],
        n=row["n"],
        seed=row["seed"],
        resumed_from=row["resumed_from"],
        config=json.loads(row["config_json"]),
    )


def _plan(row: sqlite3.Row) -> PlanRecord:
    return PlanRecord(
        id=row["id"],
        session_id=row["session_id"],
        cycle=row["cycle"],
        t=row["t"],
        trigger=row["trigger"],
        mode=row["mode"],
        supply=np.asarray(json.loads(row["supply_json"]), dtype=np.int64),
        demand=np.asarray(json.loads(row["demand_json"]), dtype=np.int64),
        flows=np.asarray(json.loads(row["flows_json"]), dtype=np.int64),
        objective=row["objective"],
        estimate=np.asarray(json.loads(row["estimate_json"]), dtype=float),
        sysids=tuple(json.loads(row["sysids_json"])),
    )


def _rating(row: sqlite3.Row) -> RatingRecord:
    return RatingRecord(
        id=row["id"],
        session_id=row["session_id"],
        plan_id=row["plan_id"],
        t=row["t"],
        answer=row["answer"],
        supply=np.asarray(json.loads(row["supply_json"]), dtype=np.int64),
        demand=np.asarray(json.loads(row["demand_json"]), dtype=np.int64),
        flows=np.asarray(json.loads(row["flows_json"]), dtype=np.int64),
        effect=row["effect"],
        operator=row["operator"],
    )


def _event(row: sqlite3.Row) -> EventRecord:
    return EventRecord(
        id=row["id"],
        session_id=row["session_id"],
        t=row["t"],
        kind=row["kind"],
        sysid=row["sysid"],
        detail=json.loads(row["detail_json"]),
    )
