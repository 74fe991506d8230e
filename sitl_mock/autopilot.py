"""One simulated autopilot: a vehicle model, its mission stores, its telemetry, and its command handling.

No I/O: :meth:`Autopilot.receive` takes a decoded message addressed to this vehicle and returns the messages
to send back: the mission protocol (:mod:`sitl_mock.mission_protocol`), the parameter protocol
(:mod:`sitl_mock.params`), MISSION_SET_CURRENT, SET_MODE, TIMESYNC, and commands. Commands (COMMAND_LONG and
COMMAND_INT) are answered with COMMAND_ACK:

| command | behaviour |
|---|---|
| COMPONENT_ARM_DISARM (400) | param1 1 arm / 0 disarm (param2 21196 forces a disarm in the air) |
| NAV_TAKEOFF (22) | param7 altitude: AMSL for PX4, above home for ArduPilot; NaN or lower → 2.5 m above home |
| NAV_RETURN_TO_LAUNCH (20), NAV_LAND (21), NAV_LOITER_UNLIM (17) | RTL, LAND, HOLD |
| DO_SET_MODE (176) | param2/param3 custom mode (PX4 main/sub; ArduCopter mode number); also the SET_MODE message |
| MISSION_START (300) | fly the mission (param1 > first item: from that item) |
| DO_REPOSITION (192) | fly to param5/param6 (lat/lon deg, NaN: keep) at param7 (m AMSL, NaN: keep) and hold |
| DO_SET_MISSION_CURRENT (224) | param1 seq (-1: keep), param2 1: reset; also MISSION_SET_CURRENT |
| SET_MESSAGE_INTERVAL (511), GET_MESSAGE_INTERVAL (510) | stream rates |
| REQUEST_MESSAGE (512), REQUEST_AUTOPILOT_CAPABILITIES (520) | AUTOPILOT_VERSION, HOME_POSITION, … once |
| anything else | MAV_RESULT_UNSUPPORTED |
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.flavors import Flavor
from sitl_mock.mission_items import FENCE, MISSION, RALLY, MissionItem
from sitl_mock.mission_protocol import MissionServer
from sitl_mock.params import ParameterServer
from sitl_mock.scenario import VehicleSpec
from sitl_mock.telemetry import LinkStats, TelemetryBuilder, TelemetrySchedule
from sitl_mock.vehicle import Event, ItemReached, MissionChanged, Mode, StatusText, Vehicle

#: COMMAND_LONG param2 that forces a disarm in flight
FORCE_DISARM = 21196
ACCEPTED = int(mavlink.MAV_RESULT_ACCEPTED)
DENIED = int(mavlink.MAV_RESULT_DENIED)
UNSUPPORTED = int(mavlink.MAV_RESULT_UNSUPPORTED)

_PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})
_MISSION_MESSAGES = frozenset({
    "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
    "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL",
})


def _whole(value: float, default: int = -1) -> int:
    """A command parameter as an integer; NaN and infinities (which a peer may send) become ``default``."""
    return round(value) if math.isfinite(value) else default


def statustext(severity: int, text: str) -> Any:
    """A STATUSTEXT (text cut to the 50 bytes the message holds)."""
    return mavlink.MAVLink_statustext_message(severity, text.encode("ascii", "replace")[:50], 0, 0)


class Autopilot:
    """A vehicle with its mission server, telemetry schedule and command handling."""

    def __init__(self, spec: VehicleSpec, flavor: Flavor, *, position_rate_hz: float = 5.0,
                 ready_at: float = 0.0, capacity: dict[int, int] | None = None,
                 streams_off: frozenset[int] = frozenset()) -> None:
        self.sysid = spec.sysid
        self.flavor = flavor
        self.vehicle = Vehicle(spec, flavor.first_item)
        self.server = MissionServer(spec.sysid, ardupilot=flavor.name == "ardupilot", home_item=self.home_item,
                                    capacity=capacity, ready_at=ready_at)
        self.schedule = TelemetrySchedule(position_rate_hz, streams_off)
        self.link = LinkStats()
        self.telemetry = TelemetryBuilder(self.vehicle, flavor, self._mission_ids, self._mission_total, self.link)
        self.params = ParameterServer(self.vehicle, flavor.name)
        self.reached: list[tuple[float, int]] = []
        self.commands = 0

    def home_item(self) -> MissionItem:
        s = self.vehicle.spec
        return MissionItem(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                           round(s.home_lat * 1e7), round(s.home_lon * 1e7), s.home_alt, MISSION)

    def _mission_ids(self) -> tuple[int, int, int]:
        ids = self.server.ids
        return ids[MISSION], ids[FENCE], ids[RALLY]

    def _mission_total(self) -> int:
        return len(self.server.stores[MISSION])

    # ------------------------------------------------------------------------------------------------ outputs

    def telemetry_due(self, t: float) -> list[Any]:
        return [self.telemetry.build(msg_id, t) for msg_id in self.schedule.due(t)]

    def event_messages(self, events: list[Event], t: float) -> list[Any]:
        out: list[Any] = []
        for event in events:
            if isinstance(event, ItemReached):
                self.reached.append((t, event.seq))
                out.append(mavlink.MAVLink_mission_item_reached_message(event.seq))
            elif isinstance(event, StatusText):
                out.append(statustext(event.severity, event.text))
            elif isinstance(event, MissionChanged):
                out.append(self.telemetry.mission_current(t))
        return out

    def poll(self, wall_now: float, t: float) -> list[Any]:
        return self.server.poll(wall_now)

    # ------------------------------------------------------------------------------------------------ inputs

    def receive(self, msg: Any, wall_now: float, t: float) -> list[Any]:
        """Answer a message addressed to this vehicle (component 0 or 1)."""
        kind = msg.get_type()
        if kind in _MISSION_MESSAGES:
            out = self.server.handle(msg, wall_now)
            if MISSION in self.server.take_changes():
                self.vehicle.load_mission(self.server.stores[MISSION])
            return out + self.event_messages(self.vehicle.drain_events(), t)
        if kind in _PARAM_MESSAGES:
            return self.params.handle(msg)
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.commands += 1
            return self._command(msg, t)
        if kind == "MISSION_SET_CURRENT":
            self.vehicle.set_current(msg.seq)
            events = self.vehicle.drain_events()
            return self.event_messages(events, t) or [self.telemetry.mission_current(t)]
        if kind == "SET_MODE":
            mode = self.flavor.mode_from_custom(msg.custom_mode)
            result = UNSUPPORTED if mode is None else self.vehicle.set_mode(mode)
            return [self._ack(msg, mavlink.MAVLINK_MSG_ID_SET_MODE, result),
                    *self.event_messages(self.vehicle.drain_events(), t)]
        if kind == "TIMESYNC" and msg.tc1 == 0:
            return [mavlink.MAVLink_timesync_message(round(wall_now * 1e9), msg.ts1, msg.get_srcSystem(),
                                                     msg.get_srcComponent())]
        return []

    def _ack(self, msg: Any, command: int, result: int) -> Any:
        return mavlink.MAVLink_command_ack_message(command, int(result), 0, 0, msg.get_srcSystem(),
                                                   msg.get_srcComponent())

    def _command(self, msg: Any, t: float) -> list[Any]:
        command = msg.command
        params = (msg.param1, msg.param2, msg.param3, msg.param4)
        if msg.get_type() == "COMMAND_INT":
            p5, p6, p7 = msg.x / 1e7, msg.y / 1e7, msg.z
        else:
            p5, p6, p7 = msg.param5, msg.param6, msg.param7
        extra: list[Any] = []
        result = self._run_command(command, params, (p5, p6, p7), t, extra)
        return [self._ack(msg, command, result), *extra, *self.event_messages(self.vehicle.drain_events(), t)]

    def _run_command(self, command: int, p: tuple[float, float, float, float], xyz: tuple[float, float, float],
                     t: float, extra: list[Any]) -> int:
        v = self.vehicle
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                return v.arm()
            return v.disarm(force=_whole(p[1]) == FORCE_DISARM)
        if command == mavlink.MAV_CMD_NAV_TAKEOFF:
            alt = xyz[2]
            if not math.isfinite(alt):
                return v.takeoff(None)
            return v.takeoff(alt if self.flavor.name == "px4" else v.spec.home_alt + alt)
        if command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return v.set_mode(Mode.RTL)
        if command == mavlink.MAV_CMD_NAV_LAND:
            return v.set_mode(Mode.LAND)
        if command == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            return v.set_mode(Mode.HOLD)
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            mode = self.flavor.mode_from_command(p[1], p[2])
            return UNSUPPORTED if mode is None else v.set_mode(mode)
        if command == mavlink.MAV_CMD_DO_REPOSITION:
            lat, lon, alt_amsl = (x if math.isfinite(x) else None for x in xyz)
            if lat is not None and not (-90 <= lat <= 90 and lon is not None and -180 <= lon <= 180):
                return DENIED
            return v.goto(lat, lon, alt_amsl)
        if command == mavlink.MAV_CMD_MISSION_START:
            first = _whole(p[0])
            return v.start_mission(first if first > self.flavor.first_item else None)
        if command == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = _whole(p[0])
            reset = _whole(p[1]) == 1
            if seq == -1:
                seq = v.current
            if not v.set_current(seq, reset=reset):
                return DENIED
            return ACCEPTED
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = math.isfinite(p[1]) and self.schedule.set_interval_us(_whole(p[0]), p[1], t)
            return ACCEPTED if ok else UNSUPPORTED
        if command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = _whole(p[0])
            extra.append(mavlink.MAVLink_message_interval_message(msg_id, self.schedule.interval_us(msg_id)))
            return ACCEPTED
        if command in (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            msg_id = (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                      if command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES else _whole(p[0]))
            if not self.telemetry.can_build(msg_id):
                return UNSUPPORTED
            extra.append(self.telemetry.build(msg_id, t))
            return ACCEPTED
        return UNSUPPORTED
