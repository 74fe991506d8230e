"""`swarm-alloc sim` as a subprocess, checked by a real MAVLink peer: MAVSDK (native binding) as a ground station."""

from __future__ import annotations

import asyncio
import math
import socket
import sys
from collections.abc import AsyncIterator, Callable
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission_raw import MissionItem, MissionRawError
from pymavlink.dialects.v20 import common as M

from sitl_mock.process import FleetProcess, start_fleet

SIM = [sys.executable, "-m", "swarm_alloc", "sim"]
HOME_LAT, HOME_LON = 47.397742, 8.545594


def free_udp_port() -> int:
    """A port the OS just handed out (MAVSDK's udpin needs a number; nothing binds a fixed one)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def mission(n: int, height: float = 20.0) -> list[MissionItem]:
    """``n`` waypoints ~10 m apart going north (frame 6 = GLOBAL_RELATIVE_ALT_INT)."""
    return [MissionItem(i, 6, 16, 1 if i == 0 else 0, 1, 0.0, 0.0, 0.0, math.nan,
                        round((HOME_LAT + i * 9e-5) * 1e7), round(HOME_LON * 1e7), height + (i % 7), 0)
            for i in range(n)]


def fields(item: MissionItem) -> tuple[Any, ...]:
    p4 = None if math.isnan(item.param4) else item.param4
    return (item.seq, item.frame, item.command, item.autocontinue, item.param1, item.param2, item.param3, p4,
            item.x, item.y, item.z, item.mission_type)


class Station:
    """MAVSDK as a ground station listening on one UDP port."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))

    async def connect(self, count: int = 1, timeout: float = 15.0) -> list[Any]:
        await self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{self.port}")
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while loop.time() < end:
            systems = [s for s in await self.mavsdk.get_systems() if await s.has_autopilot()]
            if len(systems) >= count:
                return systems
            await asyncio.sleep(0.1)
        raise AssertionError(f"MAVSDK saw fewer than {count} autopilots")


@pytest.fixture
async def station() -> AsyncIterator[Callable[[], Station]]:
    made: list[Station] = []

    def make() -> Station:
        s = Station(free_udp_port())
        made.append(s)
        return s

    yield make
    for s in made:
        s.mavsdk.destroy()


async def first_valid_position(telemetry: TelemetryAsync) -> Any:
    async for position in telemetry.subscribe_position():
        if not math.isnan(position.latitude_deg):
            return position
    raise AssertionError("no position")


async def first_battery(telemetry: TelemetryAsync) -> Any:
    async for battery in telemetry.subscribe_battery():
        return battery
    raise AssertionError("no battery")


def run_fleet(station: Station, *args: str) -> FleetProcess:
    return start_fleet(["--gcs", f"127.0.0.1:{station.port}", "--status-s", "1", *args], command=SIM)


async def test_mavsdk_uploads_and_downloads_200_items_and_reads_position_and_battery(
        station: Callable[[], Station]) -> None:
    gcs = station()
    with run_fleet(gcs) as fleet:
        (system,) = await gcs.connect()
        raw = MissionRawAsync(system)
        items = mission(200)
        await raw.upload_mission(items)
        downloaded = await raw.download_mission()
        assert [fields(i) for i in downloaded] == [fields(i) for i in items]
        telemetry = TelemetryAsync(system)
        position = await asyncio.wait_for(first_valid_position(telemetry), 10)
        assert position.latitude_deg == pytest.approx(HOME_LAT, abs=1e-6)
        assert position.absolute_altitude_m == pytest.approx(488.0, abs=0.01)
        battery = await asyncio.wait_for(first_battery(telemetry), 10)
        assert battery.remaining_percent == pytest.approx(100.0)
        assert battery.voltage_v == pytest.approx(16.8, abs=0.01)
    assert fleet.returncode == 0


async def test_mavsdk_mission_round_trip_survives_10_percent_loss(station: Callable[[], Station]) -> None:
    gcs = station()
    with run_fleet(gcs, "--loss", "0.1", "--seed", "3") as fleet:
        (system,) = await gcs.connect()
        raw = MissionRawAsync(system)
        items = mission(200)
        failures = 0
        for _attempt in range(3):  # MAVSDK itself gives up on ~5 % of lossy downloads (FIELD-NOTES): one more try
            try:
                await raw.upload_mission(items)
                downloaded = await raw.download_mission()
                break
            except MissionRawError:
                failures += 1
        else:
            raise AssertionError("three failed round trips at 10 % loss")
        assert failures <= 1, f"{failures} failed round trips"
        assert [fields(i) for i in downloaded] == [fields(i) for i in items]
        telemetry = TelemetryAsync(system)
        position = await asyncio.wait_for(first_valid_position(telemetry), 10)
        assert position.latitude_deg == pytest.approx(HOME_LAT, abs=1e-6)
        battery = await asyncio.wait_for(first_battery(telemetry), 10)
        assert battery.remaining_percent == pytest.approx(100.0)
        status = fleet.status_lines
    assert fleet.returncode == 0
    assert status, "no status line"
    lost = [int(line.split("lost up/down ")[1].split()[0].split("/")[0]) for line in fleet.status_lines]
    assert max(lost) > 0  # the loss really happened


