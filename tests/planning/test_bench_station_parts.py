"""``bench station``'s per-part profile of a cycle: each part is the wall time of the calls it names, on a fake
clock here; the parts add up to the cycle; against a real fleet every part is reported and the shares sum to 1."""

from __future__ import annotations

import asyncio
import json
from types import SimpleNamespace
from typing import Any

import pytest

from swarm_alloc import cli
from swarm_alloc.bench import station as bench


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def perf_counter(self) -> float:
        return self.t


class FakeStation:
    """The calls of a cycle, each taking a known time on ``clock``."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        spend = self.spend
        self.store = SimpleNamespace(
            record_plan=lambda: spend(0.01),
            record_uploads=lambda: spend(0.02),
            record_rating=lambda: spend(0.04),
            record_event=lambda: spend(0.0015),
        )
        self.flight = SimpleNamespace(fly=self._uploads)
        learner = SimpleNamespace(choose=lambda: spend(0.3))
        self.core = SimpleNamespace(
            decide=self._decide,
            learn=lambda: spend(0.05),
            expected_regret=lambda: spend(0.0),
            regret_draws=lambda: spend(0.008),
            least_expected_regret=lambda: spend(0.002),
            compare=lambda: spend(0.25),
            learn_question=lambda: spend(0.0005),
            learner=learner,
            estimator=SimpleNamespace(state=lambda: spend(0.06)),
            planning=SimpleNamespace(choose=lambda: spend(0.07)),
        )

    def spend(self, seconds: float) -> None:
        self.clock.t += seconds

    async def _uploads(self) -> None:
        self.spend(0.2)

    def _decide(self) -> None:
        self.core.planning.choose()
        self.core.regret_draws()
        self.core.least_expected_regret()
        self.core.learner.choose()
        self.spend(0.03)

    def look(self) -> None:
        self.spend(0.001)

    async def _finish_cycle(self) -> None:
        self.core.learn()
        self.core.estimator.state()
        self.store.record_rating()
        self.spend(0.005)

    def _situation(self) -> None:
        self.spend(0.002)

    async def _fly(self) -> None:
        self.spend(0.04)  # the missions
        await self.flight.fly()
        self.store.record_uploads()

    async def _start_cycle(self) -> None:
        self._situation()
        self.core.decide()
        self.store.record_plan()
        await self._fly()
        self.core.compare()
        self.core.learn_question()
        self.store.record_event()
        self.spend(0.001)  # the rest of the question

    async def replan(self) -> None:
        self.look()
        await self._finish_cycle()
        await self._start_cycle()
        self.spend(0.004)


def test_each_part_is_the_time_of_its_calls_and_the_parts_add_up(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = Clock()
    monkeypatch.setattr(bench, "time", clock)
    station = FakeStation(clock)
    parts = bench._Parts()
    bench._instrument(station, station.store, parts)
    asyncio.run(station.replan())  # not between start and stop: not counted
    for _ in range(2):
        parts.start()
        started = clock.t
        asyncio.run(station.replan())
        parts.stop(clock.t - started)
    assert len(parts.cycles) == 2
    expected = {
        "look": 0.001,
        "finish": 0.155,
        "situation": 0.002,
        "decide": 0.41,
        "store_plan": 0.03,
        "missions": 0.04,
        "uploads": 0.2,
        "question": 0.253,
        "other": 0.004,
        "learn": 0.05,
        "estimator_state": 0.06,
        "store_rating": 0.04,
        "planning_estimate": 0.07,
        "choose": 0.3,
        "regret": 0.01,
        "compare": 0.25,
        "learn_question": 0.0005,
        "store_event": 0.0015,
    }
    for cycle in parts.cycles:
        assert cycle == pytest.approx(expected)
        assert sum(cycle[k] for k in (*bench.PARTS, "other")) == pytest.approx(1.095)
    summary = parts.summary()
    assert summary["decide"]["p50_s"] == pytest.approx(0.41)
    assert summary["decide"]["share"] == pytest.approx(0.41 / 1.095)


@pytest.mark.timeout(240)
def test_bench_station_reports_every_part_of_the_cycle(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "station", "--drones", "12", "--cycles", "2", "--gap", "4", "--replay-s", "0", "--json"]
    assert cli.main(argv) == 0
    cycle: dict[str, Any] = json.loads(capsys.readouterr().out)["cycle"]
    parts = cycle["parts"]
    assert set(parts) == {*bench.PARTS, "other", *bench.SUBPARTS}
    assert sum(parts[k]["share"] for k in (*bench.PARTS, "other")) == pytest.approx(1.0)
    assert parts["other"]["mean_s"] >= -1e-6  # the named parts never exceed the cycle
    for part in ("decide", "regret", "missions", "uploads", "finish"):
        assert parts[part]["mean_s"] > 0, part
    # an experiment is chosen in the cycles where some plan could fly within the budget, and only there
    chosen = cycle["cycles"] - cycle["experiments_skipped"]
    assert len(cycle["choices"]) == chosen and (parts["choose"]["mean_s"] > 0) == (chosen > 0)
    assert cycle["after_parts"]["store_rating"]["mean_s"] > 0  # the last rating's commit, after the new missions
    assert parts["decide"]["mean_s"] >= parts["choose"]["mean_s"] + parts["regret"]["mean_s"]
    assert parts["finish"]["mean_s"] >= parts["learn"]["mean_s"] + parts["estimator_state"]["mean_s"]
