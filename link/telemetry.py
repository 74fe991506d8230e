"""Per-vehicle telemetry: a mutable state the link updates message by message, and frozen snapshots of it.

``VehicleState.ingest`` is on the hot path (every telemetry message): it dispatches on the message id to a
small handler that stores fields; snapshots (``VehicleTelemetry``) are built only when asked for.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

from link.codec import Message, extension_u32, mavlink, mode_name

__all__ = ["NamedValue", "VehicleState", "VehicleTelemetry"]

_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
#: byte offset of MISSION_CURRENT.mission_id (an extension pymavlink 2.4.50 lacks)
_MISSION_ID_OFFSET = 6
#: NAMED_VALUE_FLOAT names kept per vehicle: beyond that the least recently updated name goes (counted in
#: ``named_values_dropped``), so a flood of distinct names cannot grow the station's memory
MAX_NAMED_VALUES = 64
#: MISSION_ITEM_REACHED entries kept per vehicle (the newest; ``items_reached_count`` counts them all)
ITEMS_REACHED_KEPT = 1024
#: SYS_STATUS sensor bit of the autopilot's pre-arm checks (ArduPilot: healthy once they pass)
_PREARM_CHECK = mavlink.MAV_SYS_STATUS_PREARM_CHECK


@dataclass(frozen=True, slots=True)
class NamedValue:
    """The latest NAMED_VALUE_FLOAT of one name: ``value``, its arrival ``time`` (link clock, s) and the
    vehicle's ``time_boot_ms``."""

    value: float
    time: float
    time_boot_ms: int


@dataclass(frozen=True, slots=True)
class VehicleTelemetry:
    """A snapshot of one vehicle. ``None`` marks what the vehicle has not reported yet.

    Position: ``lat_deg``, ``lon_deg`` (degrees), ``rel_alt_m`` (above home, m), ``alt_msl_m`` (m),
    ``heading_deg``, ``ground_speed_m_s``; battery: ``battery_remaining_pct`` (0–100), ``battery_voltage_v``;
    ``mode`` (name), ``armed``, ``system_status`` (MAV_STATE); mission: ``mission_seq`` (current item),
    ``mission_total``, ``items_reached`` (seqs reached since the last upload, in order: the newest
    ``ITEMS_REACHED_KEPT`` of them), ``items_reached_count`` (how many were reached since the last upload, the
    ones no longer kept included: a reader that took ``k`` takes ``count − k`` from the end), ``mission_opaque_id``;
    ``last_heartbeat`` (link clock, s); ``connected`` (False once lost); ``named_values`` by name (the
    ``MAX_NAMED_VALUES`` most recently updated; ``named_values_dropped`` counts the names that had to go).
    Readiness (ArduPilot): ``prearm_ok`` from SYS_STATUS's pre-arm check bit (None when the vehicle reports no such
    check); ``landed_state`` (MAV_LANDED_STATE of EXTENDED_SYS_STATE, None until one came); ``status_text`` the
    latest STATUSTEXT and ``warning_text`` the latest of severity WARNING or worse (a refusal's reason), with the
    link-clock time ``warning_time`` it came.
    """

    sysid: int
    component: int
    address: tuple[str, int] | None
    autopilot: int
    vehicle_type: int
    connected: bool
    last_heartbeat: float
    mode: str
    armed: bool
    system_status: int
    lat_deg: float | None
    lon_deg: float | None
    rel_alt_m: float | None
    alt_msl_m: float | None
    heading_deg: float | None
    ground_speed_m_s: float | None
    position_time: float | None
    battery_remaining_pct: float | None
    battery_voltage_v: float | None
    mission_seq: int | None
    mission_total: int | None
    mission_opaque_id: int
    items_reached: tuple[int, ...]
    items_reached_count: int
    last_item_reached: int | None
    named_values: Mapping[str, NamedValue]
    named_values_dropped: int
    messages_received: int
    prearm_ok: bool | None = None
    landed_state: int | None = None
    status_text: str | None = None
    warning_text: str | None = None
    warning_time: float | None = None


