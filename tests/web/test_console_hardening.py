"""The console under hostile or unlucky input, over real HTTP (no browser): a pause and a resume at the same moment
leave it showing what the fleet does; a deeply nested body, an integer of 400 digits or cells of 2⁶³ in a plan
are a 400 saying why, never a 500; a cell of 2⁶³ never wraps into a feasible plan."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import aiohttp
import numpy as np
import pytest

from swarm_alloc.mission import find_mission, load_mission
from swarm_alloc.web import PlanEditError, WebOperator, check_override
from swarm_alloc.web.pause import MAV_CMD_DO_PAUSE_CONTINUE, MAV_CMD_NAV_LOITER_UNLIM, FleetPause, PausableDriver
from swarm_alloc.web.security import HEADER

from .test_console_rules import CAPABLE, SHOWN, CountingDriver, review


@dataclass
class FakeLink:
    """Drones that fly their missions until told to hold; each command takes a seeded random round trip."""

    sysids: list[int]
    rng: np.random.Generator
    hovering: dict[int, bool] = field(default_factory=dict)

    async def command(self, sysid: int, command: int, *params: float) -> None:
        await asyncio.sleep(float(self.rng.uniform(0.0, 0.02)))
        if command in (MAV_CMD_DO_PAUSE_CONTINUE, MAV_CMD_NAV_LOITER_UNLIM):
            self.hovering[sysid] = command == MAV_CMD_NAV_LOITER_UNLIM or params[0] == 0.0
        else:  # MISSION_START
            self.hovering[sysid] = False

    def telemetry(self, sysid: int) -> Any:
        return SimpleNamespace(armed=True, rel_alt_m=30.0)


def _station(seed: int = 0) -> SimpleNamespace:
    mission = load_mission(find_mission("demo"))
    sysids = [d.sysid for d in mission.drones]
    tracks = {s: SimpleNamespace(sysid=s, lost=False, seq_units={1: "unit"}) for s in sysids}
    events: list[tuple[Any, ...]] = []
    return SimpleNamespace(
        mission=mission, driver=CountingDriver(), link=FakeLink(sysids, np.random.default_rng(seed)), tracks=tracks,
        store=SimpleNamespace(record_event=lambda *a: events.append(a)), session_id=1, events=events,
        estimator=SimpleNamespace(observe=lambda *a: None), sysids=sysids,
        core=SimpleNamespace(whole_decision=False, estimate=lambda: np.zeros((mission.m, mission.n))),
        snapshot=lambda: SimpleNamespace(current=None, records=[]),
    )


def _consistent(pause: FleetPause, link: FakeLink) -> bool:
    """What the console says is what the drones do: paused ⇔ every drone holds."""
    return all(link.hovering.get(s, False) == pause.paused for s in link.sysids)


@pytest.mark.parametrize("seed", range(20))
async def test_a_pause_and_a_resume_at_the_same_moment_leave_the_console_showing_what_the_fleet_does(
    seed: int,
) -> None:
    station = _station(seed)
    pause = FleetPause(station, PausableDriver(station.driver))
    rng = np.random.default_rng(seed)
    for _ in range(4):
        first, second = (pause.pause, pause.resume) if rng.random() < 0.5 else (pause.resume, pause.pause)

        async def later(action: Any) -> Any:
            await asyncio.sleep(float(rng.uniform(0.0, 0.03)))  # while the first one's commands are in flight
            return await action()

        await asyncio.gather(first(), later(second))
        assert _consistent(pause, station.link), (pause.paused, station.link.hovering)
        assert pause.driver.paused == pause.paused


async def test_a_resume_asked_during_a_pause_continues_the_drones_that_pause_held() -> None:
    station = _station(1)
    pause = FleetPause(station, PausableDriver(station.driver))
    held, resumed = await asyncio.gather(pause.pause(), pause.resume())
    assert held.paused and sorted(held.commanded) == sorted(station.link.sysids)
    assert not resumed.paused and sorted(resumed.commanded) == sorted(station.link.sysids)
    assert not pause.paused and not any(station.link.hovering.values())


# -- the override check --------------------------------------------------------------------------------------


@pytest.mark.parametrize("cell", [2**63, 2**64, 2**63 - 1, 2**53 + 1, 10**400])
def test_a_huge_cell_never_wraps_into_a_feasible_plan(cell: int) -> None:
    wrapped = [[cell, 0, cell], [0, 2, 0]]  # in int64, 2 × 2⁶³ wraps to 0
    with pytest.raises(PlanEditError):
        check_override(SHOWN, wrapped, CAPABLE)


def test_cells_of_2_63_that_wrap_to_a_feasible_plan_in_int64_are_refused() -> None:
    # in int64 both cells are −2⁶³: row 1 sums to 2, the total to 5 = min(Σa, Σb), columns 0 and 2 go negative
    wraps = [[2, 0, 1], [2**63, 2, 2**63]]
    with pytest.raises(PlanEditError, match="class photo: 18446744073709551616 units planned, only 2 open") as e:
        check_override(SHOWN, wraps, [(0, 1)] * 3)
    assert e.value.row == 1


def test_two_cells_of_2_63_are_refused_by_their_row() -> None:
    with pytest.raises(PlanEditError, match="class inspect: 18446744073709551616 units planned, only 3 open") as e:
        check_override(review([[0, 0, 0], [0, 0, 0]], supply=[3, 2], demand=[2, 2, 2]),
                       [[2**63, 0, 2**63], [0, 0, 0]], CAPABLE)
    assert e.value.row == 0


# -- over HTTP -----------------------------------------------------------------------------------------------


@dataclass
class Console:
    base: str
    session: aiohttp.ClientSession
    server: Any
    operator: WebOperator
    station: SimpleNamespace
    asked: asyncio.Future[Any]

    async def post(self, path: str, body: str) -> tuple[int, dict[str, Any]]:
        async with self.session.post(f"{self.base}{path}", data=body.encode(),
                                     headers={"Content-Type": "application/json", HEADER: self.operator.token}) as r:
            return r.status, json.loads(await r.text())


@pytest.fixture
async def console() -> AsyncIterator[Console]:
    station = _station(3)
    operator = WebOperator(push_interval_s=0.05)
    await operator.start(station)
    asked = asyncio.ensure_future(operator.rate(review([[1, 1, 0], [0, 1, 1]], supply=[2, 2], demand=[2, 2, 2])))
    await asyncio.sleep(0)
    base = f"http://127.0.0.1:{operator.server.port}"
    try:
        async with aiohttp.ClientSession() as session:
            yield Console(base, session, operator.server, operator, station, asked)
    finally:
        asked.cancel()
        await operator.stop()


NESTED = '{"cycle": 3, "flows": ' + "[" * 100_000 + "]" * 100_000 + "}"


@pytest.mark.parametrize(
    ("path", "body", "says"),
    [
        ("/api/override", NESTED, "nested at most"),
        ("/api/rate", NESTED, "nested at most"),
        ("/api/override", '{"cycle": 3, "flows": ' + "[" * 20 + "]" * 20 + "}", "nested at most"),
        ("/api/override", '{"cycle": 3, "flows": [[' + "1" + "0" * 400 + ', 0, 0], [0, 1, 1]]}', "whole numbers"),
        ("/api/override", '{"cycle": 3, "flows": [[' + "9" * 5000 + ', 0, 0], [0, 1, 1]]}', "JSON body"),
        ("/api/override", '{"cycle": 3, "flows": [[1e400, 0, 0], [0, 1, 1]]}', "whole number"),
        ("/api/override", '{"cycle": 3, "flows": [[9223372036854775808, 0, 9223372036854775808], [0, 2, 0]]}',
         "units planned, only 2 open"),
        ("/api/override", '{"cycle": 3, "flows": [[1, 1, 0], [0, 1, 1]', "JSON body"),
        ("/api/rate", '"good"', "a JSON object"),
        ("/api/override", '{"cycle": 3, "flows": [[1, 1, 0], [0, 1, "\\ud800"]]}', "whole numbers"),
    ],
)
async def test_hostile_bodies_are_a_400_saying_why_never_a_500(console: Console, path: str, body: str,
                                                                says: str) -> None:
    status, answer = await console.post(path, body)
    assert status == 400, answer
    assert says in answer["error"], answer
    assert console.operator.pending is not None and not console.operator.pending.answer.done()  # still asking


async def test_a_good_override_still_goes_through(console: Console) -> None:
    # this stand-in station's estimator learns no corrections: the plan is stored, not learned, the shown one bad
    status, answer = await console.post("/api/override", '{"cycle": 3, "flows": [[1, 0, 1], [1, 1, 0]]}')
    assert status == 200 and answer["shown_plan_rated"] == "bad" and "observe_correction" in answer["not_learned"]
    assert [e[2] for e in console.station.events] == ["demonstration"]
    assert await asyncio.wait_for(console.asked, 5.0) == "bad"


async def test_pause_and_resume_posted_at_once_leave_the_console_showing_what_the_fleet_does(
    console: Console,
) -> None:
    for _ in range(5):
        (s1, paused), (s2, resumed) = await asyncio.gather(console.post("/api/pause", "{}"),
                                                           console.post("/api/resume", "{}"))
        assert (s1, s2) == (200, 200) and paused["paused"] and not resumed["paused"]
        # what /api/state and the websocket show as "paused"
        assert _consistent(console.server.pause, console.station.link), console.station.link.hovering
