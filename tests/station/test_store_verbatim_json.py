"""The store writes long base64 strings into its JSON as they are: the text is json.dumps's, character for character."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm_alloc.station import store as store_module
from swarm_alloc.station.jsonable import jsonable
from swarm_alloc.station.store import Store


def plain(value: Any) -> str:
    return json.dumps(value, separators=(",", ":"), sort_keys=True, default=jsonable)


def packed(rng: np.random.Generator, *shape: int) -> dict[str, Any]:
    raw = rng.normal(size=shape).astype("<f8").tobytes()
    return {"float64": list(shape), "base64": base64.b64encode(raw).decode("ascii")}


@pytest.mark.parametrize(
    "odd",
    [
        'quote " inside',
        "back \\ slash",
        "tab \t and newline \n",
        "delete \x7f",
        "non-ASCII é ∑",
        "\x00verbatim 0\x00",  # what a marker looks like
        "\x00verbatim 1\x00",
    ],
)
def test_long_strings_are_written_as_json_dumps_writes_them(monkeypatch: pytest.MonkeyPatch, odd: str) -> None:
    monkeypatch.setattr(store_module, "VERBATIM_CHARS", 50)
    rng = np.random.default_rng(2)
    value = {
        "particles": packed(rng, 30, 4),
        "counts": packed(rng, 30, 2),
        "odd": odd * 20,
        "short": odd,
        "nested": {"inner": packed(rng, 9, 3), "deeper": {"z": "A" * 60 + odd, "a": "B" * 80}},
        "listed": [packed(rng, 20), odd * 10],
        "numbers": [1, 2.5, math.nan, math.inf, np.float64(0.25), np.int64(3)],
        "plans": [np.arange(6).reshape(2, 3)],
        "keys": {7: "seven", 3: "A" * 70},
    }
    assert store_module._dumps(value) == plain(value)
    assert store_module._dumps(value["particles"]["base64"]) == plain(value["particles"]["base64"])


def test_a_large_packed_state_round_trips_through_the_store(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    state = {"name": "bayes", "particles": packed(rng, 600, 40), "plans": [[[1, 0], [0, 1]]], "step": 0.5}
    assert len(state["particles"]["base64"]) > store_module.VERBATIM_CHARS
    with Store.open(tmp_path / "s.db") as store:
        session = store.start_session(mission="m", mission_sha256="0" * 64, estimator="bayes", m=2, n=2, seed=1)
        plan = store.record_plan(
            session,
            cycle=0,
            t=1.0,
            trigger="start",
            mode="normal",
            supply=[1, 1],
            demand=[1, 1],
            flows=[[1, 0], [0, 1]],
            objective=1.0,
            estimate=np.eye(2),
            sysids=[1, 2],
        )
        store.record_rating(
            session,
            plan,
            t=2.0,
            answer="good",
            supply=[1, 1],
            demand=[1, 1],
            flows=[[1, 0], [0, 1]],
            effect=1.0,
            operator="sim",
            estimator="bayes",
            estimator_state=state,
        )
        assert store.latest_estimator_state([session]) == ("bayes", state)