class VehicleState:
    """What the link knows of one vehicle; updated by ``ingest`` from the vehicle's messages."""

    def __init__(self, sysid: int, now: float) -> None:
        self.sysid = sysid
        self.component = 1
        self.address: tuple[str, int] | None = None
        self.autopilot = mavlink.MAV_AUTOPILOT_INVALID
        self.vehicle_type = 0
        self.connected = False
        self.seen = False  # connected at least once before
        self.last_heartbeat = now
        self.base_mode = 0
        self.custom_mode = -1
        self.mode = ""
        self.armed = False
        self.system_status = 0
        self.lat_deg: float | None = None
        self.lon_deg: float | None = None
        self.rel_alt_m: float | None = None
        self.alt_msl_m: float | None = None
        self.heading_deg: float | None = None
        self.ground_speed_m_s: float | None = None
        self.position_time: float | None = None
        self.battery_remaining_pct: float | None = None
        self.battery_voltage_v: float | None = None
        self.mission_seq: int | None = None
        self.mission_total: int | None = None
        self.mission_opaque_id = 0
        self.last_current_seq: int | None = None
        self.items_reached: collections.deque[int] = collections.deque(maxlen=ITEMS_REACHED_KEPT)
        self.items_reached_count = 0
        #: name → (value, arrival time, time_boot_ms), least recently updated first
        self.named: dict[str, tuple[float, float, int]] = {}
        self.named_dropped = 0
        self.messages_received = 0
        self.prearm_ok: bool | None = None
        self.landed_state: int | None = None
        self.status_text: str | None = None
        self.warning_text: str | None = None
        self.warning_time: float | None = None
        self._handlers: dict[int, Callable[[Message, float], None]] = {
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position_int,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery_status,
            mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: self._named_value_float,
            mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: self._mission_current,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            mavlink.MAVLINK_MSG_ID_STATUSTEXT: self._statustext,
        }

    def ingest(self, message: Message, now: float, msg_id: int | None = None) -> None:
        """Take one telemetry message into the state (messages this state does not track are ignored).

        ``msg_id``: the message's id when the caller already has it (``message.get_msgId()`` otherwise).
        """
        self.messages_received += 1
        handler = self._handlers.get(message.get_msgId() if msg_id is None else msg_id)
        if handler is not None:
            handler(message, now)

    def heartbeat(self, message: Message, now: float) -> tuple[str, str, bool]:
        """Take a HEARTBEAT; returns (previous mode, mode, previous armed)."""
        previous_mode, previous_armed = self.mode, self.armed
        self.last_heartbeat = now
        self.autopilot = message.autopilot
        self.vehicle_type = message.type
        self.system_status = message.system_status
        self.armed = bool(message.base_mode & _ARMED)
        if message.base_mode != self.base_mode or message.custom_mode != self.custom_mode:
            self.base_mode = message.base_mode
            self.custom_mode = message.custom_mode
            self.mode = mode_name(message)
        return previous_mode, self.mode, previous_armed

    def _global_position_int(self, m: Message, now: float) -> None:
        self.lat_deg = m.lat * 1e-7
        self.lon_deg = m.lon * 1e-7
        self.rel_alt_m = m.relative_alt * 1e-3
        self.alt_msl_m = m.alt * 1e-3
        self.heading_deg = None if m.hdg == 0xFFFF else m.hdg * 0.01
        self.ground_speed_m_s = math.hypot(m.vx, m.vy) * 0.01
        self.position_time = now

    def _sys_status(self, m: Message, now: float) -> None:
        if m.battery_remaining >= 0:
            self.battery_remaining_pct = float(m.battery_remaining)
        if m.voltage_battery != 0xFFFF:
            self.battery_voltage_v = m.voltage_battery * 1e-3
        if m.onboard_control_sensors_present & _PREARM_CHECK:
            self.prearm_ok = bool(m.onboard_control_sensors_health & _PREARM_CHECK)

    def _extended_sys_state(self, m: Message, now: float) -> None:
        self.landed_state = int(m.landed_state)

    def _statustext(self, m: Message, now: float) -> None:
        text = m.text
        if isinstance(text, bytes):
            text = text.decode("utf-8", "replace")
        text = text.rstrip("\x00")
        self.status_text = text
        if m.severity <= mavlink.MAV_SEVERITY_WARNING:
            self.warning_text = text
            self.warning_time = now

    def _battery_status(self, m: Message, now: float) -> None:
        if m.id != 0:
            return
        if m.battery_remaining >= 0:
            self.battery_remaining_pct = float(m.battery_remaining)
        cells = [v for v in m.voltages if v != 0xFFFF]
        if cells:
            self.battery_voltage_v = sum(cells) * 1e-3

    def _named_value_float(self, m: Message, now: float) -> None:
        name = m.name
        if isinstance(name, bytes):
            name = name.decode("ascii", "replace")
        named = self.named
        if named.pop(name, None) is None and len(named) >= MAX_NAMED_VALUES:
            del named[next(iter(named))]  # the least recently updated name
            self.named_dropped += 1
        named[name] = (m.value, now, m.time_boot_ms)

    def _mission_current(self, m: Message, now: float) -> None:
        self.mission_seq = m.seq
        if m.total != 0xFFFF and m.total:
            self.mission_total = m.total
        self.mission_opaque_id = extension_u32(m, _MISSION_ID_OFFSET)

    def item_reached(self, seq: int) -> None:
        self.items_reached.append(seq)
        self.items_reached_count += 1

    def reset_reached(self) -> None:
        """A new mission: nothing of it reached yet."""
        self.items_reached.clear()
        self.items_reached_count = 0

    def snapshot(self) -> VehicleTelemetry:
        """A frozen copy of the current state."""
        named = {name: NamedValue(v, t, b) for name, (v, t, b) in self.named.items()}
        return VehicleTelemetry(
            sysid=self.sysid,
            component=self.component,
            address=self.address,
            autopilot=self.autopilot,
            vehicle_type=self.vehicle_type,
            connected=self.connected,
            last_heartbeat=self.last_heartbeat,
            mode=self.mode,
            armed=self.armed,
            system_status=self.system_status,
            lat_deg=self.lat_deg,
            lon_deg=self.lon_deg,
            rel_alt_m=self.rel_alt_m,
            alt_msl_m=self.alt_msl_m,
            heading_deg=self.heading_deg,
            ground_speed_m_s=self.ground_speed_m_s,
            position_time=self.position_time,
            battery_remaining_pct=self.battery_remaining_pct,
            battery_voltage_v=self.battery_voltage_v,
            mission_seq=self.mission_seq,
            mission_total=self.mission_total,
            mission_opaque_id=self.mission_opaque_id,
            items_reached=tuple(self.items_reached),
            items_reached_count=self.items_reached_count,
            last_item_reached=self.items_reached[-1] if self.items_reached else None,
            named_values=MappingProxyType(named),
            named_values_dropped=self.named_dropped,
            messages_received=self.messages_received,
            prearm_ok=self.prearm_ok,
            landed_state=self.landed_state,
            status_text=self.status_text,
            warning_text=self.warning_text,
            warning_time=self.warning_time,
        )
