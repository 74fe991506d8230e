"""link.streams: what an ArduPilot vehicle is asked for, the REQUEST_DATA_STREAM fallback, asking again when a
vehicle comes back."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace
from typing import Any

from link import CommandRejected, VehicleFound, mavlink
from link.streams import ARDUPILOT_RATES_HZ, StreamKeeper, needs_asking, request_streams

ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
PX4 = mavlink.MAV_AUTOPILOT_PX4


class FakeEvents:
    def __init__(self) -> None:
        self.queue: asyncio.Queue[Any] = asyncio.Queue()

    def __enter__(self) -> FakeEvents:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def __aiter__(self) -> FakeEvents:
        return self

    async def __anext__(self) -> Any:
        return await self.queue.get()


class FakeLink:
    """Records SET_MESSAGE_INTERVAL requests and sent messages; refuses the message ids in ``refuse``."""

    def __init__(self, refuse: frozenset[int] = frozenset()) -> None:
        self.refuse = refuse
        self.intervals: list[tuple[int, int, float]] = []
        self.sent: list[tuple[Any, int | None]] = []
        self.stream = FakeEvents()
        self.connected: dict[int, Any] = {}

    async def set_message_interval(self, sysid: int, message_id: int, rate_hz: float) -> None:
        self.intervals.append((sysid, message_id, rate_hz))
        if message_id in self.refuse:
            raise CommandRejected(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_UNSUPPORTED, sysid)

    def send(self, message: Any, sysid: int | None = None) -> None:
        self.sent.append((message, sysid))

    def telemetry(self, sysid: int) -> Any:
        return SimpleNamespace(component=1)

    def vehicles(self) -> dict[int, Any]:
        return self.connected

    def events(self) -> FakeEvents:
        return self.stream


def found(sysid: int, autopilot: int, reconnected: bool) -> VehicleFound:
    return VehicleFound(sysid, 0.0, 1, autopilot, mavlink.MAV_TYPE_QUADROTOR, None, reconnected)


def test_only_ardupilot_vehicles_need_asking() -> None:
    assert needs_asking(ARDUPILOT)
    assert not needs_asking(PX4)


async def test_every_message_is_asked_for_by_set_message_interval() -> None:
    link = FakeLink()
    request = await request_streams(link, 3)
    assert sorted(m for s, m, _ in link.intervals if s == 3) == sorted(ARDUPILOT_RATES_HZ)
    assert set(request.accepted) == set(ARDUPILOT_RATES_HZ)
    assert not request.fallback and not link.sent


async def test_a_refused_message_is_asked_for_by_request_data_stream() -> None:
    position = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    link = FakeLink(refuse=frozenset({position}))
    request = await request_streams(link, 4)
    assert position in request.fallback and position not in request.accepted
    [(message, sysid)] = link.sent
    assert sysid == 4 and message.get_type() == "REQUEST_DATA_STREAM"
    assert message.req_stream_id == mavlink.MAV_DATA_STREAM_POSITION and message.start_stop == 1
    assert message.req_message_rate >= 1 and message.target_system == 4


async def test_the_keeper_asks_when_found_and_again_when_found_after_a_loss() -> None:
    link = FakeLink()
    link.connected = {1: SimpleNamespace(connected=True, autopilot=ARDUPILOT),
                      2: SimpleNamespace(connected=True, autopilot=PX4)}
    async with StreamKeeper(link) as keeper:
        await link.stream.queue.put(found(5, ARDUPILOT, reconnected=False))
        await link.stream.queue.put(found(6, PX4, reconnected=False))
        await link.stream.queue.put(found(5, ARDUPILOT, reconnected=True))
        for _ in range(100):
            await asyncio.sleep(0.01)
            if keeper.asked.get(5) == 2 and 5 in keeper.requests and 1 in keeper.requests:
                break
    assert keeper.asked == {1: 1, 5: 2}
    per_vehicle = len(ARDUPILOT_RATES_HZ)
    assert sum(1 for s, _, _ in link.intervals if s == 5) == 2 * per_vehicle
    assert not any(s in (2, 6) for s, _, _ in link.intervals)
