"""The lockstep step started ahead (``LockstepDriver.ahead``), against the sitl_mock fleet as its own process:
the fleet makes the next step while the station handles what it heard before; until the station asks the fleet
for something, the link takes nothing of that step in; what the station sends meanwhile reaches the fleet after
the step. (That replays stepping ahead give the same report every run: ``test_replay``,
``test_replay_lossy_determinism``.)"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import GroundLink
from link.clock import FakeClock
from sitl_mock.process import start_fleet
from swarm_alloc.errors import InvalidArgumentError
from swarm_alloc.mission import find_mission, load_mission
from swarm_alloc.station.clock import LockstepDriver, PacedLink
from swarm_alloc.station.replay import _meet_fleet
from swarm_alloc.station.scenario_export import write_scenario

pytestmark = pytest.mark.timeout(240)


@asynccontextmanager
async def lockstep_fleet(
    tmp_path: Path, tlog: Path | None = None
) -> AsyncIterator[tuple[Any, GroundLink, LockstepDriver]]:
    """The demo's fleet in lockstep on virtual timers, a link on its clock (recording ``tlog``), and the replay's
    driver."""
    mission = load_mission(find_mission("demo"))
    scenario = tmp_path / "scenario.toml"
    write_scenario(mission, scenario, seed=1)
    clock = FakeClock()
    async with GroundLink("udpin:127.0.0.1:0", clock=clock, tlog=tlog) as link:
        args = ["--scenario", str(scenario), "--gcs", f"127.0.0.1:{link.local_port}", "--lockstep",
                "--virtual-timers", "--seed", "1", "--status-s", "0", "--shared-socket",
                "--no-stream", "GLOBAL_POSITION_INT"]  # (the one the tests ask for)
        with start_fleet(args):
            driver = await _meet_fleet(link, mission, clock)
            yield mission, link, driver


async def test_the_fleet_steps_ahead_and_the_station_hears_it_only_when_it_asks(tmp_path: Path) -> None:
    async with lockstep_fleet(tmp_path) as (mission, link, driver):
        sysid = mission.drones[0].sysid
        await driver.advance(1.0)
        start = driver.now()
        heard, steps = link.telemetry(sysid), driver.steps
        assert await driver.ahead(1.0)
        assert driver.now() == pytest.approx(start + 1.0)  # the station's clock is after the step already
        await asyncio.sleep(0.5)  # the fleet has made the step (wall time), and said so
        assert link.telemetry(sysid) == heard  # … but nothing of it was taken in
        await driver.sync()  # the station asks the fleet: everything before the answer comes in
        later = link.telemetry(sysid)
        assert later.last_heartbeat == pytest.approx(start + 1.0) and later != heard
        await driver.advance(1.0)  # completes the step started ahead: no other step is made
        assert driver.steps == steps + 1 and driver.now() == pytest.approx(start + 1.0)


async def test_what_the_station_sends_after_starting_a_step_reaches_the_fleet_after_it(tmp_path: Path) -> None:
    tlog = tmp_path / "session.tlog"
    async with lockstep_fleet(tmp_path, tlog) as (mission, link, driver):
        sysid = mission.drones[0].sysid
        paced = PacedLink(link, driver)
        await driver.advance(1.0)
        start = driver.now()
        # the vehicle stamps the position it is asked for with its own clock (GLOBAL_POSITION_INT is not streamed)
        await paced.command(sysid, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
        assert await driver.ahead(1.0)
        await paced.command(sysid, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
        await driver.advance(1.0)
    stamps = [m.time_boot_ms / 1000 for m in _messages(tlog, "GLOBAL_POSITION_INT") if m.get_srcSystem() == sysid]
    assert stamps == [pytest.approx(start), pytest.approx(start + 1.0)]  # asked at the same time: taken after


def _messages(tlog: Path, kind: str) -> list[Any]:
    connection = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    found = []
    while (message := connection.recv_match(type=kind)) is not None:
        found.append(message)
    connection.close()
    return found


async def test_an_advance_of_another_span_than_the_step_started_ahead_is_refused(tmp_path: Path) -> None:
    async with lockstep_fleet(tmp_path) as (_mission, _link, driver):
        assert await driver.ahead(1.0)
        assert not await driver.ahead(1.0)  # one at a time
        with pytest.raises(InvalidArgumentError, match="started ahead"):
            await driver.advance(2.0)
        before = driver.steps
        await driver.advance(1.0)  # the step started ahead was taken in all the same: the driver goes on
        assert driver.steps == before + 1

