"""Fixtures for link's tests: messages as a vehicle would send them, and MAVSDK as an independent autopilot."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import MissionItem
from link.codec import MavCodec


class VehicleSide:
    """Encodes messages from a vehicle's identity and decodes them as the station would (real headers)."""

    def __init__(self, sysid: int = 1, compid: int = 1) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.codec = MavCodec(255, 190)

    def wire(self, message: Any) -> bytes:
        data: bytes = message.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def __call__(self, message: Any) -> Any:
        decoded = self.codec.decode_datagram(self.wire(message))
        assert len(decoded) == 1
        return decoded[0]


@pytest.fixture
def vehicle() -> Callable[..., VehicleSide]:
    """``vehicle(sysid=1, compid=1)`` → a callable turning a message into one received from that vehicle."""
    return VehicleSide


def waypoints(n: int, *, lat: float = 47.3977, lon: float = 8.5456, alt: float = 20.0) -> list[MissionItem]:
    return [MissionItem.waypoint(i, lat + i * 1e-5, lon - i * 1e-5, alt + i % 7, current=int(i == 0)) for i in range(n)]


@pytest.fixture
def make_waypoints() -> Callable[..., list[MissionItem]]:
    return waypoints


@contextlib.asynccontextmanager
async def mavsdk_autopilot(gcs_port: int, sysid: int) -> AsyncIterator[tuple[Any, asyncio.Queue[Any]]]:
    """MAVSDK as the vehicle (ComponentType.AUTOPILOT, MissionRawServerAsync), sending to the station's port.

    Yields (mavsdk, queue of (result, plan) per incoming mission).
    """
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw_server import MissionRawServerAsync

    config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    config.system_id = sysid
    drone = Mavsdk(config)
    await drone.add_any_connection(f"udpout://127.0.0.1:{gcs_port}")
    server = MissionRawServerAsync(await drone.server_component())
    incoming: asyncio.Queue[Any] = asyncio.Queue()

    async def listen() -> None:
        async for result_and_plan in server.subscribe_incoming_mission():
            await incoming.put(result_and_plan)

    task = asyncio.create_task(listen())
    await asyncio.sleep(0)
    try:
        yield drone, incoming
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        drone.destroy()


@pytest.fixture
def mavsdk_vehicle() -> Callable[[int, int], contextlib.AbstractAsyncContextManager[tuple[Any, asyncio.Queue[Any]]]]:
    return mavsdk_autopilot


class RawPeer(asyncio.DatagramProtocol):
    """A bare UDP MAVLink endpoint built on pymavlink alone: sends what a test tells it, records what it gets."""

    def __init__(self, sysid: int, compid: int = 1, sign_key: bytes | None = None) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser = mavlink.MAVLink(None, 0, 0)
        self.parser.robust_parsing = True
        if sign_key is not None:
            import time

            self.mav.signing.secret_key = sign_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
            self.parser.signing.secret_key = sign_key
        self.received: list[Any] = []
        self.transport: asyncio.DatagramTransport | None = None
        self.target: tuple[str, int] | None = None

    def datagram_received(self, data: bytes, addr: Any) -> None:
        for message in self.parser.parse_buffer(data) or []:
            if message.get_type() != "BAD_DATA":
                self.received.append(message)

    def wire(self, message: Any) -> bytes:
        data: bytes = message.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def send(self, message: Any) -> bytes:
        data = self.wire(message)
        self.send_bytes(data)
        return data

    def send_bytes(self, data: bytes) -> None:
        assert self.transport is not None and self.target is not None
        self.transport.sendto(data, self.target)

    def heartbeat(self, autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode: int = 0) -> bytes:
        return self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, autopilot, base_mode, 0, 4, 3))

    def of_type(self, name: str) -> list[Any]:
        return [m for m in self.received if m.get_type() == name]

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


@contextlib.asynccontextmanager
async def raw_peer(gcs_port: int, sysid: int, compid: int = 1, sign_key: bytes | None = None) -> AsyncIterator[RawPeer]:
    loop = asyncio.get_running_loop()
    peer = RawPeer(sysid, compid, sign_key)
    transport, _ = await loop.create_datagram_endpoint(lambda: peer, local_addr=("127.0.0.1", 0))
    peer.transport = transport
    peer.target = ("127.0.0.1", gcs_port)
    try:
        yield peer
    finally:
        peer.close()


@pytest.fixture
def udp_peer() -> Callable[..., contextlib.AbstractAsyncContextManager[RawPeer]]:
    """``async with udp_peer(gcs_port, sysid) as peer``: a pymavlink-only UDP endpoint."""
    return raw_peer


async def until(predicate: Callable[[], bool], timeout: float = 5.0) -> None:
    """Wait (polling every 10 ms) until ``predicate()`` holds; fail the test after ``timeout`` s."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not predicate():
        if loop.time() > end:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.01)


@pytest.fixture
def wait_until() -> Callable[..., Any]:
    return until
