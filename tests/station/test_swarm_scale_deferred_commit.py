"""A simulated operator's answers are committed after the new cycle's missions start — and still committed when
that cycle fails. A real lockstep ``sitl_mock`` fleet (subprocess, loopback UDP) and the real store."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from swarm_alloc.planning.decision import DecisionCore
from swarm_alloc.station.replay import run_replay

pytestmark = pytest.mark.timeout(240)


class Broke(Exception):
    pass


def test_the_rating_learned_before_a_failing_decision_is_committed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    decide = DecisionCore.decide

    def failing(self: DecisionCore, *args: object, **kwargs: object) -> object:
        if self.next_cycle == 3:
            raise Broke("the fourth decision fails")
        return decide(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(DecisionCore, "decide", failing)
    with pytest.raises(Broke):
        run_replay("demo", seed=5, out_dir=tmp_path, duration=400.0, progress=False)
    with sqlite3.connect(tmp_path / "station.db") as db:
        rated = [
            row[0] for row in db.execute("SELECT p.cycle FROM ratings r JOIN plans p ON p.id = r.plan_id ORDER BY r.id")
        ]
        states = db.execute("SELECT COUNT(*) FROM estimator_states WHERE rating_id IS NOT NULL").fetchone()[0]
    # cycles 0–2 were flown and rated; cycle 2's rating was learned as cycle 3 began, and cycle 3 failed
    assert rated == [0, 1, 2]
    assert states == 3
