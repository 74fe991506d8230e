"""A real :class:`~swarm_alloc.station.shell.Station` in this process for the console's API tests: the demo
mission, the real store and estimator, a link with no vehicles (nothing flies) and a clock the test sets; the
``web`` operator serves its console on 127.0.0.1 and a free port."""

from __future__ import annotations

import json
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import aiohttp
import numpy as np
import pytest

from swarm_alloc.learning.estimators.bayes import BayesEstimator
from swarm_alloc.mission import find_mission, load_mission
from swarm_alloc.planning.decision import Decision
from swarm_alloc.station.session import open_session
from swarm_alloc.station.shell import CycleRecord, Station
from swarm_alloc.station.store import Store
from swarm_alloc.web import WebOperator
from swarm_alloc.web.security import HEADER

from .test_console_rules import CountingDriver


class NoVehicles:
    """A link that has heard no vehicle (the station's view of the fleet stays empty)."""

    def telemetry(self, sysid: int) -> Any:
        raise KeyError(sysid)

    async def command(self, sysid: int, command_id: int, *params: float) -> None:
        raise AssertionError("nothing is commanded in these tests")


@dataclass
class Console:
    """The station, its console's operator and an HTTP client sending what the page sends."""

    station: Station
    operator: WebOperator
    store: Store
    session: aiohttp.ClientSession

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.operator.server.port}"

    async def post(self, path: str, body: Any) -> tuple[int, dict[str, Any]]:
        data = body if isinstance(body, str) else json.dumps(body)
        async with self.session.post(self.base + path, data=data.encode(),
                                     headers={"Content-Type": "application/json", HEADER: self.operator.token}) as r:
            return r.status, json.loads(await r.text())

    async def state(self) -> dict[str, Any]:
        async with self.session.get(f"{self.base}/api/state?token={self.operator.token}") as r:
            assert r.status == 200, await r.text()
            result: dict[str, Any] = json.loads(await r.text())
            return result

    def events(self, kind: str) -> list[dict[str, Any]]:
        """The station store's events of ``kind`` (their details)."""
        return [e.detail for e in self.store.events([self.station.session_id]) if e.kind == kind]

    def ended_cycle(self, supply: list[int], demand: list[int], **story: Any) -> tuple[Decision, CycleRecord]:
        """A cycle the core decides for {a, b} and that has ended (its record among the station's), as the station
        would have it when it asks for its rating; ``story``: the record's experiment / corrected_from / …"""
        station = self.station
        decision = station.core.decide(np.array(supply), np.array(demand), t=station.driver.now(), trigger="period")
        record = CycleRecord(
            cycle=decision.cycle, t_start=decision.t, trigger="period", mode=decision.mode,
            supply=decision.supply.tolist(), demand=decision.demand.tolist(), flows=decision.flows.tolist(),
            objective=decision.objective, unserved=decision.unserved.tolist(), lost=[], t_end=decision.t + 60.0,
            units_planned=decision.units, field_supply=decision.field_supply.tolist(),
            field_demand=decision.field_demand.tolist(), **story,
        )
        station.records.append(record)
        return decision, record

    def review(self, decision: Decision) -> Any:
        station = self.station
        return station.core.review(decision, t=station.driver.now(), done=np.zeros((station.m, station.n), np.int64),
                                   class_names=[c.name for c in station.mission.classes], sysids=station.sysids)


@asynccontextmanager
async def console_of(folder: Path, **options: Any) -> AsyncIterator[Console]:
    mission = load_mission(find_mission("demo"))
    with Store.open(folder / "station.db") as store:
        session = open_session(store, mission, seed=1, resume=False, config={})
        operator = WebOperator(push_interval_s=0.05, **options)
        station = Station(mission, link=NoVehicles(), driver=CountingDriver(), operator=operator,
                          estimator=session.estimator, store=store, session_id=session.session_id, seed=1)
        await operator.start(station)
        try:
            async with aiohttp.ClientSession() as client:
                yield Console(station, operator, store, client)
        finally:
            await operator.stop()


def spy_on_corrections(monkeypatch: pytest.MonkeyPatch) -> list[tuple[Any, ...]]:
    """Record what the station's estimator is given to learn as corrections ((supply, demand, shown, corrected),
    extended by the whole decision); the estimator's own ``observe_correction`` runs as ever."""
    calls: list[tuple[Any, ...]] = []
    original = BayesEstimator.observe_correction

    def spy(self: BayesEstimator, supply: Any, demand: Any, shown: Any, corrected: Any) -> None:
        calls.append(tuple(np.asarray(v).tolist() for v in (supply, demand, shown, corrected)))
        original(self, supply, demand, shown, corrected)

    monkeypatch.setattr(BayesEstimator, "observe_correction", spy)
    return calls
