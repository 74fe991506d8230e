"""Asking vehicles for the telemetry the station needs.

A PX4 vehicle streams its telemetry by itself; an ArduPilot one sends only HEARTBEAT (and TIMESYNC, STATUSTEXT)
until a ground station asks, and forgets what it was asked when it reboots. :func:`request_streams` asks one
vehicle for each message of a rate table with MAV_CMD_SET_MESSAGE_INTERVAL, concurrently; a message the vehicle
refuses or does not answer for is asked for the old way, REQUEST_DATA_STREAM of the stream group that carries it.
:class:`StreamKeeper` does that for every vehicle that needs asking (:func:`needs_asking`) when it is found, and
again each time it is found after being lost::

    async with GroundLink("udpin:127.0.0.1:0") as link, StreamKeeper(link) as keeper:
        ...  # keeper.requests[sysid]: what the last request of each vehicle got

Rates are in the vehicle's own time: a SITL running ``--speedup K`` sends them K times faster in wall time.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType, TracebackType
from typing import Any, Protocol

from link.codec import mavlink
from link.errors import LinkError
from link.events import VehicleFound

__all__ = [
    "ARDUPILOT_RATES_HZ",
    "DATA_STREAM_OF",
    "StreamKeeper",
    "StreamRequest",
    "needs_asking",
    "request_streams",
]

_log = logging.getLogger("link.streams")

#: what the station reads, per message id, in Hz of the vehicle's time
ARDUPILOT_RATES_HZ: Mapping[int, float] = MappingProxyType({
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 2.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
})

#: the REQUEST_DATA_STREAM group (MAV_DATA_STREAM) that carries each message on ArduPilot
DATA_STREAM_OF: Mapping[int, int] = MappingProxyType({
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: mavlink.MAV_DATA_STREAM_POSITION,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: mavlink.MAV_DATA_STREAM_EXTENDED_STATUS,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: mavlink.MAV_DATA_STREAM_EXTRA3,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: mavlink.MAV_DATA_STREAM_EXTENDED_STATUS,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: mavlink.MAV_DATA_STREAM_EXTRA3,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: mavlink.MAV_DATA_STREAM_EXTRA3,
})


def needs_asking(autopilot: int) -> bool:
    """Whether a vehicle of this MAV_AUTOPILOT sends its telemetry only when asked (ArduPilot does)."""
    return bool(autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)


class _Link(Protocol):
    """The part of ``GroundLink`` this module uses."""

    async def set_message_interval(self, sysid: int, message_id: int, rate_hz: float) -> None: ...

    def send(self, message: Any, sysid: int | None = None) -> None: ...

    def telemetry(self, sysid: int) -> Any: ...

    def vehicles(self) -> Mapping[int, Any]: ...

    def events(self) -> Any: ...


@dataclass(frozen=True)
class StreamRequest:
    """What one request of a vehicle's streams got: the message ids it ``accepted`` by SET_MESSAGE_INTERVAL,
    and those asked for by REQUEST_DATA_STREAM instead (``fallback``: message id → the refusal's text)."""

    sysid: int
    accepted: tuple[int, ...]
    fallback: Mapping[int, str] = field(default_factory=dict)


async def request_streams(link: _Link, sysid: int, rates: Mapping[int, float] = ARDUPILOT_RATES_HZ) -> StreamRequest:
    """Ask vehicle ``sysid`` for every message of ``rates`` (module docstring); never raises a ``LinkError``."""
    ids = list(rates)
    results = await asyncio.gather(
        *(link.set_message_interval(sysid, msg_id, rates[msg_id]) for msg_id in ids), return_exceptions=True
    )
    accepted: list[int] = []
    fallback: dict[int, str] = {}
    for msg_id, result in zip(ids, results, strict=True):
        if isinstance(result, LinkError):
            fallback[msg_id] = str(result)
        elif isinstance(result, BaseException):
            raise result
        else:
            accepted.append(msg_id)
    groups: dict[int, float] = {}
    for msg_id in fallback:
        group = DATA_STREAM_OF.get(msg_id, mavlink.MAV_DATA_STREAM_ALL)
        groups[group] = max(groups.get(group, 0.0), rates[msg_id])
    try:
        component = int(link.telemetry(sysid).component)
    except KeyError:
        component = 1
    for group, rate in groups.items():
        hz = max(1, round(rate))  # REQUEST_DATA_STREAM takes whole Hz
        link.send(mavlink.MAVLink_request_data_stream_message(sysid, component, group, hz, 1), sysid)
    return StreamRequest(sysid, tuple(accepted), MappingProxyType(fallback))


class StreamKeeper:
    """Asks every vehicle that needs it (:func:`needs_asking`) for ``rates`` when found and when found again
    (module docstring). ``requests``: each vehicle's last :class:`StreamRequest`; ``asked``: how many requests
    each vehicle was sent."""

    def __init__(self, link: _Link, rates: Mapping[int, float] = ARDUPILOT_RATES_HZ) -> None:
        self.link = link
        self.rates = rates
        self.requests: dict[int, StreamRequest] = {}
        self.asked: dict[int, int] = {}
        self._task: asyncio.Task[None] | None = None
        self._jobs: set[asyncio.Task[None]] = set()

    async def __aenter__(self) -> StreamKeeper:
        self.start()
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.stop()

    def start(self) -> None:
        """Subscribe to the link's events and ask the vehicles already connected."""
        if self._task is not None:
            return
        stream = self.link.events()
        for sysid, view in self.link.vehicles().items():
            if view.connected and needs_asking(view.autopilot):
                self._ask(sysid)
        self._task = asyncio.create_task(self._watch(stream), name="stream keeper")

    async def stop(self) -> None:
        """Stop watching; requests under way are cancelled."""
        tasks = [t for t in (self._task, *self._jobs) if t is not None]
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._task = None
        self._jobs.clear()

    async def _watch(self, stream: Any) -> None:
        with stream:
            async for event in stream:
                if isinstance(event, VehicleFound) and needs_asking(event.autopilot):
                    self._ask(event.sysid)

    def _ask(self, sysid: int) -> None:
        self.asked[sysid] = self.asked.get(sysid, 0) + 1
        job = asyncio.create_task(self._request(sysid), name=f"streams of {sysid}")
        self._jobs.add(job)
        job.add_done_callback(self._jobs.discard)

    async def _request(self, sysid: int) -> None:
        request = await request_streams(self.link, sysid, self.rates)
        self.requests[sysid] = request
        if request.fallback:
            _log.info("streams: system %s refused SET_MESSAGE_INTERVAL for %s; asked by REQUEST_DATA_STREAM",
                      sysid, sorted(request.fallback))
