"""The store's ``models`` table: the game matrices sessions learned, kept as presets for later sessions.

One row per saved model (:meth:`swarm_alloc.station.store.Store.save_model`): the operator and mission it was
learned for, the session, C (m, n) as a JSON list of float64 (exact: Python's float repr round-trips), how many
answers it was learned from, the station-clock time ``t`` (s) and wall-clock ``created`` of the save, a label
shown to the operator, and whether it is the session's ``final`` estimate or a periodic one. Rows are only ever
added. Added in schema version 2 (a version-1 database is migrated in place by adding the table).

This module holds the table's SQL, its record and the checks of what is saved; :class:`~swarm_alloc.station.store.
Store` runs them (it owns the connection and the transactions).
"""

from __future__ import annotations

import json
import math
import sqlite3
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

#: schema version 2: the models table
SCHEMA_V2 = """
CREATE TABLE models (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    operator TEXT NOT NULL,
    mission TEXT NOT NULL,
    m INTEGER NOT NULL CHECK (m >= 1),
    n INTEGER NOT NULL CHECK (n >= 1),
    matrix_json TEXT NOT NULL,
    answers INTEGER NOT NULL CHECK (answers >= 0),
    t REAL NOT NULL,
    created REAL NOT NULL,
    label TEXT NOT NULL,
    final INTEGER NOT NULL CHECK (final IN (0, 1))
);
CREATE INDEX models_by_owner ON models(operator, mission, id);
"""

#: the longest label kept (one line on the operator's screen)
LABEL_CHARS = 200
#: the most models one listing returns
LIST_LIMIT = 1000


@dataclass(frozen=True, eq=False)
class ModelRecord:
    """One row of ``models``: ``matrix`` C (m, n) float64; ``t`` station-clock s, ``created`` wall-clock s."""

    id: int
    session_id: int
    operator: str
    mission: str
    m: int
    n: int
    matrix: np.ndarray
    answers: int
    t: float
    created: float
    label: str
    final: bool


def check_model(
    session: Any, *, operator: Any, matrix: ArrayLike, answers: Any, t: Any, label: Any
) -> tuple[list[list[float]], str]:
    """The matrix as JSON-ready rows and the label (a default one when None), or a ``ValueError`` naming the
    field and what was expected. ``session`` is the session's record (its m × n and mission)."""
    if not isinstance(operator, str) or not operator.strip() or "\n" in operator:
        raise ValueError(f"model.operator: expected a non-empty one-line name, got {operator!r}")
    try:
        c = np.asarray(matrix, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"model.matrix: expected a numeric ({session.m}, {session.n}) matrix, got {matrix!r}"
                         ) from None
    if c.shape != (session.m, session.n):
        raise ValueError(f"model.matrix: expected shape ({session.m}, {session.n}) (session {session.id}'s classes "
                         f"× drones), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("model.matrix: expected finite entries, got NaN or infinity")
    if isinstance(answers, bool) or not isinstance(answers, int | np.integer) or answers < 0:
        raise ValueError(f"model.answers: expected an integer ≥ 0, got {answers!r}")
    if isinstance(t, bool) or not isinstance(t, int | float | np.floating | np.integer) or not math.isfinite(t):
        raise ValueError(f"model.t: expected finite station-clock seconds, got {t!r}")
    if label is None:
        label = f"{operator} · {session.mission} · session {session.id} · {int(answers)} answers"
    if not isinstance(label, str) or not label.strip() or "\n" in label or len(label) > LABEL_CHARS:
        raise ValueError(f"model.label: expected a non-empty line of at most {LABEL_CHARS} characters, got {label!r}")
    rows: list[list[float]] = c.tolist()
    return rows, label


def check_listing(operator: Any, mission: Any, limit: Any, shape: Any) -> None:
    """A ``ValueError`` for a listing's bad ``operator``, ``mission``, ``limit`` or ``shape``."""
    for name, value in (("operator", operator), ("mission", mission)):
        if not isinstance(value, str):
            raise ValueError(f"models: {name}: expected a name, got {value!r}")
    if isinstance(limit, bool) or not isinstance(limit, int) or not 1 <= limit <= LIST_LIMIT:
        raise ValueError(f"models: limit: expected an integer in 1 … {LIST_LIMIT}, got {limit!r}")
    if shape is not None and (
        not isinstance(shape, tuple) or len(shape) != 2
        or not all(isinstance(k, int) and not isinstance(k, bool) and k >= 1 for k in shape)
    ):
        raise ValueError(f"models: shape: expected (m, n) with integers ≥ 1, or None, got {shape!r}")


def model_from_row(row: sqlite3.Row) -> ModelRecord:
    """The record of one row (``ValueError`` or ``TypeError`` if its matrix JSON is damaged)."""
    matrix = np.asarray(json.loads(row["matrix_json"]), dtype=np.float64)
    if matrix.shape != (row["m"], row["n"]):
        raise ValueError(f"its matrix has shape {matrix.shape}, the row says ({row['m']}, {row['n']})")
    matrix.setflags(write=False)
    return ModelRecord(
        id=row["id"],
        session_id=row["session_id"],
        operator=row["operator"],
        mission=row["mission"],
        m=row["m"],
        n=row["n"],
        matrix=matrix,
        answers=row["answers"],
        t=row["t"],
        created=row["created"],
        label=row["label"],
        final=bool(row["final"]),
    )


def newest_per_lineage(rows: list[tuple[int, int]], parents: dict[int, int | None]) -> list[int]:
    """Model ids, one per lineage of sessions: ``rows`` (model id, session id) newest first, one per session;
    ``parents`` maps a session to the one it resumed. A session resumed by a session listed before it (a later
    one that continued its learning) is left out: its model is an earlier state of the same preference."""
    superseded: set[int] = set()
    kept: list[int] = []
    for model_id, session_id in rows:
        if session_id in superseded:
            continue
        kept.append(model_id)
        parent = parents.get(session_id)
        seen = {session_id}
        while parent is not None and parent not in seen:
            superseded.add(parent)
            seen.add(parent)
            parent = parents.get(parent)
    return kept