async def test_mavsdk_flies_a_mission_on_five_drones_and_every_item_is_reached(
        station: Callable[[], Station], client_factory: Callable[..., Any]) -> None:
    gcs = station()
    with run_fleet(gcs, "--drones", "5", "--speedup", "8") as fleet:
        systems = await gcs.connect(5)
        listeners = {}
        for sysid, port in fleet.ports.items():
            listeners[sysid] = client_factory(port)
            listeners[sysid].hello()  # become a peer: the vehicle now sends to us too
        n_items = 4
        for system in systems:
            raw = MissionRawAsync(system)
            await raw.upload_mission(mission(n_items, height=10.0))
        for system in systems:
            await ActionAsync(system).arm()
            await MissionRawAsync(system).start_mission()
        reached: dict[int, set[int]] = {s: set() for s in fleet.ports}
        loop = asyncio.get_running_loop()
        end = loop.time() + 40.0
        while loop.time() < end and any(len(r) < n_items for r in reached.values()):
            for sysid, client in listeners.items():
                for message in client.poll(0.01):
                    if message.get_type() == "MISSION_ITEM_REACHED" and message.get_srcSystem() == sysid:
                        reached[sysid].add(message.seq)
            await asyncio.sleep(0)
        assert reached == {s: set(range(n_items)) for s in fleet.ports}
    assert fleet.returncode == 0


async def test_mavsdk_downloads_and_reads_telemetry_from_the_ardupilot_flavor(
        station: Callable[[], Station], client_factory: Callable[..., Any]) -> None:
    gcs = station()
    with run_fleet(gcs, "--flavor", "ardupilot", "--ardupilot-ready-s", "0.5") as fleet:
        (system,) = await gcs.connect()
        client = client_factory(fleet.ports[1])
        client.hello()
        # MAVSDK does not answer legacy MISSION_REQUEST: upload with the tests' own client, as ArduPilot wants it
        items = [M.MAVLink_mission_item_int_message(1, 1, i, 6, 16, 0, 1, 0, 0, 0, 0, round((HOME_LAT + i * 1e-4)
                                                    * 1e7), round(HOME_LON * 1e7), 15.0, 0) for i in range(5)]
        await asyncio.sleep(0.6)
        client.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
        for _ in items:
            request = client.wait_for("MISSION_REQUEST")
            client.send(items[request.seq])
        ack = client.wait_for("MISSION_ACK")
        assert ack.type == M.MAV_MISSION_ACCEPTED
        downloaded = await MissionRawAsync(system).download_mission()
        assert len(downloaded) == 5
        assert (downloaded[0].x, downloaded[0].y) == (round(HOME_LAT * 1e7), round(HOME_LON * 1e7))  # home
        assert [(d.frame, d.x, d.z) for d in downloaded[1:]] == [(3, i.x, i.z) for i in items[1:]]
        position = await asyncio.wait_for(first_valid_position(TelemetryAsync(system)), 10)
        assert position.longitude_deg == pytest.approx(HOME_LON, abs=1e-6)
        heartbeat = client.wait_for("HEARTBEAT")
        assert heartbeat.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and heartbeat.type == M.MAV_TYPE_QUADROTOR
    assert fleet.returncode == 0


async def test_mavsdk_arms_takes_off_and_returns_and_sees_the_flight_modes(station: Callable[[], Station]) -> None:
    from mavsdk.asyncio.plugins.telemetry import FlightMode

    gcs = station()
    with run_fleet(gcs, "--speedup", "4") as fleet:
        (system,) = await gcs.connect()
        action, telemetry = ActionAsync(system), TelemetryAsync(system)
        param = ParamAsync(system)
        assert await param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(2.5)
        await param.set_param_float("MIS_TAKEOFF_ALT", 6.0)
        await action.arm()
        await action.takeoff()

        async def until(stream: AsyncIterator[Any], predicate: Callable[[Any], bool]) -> Any:
            async for value in stream:
                if predicate(value):
                    return value
            raise AssertionError("stream ended")

        await asyncio.wait_for(until(telemetry.subscribe_in_air(), bool), 10)
        await asyncio.wait_for(until(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD), 10)
        position = await asyncio.wait_for(first_valid_position(telemetry), 10)
        assert position.relative_altitude_m == pytest.approx(6.0, abs=0.6)  # the parameter is live
        await action.return_to_launch()
        await asyncio.wait_for(until(telemetry.subscribe_flight_mode(),
                                     lambda m: m == FlightMode.RETURN_TO_LAUNCH), 10)
        await asyncio.wait_for(until(telemetry.subscribe_armed(), lambda armed: not armed), 20)
    assert fleet.returncode == 0
