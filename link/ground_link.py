"""``GroundLink``: the ground station's end of a MAVLink link to a swarm.

One transport (``udpin:…`` serves a whole swarm from one socket) and one codec; vehicles are told apart by
system id. Incoming packets are decoded, recorded to the tlog, and dispatched: HEARTBEATs drive liveness,
mission and command replies go to the transfer that waits for them, the rest updates the vehicle's telemetry.
Mission transfers and commands are the no-I/O state machines of ``link.mission_transfer``; this module is
their one asyncio driver (a timer per transfer at its deadline, messages fed as they arrive). Transfers to
different vehicles run concurrently; one vehicle has at most one mission transfer at a time.

Every time the link reads or waits for is on its ``Clock`` (``link.clock``): the 1 Hz heartbeat, the liveness
tick, transfer deadlines and ``wait_vehicle``'s timeout are the clock's timers, so a ``FakeClock`` drives them
all in a test without waiting.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from types import TracebackType
from typing import BinaryIO

from link.clock import Clock, MonotonicClock, Timer
from link.codec import CodecStats, MavCodec, Message, mavlink, mode_command_params
from link.errors import (
    InvalidSetting,
    LinkClosed,
    LinkError,
    LinkTimeout,
    LocalProtocolError,
    RemoteProtocolError,
    TransferCancelled,
    TransportError,
    UnknownVehicle,
)
from link.event_stream import EventStream, Subscription
from link.events import (
    ArmedChanged,
    DuplicateSystemId,
    Event,
    MissionCurrentChanged,
    MissionItemReached,
    ModeChanged,
    StatusText,
    VehicleFound,
    VehicleLost,
)
from link.mission import MissionItem, MissionType, items_equivalent
from link.mission_transfer import (
    CommandTransfer,
    MissionClear,
    MissionDownload,
    MissionUpload,
    UploadResult,
)
from link.telemetry import VehicleState, VehicleTelemetry
from link.tlog import TlogWriter
from link.transfer_driver import TransferDriver, TransferMachine
from link.transports import Address, Transport, open_transport

__all__ = ["EventStream", "GroundLink"]

_log = logging.getLogger("link")

_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_MISSION_IDS = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_COUNT,
        mavlink.MAVLINK_MSG_ID_MISSION_ACK,
    }
)
_COMMAND_ACK = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
_ITEM_REACHED = mavlink.MAVLINK_MSG_ID_MISSION_ITEM_REACHED
_MISSION_CURRENT = mavlink.MAVLINK_MSG_ID_MISSION_CURRENT
_STATUSTEXT = mavlink.MAVLINK_MSG_ID_STATUSTEXT
_GCS_TYPE = mavlink.MAV_TYPE_GCS
_NO_AUTOPILOT = mavlink.MAV_AUTOPILOT_INVALID
#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arming/disarming past the safety checks (the dialect's
#: description of the command gives the value; it has no constant for it)
_FORCE_ARM_DISARM = 21196
#: peers (source addresses of valid packets) a ``udpin`` link keeps sending its HEARTBEAT to, at most; beyond
#: that a new address is not kept (a vehicle's own address still is, in place of the longest-silent peer)
MAX_PEERS = 256
#: a peer heard from for this long is forgotten (it is remembered again with its next valid packet), s
PEER_SILENT_S = 30.0
#: other addresses tracked per system id while its vehicle is heard from its own (the longest-silent goes)
MAX_RIVAL_SOURCES = 8


class _Rival:
    """Another address sending with a vehicle's system id: when it was ``last`` heard, and whether the vehicle's
    own address was heard after it appeared (``both``: two senders, not a vehicle back on a new port)."""

    __slots__ = ("both", "last")

    def __init__(self, now: float) -> None:
        self.last = now
        self.both = False


class GroundLink:
    """The ground station's MAVLink link to a swarm; use as ``async with GroundLink("udpin:0.0.0.0:14550") as gl``.

    ``url``: a transport URL (``link.transports``). ``sign_key``: 32 bytes to sign everything sent and reject
    unsigned, wrongly signed and replayed packets (counted in ``stats()``). ``clock``: monotonic seconds and
    timers (the state machines', liveness and heartbeat time; ``MonotonicClock`` by default). ``tlog``: a path
    or binary file to record all traffic to. ``system_id``/``component_id``: our identity (255/190, a ground
    station). ``heartbeat_period_s``: our HEARTBEAT period. ``lost_after_s``: silence after which a vehicle is
    reported lost. A bad setting raises ``InvalidSetting``.

    One source per vehicle: a vehicle is bound to the address its first HEARTBEAT came from. Packets with its
    system id from any other address are not taken in (no telemetry, no acks: ``rival_packets`` counts them),
    and commands keep going to the bound address, until that address has sent no HEARTBEAT for
    ``lost_after_s``; then a HEARTBEAT from the new address moves the vehicle there (reported lost, then found
    again). Another address sending as the vehicle's own component while the bound one is heard — still heard
    after the other appeared — is reported as one ``DuplicateSystemId`` per change of the set of addresses.
    Without signing this is all a link can do against a sender that spoofs a system id; with signing such
    packets never get this far.
    """

    def __init__(
        self,
        url: str,
        *,
        sign_key: bytes | None = None,
        clock: Clock | None = None,
        tlog: str | os.PathLike[str] | BinaryIO | None = None,
        system_id: int = 255,
        component_id: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
        heartbeat_period_s: float = 1.0,
        lost_after_s: float = 5.0,
        wall_time: Callable[[], float] = time.time,
        event_queue_size: int = 10_000,
    ) -> None:
        if not heartbeat_period_s > 0:
            raise InvalidSetting("heartbeat_period_s", "a positive number of seconds", heartbeat_period_s)
        if not lost_after_s > 0:
            raise InvalidSetting("lost_after_s", "a positive number of seconds", lost_after_s)
        self.url = url
        self._clock: Clock = clock if clock is not None else MonotonicClock()
        self._codec = MavCodec(system_id, component_id, sign_key=sign_key, wall_time=wall_time)
        self._tlog_target = tlog
        self._tlog: TlogWriter | None = None
        self._wall_time = wall_time
        self.system_id = system_id
        self.component_id = component_id
        self.heartbeat_period_s = heartbeat_period_s
        self.lost_after_s = lost_after_s
        self._event_queue_size = event_queue_size
        self._transport: Transport | None = None
        self._states: dict[int, VehicleState] = {}
        self._rivals: dict[int, dict[Address, _Rival]] = {}  # sysid → another address sending with it
        self._peers: dict[Address, float] = {}  # udpin: peer → when last heard (its HEARTBEAT goes there)
        self._pinned: set[Address] = set()  # peers of add_peer: never forgotten
        self._identities: dict[int, dict[tuple[int, int], float]] = {}
        self._duplicates_reported: dict[int, frozenset[str]] = {}
        self._locks: dict[int, asyncio.Lock] = {}
        self._active: dict[int, TransferDriver] = {}
        self._commands: dict[tuple[int, int], TransferDriver] = {}
        self._waiters: dict[int, list[asyncio.Future[None]]] = {}
        self._uploaded: dict[tuple[int, int], tuple[tuple[MissionItem, ...], int]] = {}
        self._subscriptions: set[Subscription] = set()
        self._tick_s = min(0.1, heartbeat_period_s / 4)
        self._heartbeat_timer: Timer | None = None
        self._liveness_timer: Timer | None = None
        self._heartbeat_message = mavlink.MAVLink_heartbeat_message(
            _GCS_TYPE, _NO_AUTOPILOT, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
        )
        self._closed = False
        self.transport_error: Exception | None = None
        #: messages whose handling raised (logged and skipped; the link goes on)
        self.handler_errors = 0
        #: messages with a known vehicle's system id from another address than the vehicle's (not taken in)
        self.rival_packets = 0
        #: new peers not kept because ``MAX_PEERS`` were kept already
        self.peers_refused = 0

    # ------------------------------------------------------------------ lifecycle

    async def __aenter__(self) -> GroundLink:
        await self.open()
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.close()

    async def open(self) -> None:
        """Open the transport and the tlog, and start the heartbeat/liveness loop."""
        if self._transport is not None:
            return
        if self._tlog_target is not None:
            self._tlog = TlogWriter(self._tlog_target, wall_time=self._wall_time)
        self._transport = await open_transport(self.url, self)
        self._on_heartbeat_timer()  # our first HEARTBEAT at once; the next ones every heartbeat_period_s
        self._liveness_timer = self._clock.call_at(self._clock.now() + self._tick_s, self._on_liveness_timer)

    async def close(self) -> None:
        """Cancel running transfers (telling the vehicles), stop, close the transport, flush the tlog."""
        if self._closed:
            return
        self._closed = True
        for driver in [*self._active.values(), *self._commands.values()]:
            driver.cancel()
            driver.fail(TransferCancelled(driver.sysid, "transfer (link closed)"))
        for timer in (self._heartbeat_timer, self._liveness_timer):
            if timer is not None:
                timer.cancel()
        self._heartbeat_timer = self._liveness_timer = None
        for sysid, waiters in self._waiters.items():
            for future in waiters:
                if not future.done():
                    future.set_exception(LinkClosed("waiting for its HEARTBEAT", sysid))
        for subscription in list(self._subscriptions):
            subscription.end()
        if self._transport is not None:
            self._transport.close()
        if self._tlog is not None:
            self._tlog.close()

    # ------------------------------------------------------------------ what we know

    @property
    def clock(self) -> Clock:
        """The link's clock: the time of ``last_heartbeat``, of events, and of every timer of the link."""
        return self._clock

    @property
    def local_port(self) -> int | None:
        """The local port of the transport (the bound port for ``udpin:…:0``); None for serial."""
        return None if self._transport is None else self._transport.local_port

    def stats(self) -> CodecStats:
        """Packet counters: decoded, sent, bad (CRC, framing, signature), unknown."""
        return self._codec.stats()

    def vehicles(self) -> dict[int, VehicleTelemetry]:
        """A snapshot of every vehicle heard so far, by system id (lost ones have ``connected`` False)."""
        return {sysid: state.snapshot() for sysid, state in sorted(self._states.items())}

    def telemetry(self, sysid: int) -> VehicleTelemetry:
        """A snapshot of one vehicle; ``UnknownVehicle`` if it was never heard."""
        return self._state(sysid).snapshot()

    def add_peer(self, host: str, port: int) -> None:
        """Reach out to a vehicle that listens (e.g. a SITL on a known UDP port): it is sent our HEARTBEAT now
        and every period, and answers to it. Only for ``udpin`` links (the others have their one peer)."""
        if self._transport is None or self._transport.endpoint.kind != "udpin":
            raise LocalProtocolError(f"add_peer needs an open udpin link, not {self.url!r}")
        self._pinned.add((host, port))
        self._transport.remember((host, port))
        self._send_heartbeat((host, port))

    def pause_reading(self) -> None:
        """Take in nothing more until :meth:`resume_reading`: the vehicles' state and the events stay what they
        are; what arrives meanwhile waits in the system's buffers and is taken in, in order, when reading resumes."""
        if self._transport is not None:
            self._transport.pause_reading()

    def resume_reading(self) -> None:
        """Take in again what arrives, first what waited while reading was paused."""
        if self._transport is not None:
            self._transport.resume_reading()

    def peers(self) -> tuple[Address, ...]:
        """Where our HEARTBEAT goes: the peers of ``add_peer`` and (``udpin``) up to ``MAX_PEERS`` addresses that
        sent valid packets in the last ``PEER_SILENT_S``; the fixed peer of the other transports."""
        return () if self._transport is None else self._transport.peers()

    def events(self) -> EventStream:
        """Subscribe to the event stream (``async for event in link.events(): …``)."""
        subscription = Subscription(self._event_queue_size)
        self._subscriptions.add(subscription)
        if self._closed:
            subscription.end()
        return EventStream(subscription, self._clock, lambda: self._subscriptions.discard(subscription))

    async def wait_vehicle(self, sysid: int, timeout: float = 10.0) -> VehicleTelemetry:
        """Wait until vehicle ``sysid`` is connected (its HEARTBEAT heard); ``LinkTimeout`` after ``timeout`` s
        of the link's clock; ``LinkClosed`` if the link closes first."""
        state = self._states.get(sysid)
        if state is not None and state.connected:
            return state.snapshot()
        future: asyncio.Future[None] = asyncio.get_running_loop().create_future()

        def expire() -> None:
            if not future.done():
                future.set_exception(LinkTimeout("a HEARTBEAT", sysid, 1, timeout))

        self._waiters.setdefault(sysid, []).append(future)
        timer = self._clock.call_at(self._clock.now() + timeout, expire)
        try:
            await future
        finally:
            timer.cancel()
            with contextlib.suppress(ValueError):
                self._waiters.get(sysid, []).remove(future)
        return self._states[sysid].snapshot()

    # ------------------------------------------------------------------ missions and commands

    async def upload_mission(
        self,
        sysid: int,
        items: Sequence[MissionItem],
        mission_type: int = MissionType.MISSION,
        *,
        verify: bool = False,
        skip_unchanged: bool = True,
    ) -> UploadResult:
        """Upload ``items`` to vehicle ``sysid``. The mission is validated first (``InvalidMission``).

        ``skip_unchanged``: when the vehicle reports (MISSION_CURRENT.mission_id) the opaque id it gave the
        last mission we uploaded, and ``items`` mean the same, nothing is sent (``skipped`` in the result).
        ``verify``: download afterwards and compare item by item (``items_equivalent``; item 0 is not compared
        on ArduPilot, which keeps home there); a difference raises ``RemoteProtocolError``.
        Raises ``MissionRejected``, ``LinkTimeout``, ``TransferCancelled``.
        """
        state = self._state(sysid)
        items = tuple(items)
        machine = MissionUpload(  # validates the mission
            items,
            own_system=self.system_id,
            own_component=self.component_id,
            target_system=sysid,
            target_component=state.component,
            mission_type=mission_type,
        )
        if skip_unchanged:
            last = self._uploaded.get((sysid, mission_type))
            if last is not None and last[1] != 0 and state.mission_opaque_id == last[1] and _same(last[0], items):
                return UploadResult(sysid, mission_type, len(items), last[1], 0, 0, skipped=True)
        await self._run_transfer(sysid, machine)
        result = machine.result
        if result is None:  # pragma: no cover - a finished machine without error has a result
            raise RemoteProtocolError("upload finished without a result", sysid)
        self._uploaded[(sysid, mission_type)] = (items, result.opaque_id)
        if mission_type == MissionType.MISSION and result.opaque_id:
            state.mission_opaque_id = result.opaque_id  # what the vehicle's next MISSION_CURRENT will say
        if mission_type == MissionType.MISSION:
            state.reset_reached()
        if verify:
            downloaded = await self.download_mission(sysid, mission_type)
            # ArduPilot keeps home in item 0 of the mission and returns that instead of what was uploaded
            home_first = mission_type == MissionType.MISSION and state.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            _check_same(sysid, items, downloaded, 1 if home_first else 0)
            result = replace(result, verified=True)
        return result

    async def download_mission(self, sysid: int, mission_type: int = MissionType.MISSION) -> list[MissionItem]:
        """Download vehicle ``sysid``'s mission of ``mission_type`` (items as the vehicle returns them)."""
        state = self._state(sysid)
        machine = MissionDownload(
            own_system=self.system_id,
            own_component=self.component_id,
            target_system=sysid,
            target_component=state.component,
            mission_type=mission_type,
        )
        await self._run_transfer(sysid, machine)
        return [] if machine.result is None else list(machine.result.items)

    async def clear_mission(self, sysid: int, mission_type: int = MissionType.MISSION) -> None:
        """Clear vehicle ``sysid``'s mission of ``mission_type`` (``MissionType.ALL``: all types)."""
        state = self._state(sysid)
        machine = MissionClear(
            own_system=self.system_id,
            own_component=self.component_id,
            target_system=sysid,
            target_component=state.component,
            mission_type=mission_type,
        )
        await self._run_transfer(sysid, machine)
        self._uploaded.pop((sysid, mission_type), None)

    def cancel_transfer(self, sysid: int) -> bool:
        """Cancel vehicle ``sysid``'s mission transfer, if one runs: it raises ``TransferCancelled``."""
        driver = self._active.get(sysid)
        if driver is None:
            return False
        driver.cancel()
        driver.fail(TransferCancelled(sysid, "mission transfer"))
        return True

    async def command(self, sysid: int, command_id: int, *params: float, component: int | None = None) -> None:
        """Send COMMAND_LONG ``command_id`` (≤ 7 params) and wait for its ACK, re-sending on silence.

        Raises ``CommandRejected`` (with the MAV_RESULT) or ``LinkTimeout``.
        """
        state = self._state(sysid)
        key = (sysid, command_id)
        while key in self._commands:  # one of each command per vehicle at a time
            with contextlib.suppress(LinkError):
                await asyncio.shield(self._commands[key].future)
        machine = CommandTransfer(
            command_id,
            params,
            own_system=self.system_id,
            own_component=self.component_id,
            target_system=sysid,
            target_component=state.component if component is None else component,
        )
        driver = TransferDriver(machine, sysid, self._clock, self._send_to)
        self._commands[key] = driver
        try:
            await self._drive(driver)
        finally:
            self._commands.pop(key, None)

    async def start_mission(self, sysid: int, first_item: int = 0, last_item: int = 0) -> None:
        """MAV_CMD_MISSION_START from ``first_item`` to ``last_item`` (0, 0: the whole mission)."""
        await self.command(sysid, mavlink.MAV_CMD_MISSION_START, first_item, last_item)

    async def arm(self, sysid: int, *, force: bool = False) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM (arm); ``force`` bypasses pre-arm checks (param2 21196)."""
        await self.command(sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, _FORCE_ARM_DISARM if force else 0)

    async def disarm(self, sysid: int, *, force: bool = False) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM (disarm)."""
        await self.command(sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, _FORCE_ARM_DISARM if force else 0)

    async def set_mode(self, sysid: int, mode: str) -> None:
        """Switch flight mode by name (ArduPilot ``"GUIDED"``, ``"AUTO"``…; PX4 ``"MISSION"``, ``"LOITER"``…)
        with MAV_CMD_DO_SET_MODE; ``LocalProtocolError`` for a name this vehicle's autopilot does not have."""
        state = self._state(sysid)
        params = mode_command_params(state.autopilot, state.vehicle_type, mode)
        if params is None:
            raise LocalProtocolError(f"system {sysid} (autopilot {state.autopilot}) has no flight mode {mode!r}")
        await self.command(sysid, mavlink.MAV_CMD_DO_SET_MODE, *params)

    async def takeoff(self, sysid: int, rel_alt_m: float) -> None:
        """MAV_CMD_NAV_TAKEOFF to ``rel_alt_m`` above home (yaw unchanged)."""
        await self.command(sysid, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, rel_alt_m)

    async def return_to_launch(self, sysid: int) -> None:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
        await self.command(sysid, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)

    async def land(self, sysid: int) -> None:
        """MAV_CMD_NAV_LAND where the vehicle is."""
        await self.command(sysid, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, float("nan"), float("nan"), float("nan"), 0)

    async def set_current_item(self, sysid: int, seq: int) -> None:
        """MAV_CMD_DO_SET_MISSION_CURRENT: make mission item ``seq`` the current one."""
        await self.command(sysid, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, seq)

    async def set_message_interval(self, sysid: int, message_id: int, rate_hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: stream ``message_id`` at ``rate_hz`` (0: stop it)."""
        interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        await self.command(sysid, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, interval_us)

    def send(self, message: Message, sysid: int | None = None) -> None:
        """Send any dialect message, to vehicle ``sysid`` or to every peer."""
        if sysid is None:
            self._send_raw(self._codec.encode(message), None)
        else:
            self._send_to(sysid, message)

    # ------------------------------------------------------------------ driver

    async def _run_transfer(self, sysid: int, machine: TransferMachine) -> None:
        lock = self._locks.setdefault(sysid, asyncio.Lock())
        async with lock:
            if self._closed:
                raise TransferCancelled(sysid, "transfer (link closed)")
            driver = TransferDriver(machine, sysid, self._clock, self._send_to)
            self._active[sysid] = driver
            try:
                await self._drive(driver)
            finally:
                if self._active.get(sysid) is driver:
                    del self._active[sysid]

    async def _drive(self, driver: TransferDriver) -> None:
        try:
            driver.apply(driver.machine.start(self._clock.now()))
            await driver.future
        except asyncio.CancelledError:
            driver.cancel()
            raise
        finally:
            driver.stop()
        if driver.machine.error is not None:
            raise driver.machine.error

    def _state(self, sysid: int) -> VehicleState:
        state = self._states.get(sysid)
        if state is None:
            raise UnknownVehicle(sysid)
        return state

    def _send_to(self, sysid: int, message: Message) -> None:
        state = self._states.get(sysid)
        data = self._codec.encode(message)
        if self._tlog is not None:
            self._tlog.write(data)
        if self._transport is not None:
            self._transport.send(data, None if state is None else state.address)

    def _send_raw(self, data: bytes, address: Address | None) -> None:
        if self._tlog is not None:
            self._tlog.write(data)
        if self._transport is not None:
            self._transport.send(data, address)

    def _send_heartbeat(self, address: Address | None = None) -> None:
        self._send_raw(self._codec.encode(self._heartbeat_message), address)

    def _emit(self, event: Event) -> None:
        for subscription in self._subscriptions:
            subscription.put(event)

    def _on_heartbeat_timer(self) -> None:
        """Every ``heartbeat_period_s`` (1 Hz): peers silent for ``PEER_SILENT_S`` are forgotten; our HEARTBEAT
        to every peer; the signing clock moves; tlog flush."""
        now = self._clock.now()
        self._heartbeat_timer = self._clock.call_at(now + self.heartbeat_period_s, self._on_heartbeat_timer)
        self._forget_silent_peers(now)
        self._codec.tick_signing_clock()
        self._send_heartbeat()
        if self._tlog is not None:
            self._tlog.flush()

    def _on_liveness_timer(self) -> None:
        """Every 0.1 s (a quarter of a shorter heartbeat period): ``check_liveness``."""
        now = self._clock.now()
        self._liveness_timer = self._clock.call_at(now + self._tick_s, self._on_liveness_timer)
        self.check_liveness(now)

    def check_liveness(self, now: float | None = None) -> None:
        """Report vehicles silent for ``lost_after_s`` as lost (runs by itself every 0.1 s of the link's clock)."""
        now = self._clock.now() if now is None else now
        for sysid, state in self._states.items():
            if state.connected and now - state.last_heartbeat >= self.lost_after_s:
                state.connected = False
                self._emit(VehicleLost(sysid, now, now - state.last_heartbeat))

    # ------------------------------------------------------------------ receiving (the hot path)

    def on_datagram(self, data: bytes, address: Address) -> None:
        """Transport callback: one UDP datagram from ``address``."""
        now = self._clock.now()
        messages = self._codec.decode_datagram(data)
        if messages and self._transport is not None:
            peers = self._peers
            if address in peers:
                peers[address] = now
            else:
                self._new_peer(address, now, vehicle=False)
        dispatch = self._dispatch
        for message in messages:
            try:
                dispatch(message, address, now)
            except Exception:  # a handler that fails on odd content is logged; the link goes on
                self._handler_failed(message)

    def on_stream(self, data: bytes) -> None:
        """Transport callback: bytes from a stream (TCP, serial)."""
        now = self._clock.now()
        dispatch = self._dispatch
        for message in self._codec.decode_stream(data):
            try:
                dispatch(message, None, now)
            except Exception:  # a handler that fails on odd content is logged; the link goes on
                self._handler_failed(message)

    def _handler_failed(self, message: Message) -> None:
        self.handler_errors += 1
        _log.exception("link: handling %s from system %s failed", message.get_type(), message.get_srcSystem())

    def on_closed(self, error: Exception | None) -> None:
        """Transport callback: the transport closed (TCP peer gone, serial unplugged)."""
        if self._closed:
            return
        self.transport_error = error
        now = self._clock.now()
        for sysid, state in self._states.items():
            if state.connected:
                state.connected = False
                self._emit(VehicleLost(sysid, now, now - state.last_heartbeat))
        reason = "the transport closed" if error is None else f"the transport closed: {error}"
        for driver in [*self._active.values(), *self._commands.values()]:
            driver.fail(TransportError(self.url, reason))

    def _dispatch(self, message: Message, address: Address | None, now: float) -> None:
        if self._tlog is not None:
            self._tlog.write(message.get_msgbuf())
        header = message.get_header()
        msg_id = header.msgId
        sysid = header.srcSystem
        if msg_id == _HEARTBEAT:
            self._on_heartbeat(message, sysid, header.srcComponent, address, now)
            return
        state = self._states.get(sysid)
        if state is None:
            return
        if address != state.address:  # a second source for this system id: noticed, never taken in
            self._rival(sysid, header.srcComponent, state, address, now)
            return
        if msg_id in _MISSION_IDS:
            driver = self._active.get(sysid)
            if driver is not None:
                driver.feed(message, now)
            return
        if msg_id == _COMMAND_ACK:
            command_driver = self._commands.get((sysid, message.command))
            if command_driver is not None:
                command_driver.feed(message, now)
            return
        state.ingest(message, now, msg_id)
        if msg_id == _ITEM_REACHED:
            if not state.items_reached or state.items_reached[-1] != message.seq:
                state.item_reached(message.seq)
                self._emit(MissionItemReached(sysid, now, message.seq))
        elif msg_id == _MISSION_CURRENT:
            if message.seq != state.last_current_seq:
                state.last_current_seq = message.seq
                self._emit(MissionCurrentChanged(sysid, now, message.seq, state.mission_total or 0))
        elif msg_id == _STATUSTEXT:
            text = message.text
            if isinstance(text, bytes):
                text = text.decode("utf-8", "replace")
            self._emit(StatusText(sysid, now, message.severity, text))

    def _on_heartbeat(self, message: Message, sysid: int, component: int, address: Address | None, now: float) -> None:
        if message.type == _GCS_TYPE or message.autopilot == _NO_AUTOPILOT:
            return  # another ground station, or a non-autopilot component
        state = self._states.get(sysid)
        if state is None:
            state = self._states[sysid] = VehicleState(sysid, now)
            self._bind(state, address, now)
        elif address != state.address:
            if now - state.last_heartbeat < self.lost_after_s:
                self._rival(sysid, component, state, address, now)  # the vehicle's own address is alive: it stays
                return
            self._rebind(state, address, now)
        state.component = component
        previous_mode, mode, previous_armed = state.heartbeat(message, now)
        if address is None:
            self._check_identities(message, sysid, now)
        elif sysid in self._rivals:  # the vehicle's own address, heard after the others appeared
            for rival in self._rivals[sysid].values():
                rival.both = True
            self._check_rivals(sysid, state, now)
        if not state.connected:
            state.connected = True
            self._emit(VehicleFound(sysid, now, component, message.autopilot, message.type, address, state.seen))
            state.seen = True
            self._send_heartbeat(address)
            for future in self._waiters.pop(sysid, []):
                if not future.done():
                    future.set_result(None)
        elif mode != previous_mode:
            self._emit(ModeChanged(sysid, now, mode, previous_mode))
        if state.armed != previous_armed:
            self._emit(ArmedChanged(sysid, now, state.armed))

    # ------------------------------------------------------------------ sources: peers, one address per vehicle

    def _new_peer(self, address: Address, now: float, *, vehicle: bool) -> None:
        """Remember a peer that sent valid packets (``udpin`` answers each); at most ``MAX_PEERS``, but a
        ``vehicle``'s address takes the place of the longest-silent peer that is no vehicle's."""
        peers = self._peers
        if len(peers) >= MAX_PEERS:
            if not vehicle:
                self.peers_refused += 1
                return
            bound = {state.address for state in self._states.values()}
            others = [(last, peer) for peer, last in peers.items() if peer not in bound and peer not in self._pinned]
            if not others:
                self.peers_refused += 1
                return
            self._forget_peer(min(others)[1])
        peers[address] = now
        if self._transport is not None:
            self._transport.remember(address)

    def _forget_peer(self, address: Address) -> None:
        del self._peers[address]
        if self._transport is not None and address not in self._pinned:
            self._transport.forget(address)

    def _forget_silent_peers(self, now: float) -> None:
        for peer in [p for p, last in self._peers.items() if now - last >= PEER_SILENT_S]:
            self._forget_peer(peer)

    def _bind(self, state: VehicleState, address: Address | None, now: float) -> None:
        state.address = address
        if address is not None and self._transport is not None and address not in self._peers:
            self._new_peer(address, now, vehicle=True)

    def _rebind(self, state: VehicleState, address: Address | None, now: float) -> None:
        """The vehicle's address sent no HEARTBEAT for ``lost_after_s``: it is heard from ``address`` now."""
        if state.connected:  # silent that long, even if the liveness tick has not said so yet
            state.connected = False
            self._emit(VehicleLost(state.sysid, now, now - state.last_heartbeat))
        self._rivals.pop(state.sysid, None)
        self._duplicates_reported.pop(state.sysid, None)
        self._bind(state, address, now)

    def _rival(self, sysid: int, component: int, state: VehicleState, address: Address | None, now: float) -> None:
        """A packet with ``sysid`` from ``address``, which is not the vehicle's: counted; its source tracked if it
        claims the vehicle's own component (another component of the vehicle may have a socket of its own)."""
        self.rival_packets += 1
        if address is None or component != state.component:
            return
        rivals = self._rivals.setdefault(sysid, {})
        rival = rivals.get(address)
        if rival is None:
            if len(rivals) >= MAX_RIVAL_SOURCES:
                del rivals[min(rivals, key=lambda a: rivals[a].last)]
            rivals[address] = _Rival(now)
        else:
            rival.last = now
        self._check_rivals(sysid, state, now)

    def _check_rivals(self, sysid: int, state: VehicleState, now: float) -> None:
        """Report a duplicate system id when another address is heard while the vehicle's own still is: its
        HEARTBEAT came after the other address appeared (not a vehicle that came back on a new port)."""
        window = self.lost_after_s
        rivals = self._rivals[sysid]
        for old in [a for a, rival in rivals.items() if now - rival.last >= window]:
            del rivals[old]
        if not rivals:
            del self._rivals[sysid]
        both = [a for a, rival in rivals.items() if rival.both]
        if not both or now - state.last_heartbeat >= window or state.address is None:
            self._duplicates_reported.pop(sysid, None)
            return
        self._report_duplicate(sysid, now, frozenset(f"{host}:{port}" for host, port in (state.address, *both)))

    def _check_identities(self, message: Message, sysid: int, now: float) -> None:
        """On a stream (one peer, no addresses): two autopilot identities with one system id in the window."""
        window = self.lost_after_s
        identities = self._identities.setdefault(sysid, {})
        identities[(message.autopilot, message.type)] = now
        for old in [key for key, when in identities.items() if now - when >= window]:
            del identities[old]
        if len(identities) < 2:
            self._duplicates_reported.pop(sysid, None)
            return
        self._report_duplicate(sysid, now, frozenset(f"autopilot {a} type {t}" for (a, t) in identities))

    def _report_duplicate(self, sysid: int, now: float, names: frozenset[str]) -> None:
        if self._duplicates_reported.get(sysid) != names:
            self._duplicates_reported[sysid] = names
            self._emit(DuplicateSystemId(sysid, now, tuple(sorted(names))))

def _same(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
    return len(a) == len(b) and all(items_equivalent(x, y) for x, y in zip(a, b, strict=True))


def _check_same(sysid: int, sent: Sequence[MissionItem], received: Sequence[MissionItem], first: int = 0) -> None:
    if len(sent) != len(received):
        raise RemoteProtocolError(f"downloaded {len(received)} items after uploading {len(sent)}", sysid)
    for index, (x, y) in enumerate(zip(sent, received, strict=True)):
        if index >= first and not items_equivalent(x, y):
            raise RemoteProtocolError(f"downloaded item {index} differs from the upload: {y} != {x}", sysid)


