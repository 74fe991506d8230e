"""Telemetry of one vehicle: which messages stream at which rate, and how each is built from the model.

Streams (default rate, Hz of virtual time): HEARTBEAT 1, GLOBAL_POSITION_INT 5 (``--rate``), SYS_STATUS 1,
BATTERY_STATUS 1, EXTENDED_SYS_STATE 1, MISSION_CURRENT 1, GPS_RAW_INT 1, HOME_POSITION 0.2; rates change with
MAV_CMD_SET_MESSAGE_INTERVAL (interval µs; -1 stops a stream, 0 restores its default). The sensed demand
(NAMED_VALUE_FLOAT) is paced by the scenario's sensor rate and built by the fleet. Due times advance in whole
intervals of virtual time, so the telemetry of a virtual span is the same however fast it is simulated.
``FleetOptions.streams_off`` (``--no-stream``) starts some streams switched off (a replay's ground station reads
neither GPS_RAW_INT nor HOME_POSITION, and BATTERY_STATUS only repeats SYS_STATUS's battery).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.flavors import Flavor
from sitl_mock.mavext import MissionCurrent
from sitl_mock.vehicle import Mode, Vehicle

#: message id → default rate, Hz
DEFAULT_RATES_HZ: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
}

SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
)
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)
#: current drawn while airborne / on the ground armed, A (for the reported current only)
HOVER_CURRENT_A = 12.0
IDLE_CURRENT_A = 0.5


@dataclass
class LinkStats:
    """What the vehicle knows about its link (reported in SYS_STATUS)."""

    received: int = 0
    lost: int = 0
    bad: int = 0


class TelemetrySchedule:
    """Per message id: the interval (virtual s, None: off) and the next due time."""

    def __init__(self, position_rate_hz: float = 5.0, off: frozenset[int] = frozenset()) -> None:
        """``off``: message ids that start switched off (MAV_CMD_SET_MESSAGE_INTERVAL can still start them)."""
        self.defaults = dict(DEFAULT_RATES_HZ)
        self.defaults[mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] = position_rate_hz
        self.intervals: dict[int, float | None] = {
            msg_id: (1.0 / hz if hz > 0 and msg_id not in off else None) for msg_id, hz in self.defaults.items()
        }
        self.next_due: dict[int, float] = dict.fromkeys(self.intervals, 0.0)
        self._earliest = 0.0

    def set_interval_us(self, msg_id: int, interval_us: float, now: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics; False if ``msg_id`` is not a stream of this vehicle."""
        if msg_id not in self.defaults:
            return False
        if interval_us < 0:
            self.intervals[msg_id] = None
        elif interval_us == 0:
            hz = self.defaults[msg_id]
            self.intervals[msg_id] = 1.0 / hz if hz > 0 else None
        else:
            self.intervals[msg_id] = interval_us / 1e6
        interval = self.intervals[msg_id]
        if interval is not None:  # the first message one interval from now, then every interval
            self.next_due[msg_id] = now + interval
            self._earliest = min(self._earliest, now + interval)
        return True

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL semantics: µs, -1 if off, 0 if not a stream."""
        if msg_id not in self.intervals:
            return 0
        interval = self.intervals[msg_id]
        return -1 if interval is None else round(interval * 1e6)

    def due(self, now: float) -> list[int]:
        """The ids due at virtual time ``now``; their due times move on by whole intervals."""
        if now + 1e-9 < self._earliest:
            return []
        out = []
        earliest = math.inf
        for msg_id, interval in self.intervals.items():
            if interval is None:
                continue
            due = self.next_due[msg_id]
            if now + 1e-9 >= due:
                out.append(msg_id)
                due += interval
                if due + 1e-9 <= now:  # far behind (rate raised a lot): restart from now
                    due = now + interval
                self.next_due[msg_id] = due
            earliest = min(earliest, due)
        self._earliest = earliest
        return out


class TelemetryBuilder:
    """Builds the telemetry messages of one vehicle (virtual time in s passed to each)."""

    def __init__(self, vehicle: Vehicle, flavor: Flavor, mission_ids: Callable[[], tuple[int, int, int]],
                 mission_total: Callable[[], int], link: LinkStats) -> None:
        self.vehicle = vehicle
        self.flavor = flavor
        self.mission_ids = mission_ids
        self.mission_total = mission_total
        self.link = link
        self._builders: dict[int, Callable[[float], Any]] = {
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
        }

    def can_build(self, msg_id: int) -> bool:
        return msg_id in self._builders

    def build(self, msg_id: int, t: float) -> Any:
        return self._builders[msg_id](t)

    def heartbeat(self, t: float) -> Any:
        v = self.vehicle
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if v.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if v.mode in (Mode.MISSION, Mode.RTL, Mode.LAND, Mode.TAKEOFF):
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        elif v.mode is Mode.HOLD:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        fraction = v.battery_fraction
        if fraction <= 0.0 and not v.landed:
            status = mavlink.MAV_STATE_EMERGENCY
        elif fraction <= v.spec.reserve and not v.landed:
            status = mavlink.MAV_STATE_CRITICAL
        elif v.armed:
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, self.flavor.autopilot, base, self.flavor.custom_mode(v.mode), status, 3)

    def global_position_int(self, t: float) -> Any:
        v = self.vehicle
        return mavlink.MAVLink_global_position_int_message(
            _ms(t), round(v.lat * 1e7), round(v.lon * 1e7), round(v.alt * 1000), round(v.rel_alt * 1000),
            _clamp16(v.vn * 100), _clamp16(v.ve * 100), _clamp16(v.vd * 100), round(v.heading_deg * 100) % 36000)

    def _current_ca(self) -> int:
        v = self.vehicle
        if not v.armed:
            return 0
        return round((IDLE_CURRENT_A if v.landed else HOVER_CURRENT_A) * 100)

    def sys_status(self, t: float) -> Any:
        v, link = self.vehicle, self.link
        total = link.received + link.lost
        drop = round(10_000 * link.lost / total) if total else 0
        return mavlink.MAVLink_sys_status_message(
            SENSORS, SENSORS, SENSORS, 250, round(v.voltage * 1000), self._current_ca(),
            round(100 * v.battery_fraction), min(drop, 10_000), min(link.bad, 65535), 0, 0, 0, 0, 0, 0, 0)

    def battery_status(self, t: float) -> Any:
        v = self.vehicle
        cell_mv = round(v.voltage / 4 * 1000)
        used_wh = v.spec.battery_wh - v.energy_wh
        fraction = v.battery_fraction
        if fraction <= 0.05:
            charge = mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
        elif fraction <= v.spec.reserve:
            charge = mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
        elif fraction <= v.spec.reserve + 0.1:
            charge = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
        else:
            charge = mavlink.MAV_BATTERY_CHARGE_STATE_OK
        airborne_w = v.spec.energy_per_hover_s * 3600.0
        time_left = round(v.energy_wh * 3600.0 / airborne_w) if airborne_w > 0 else 0
        return mavlink.MAVLink_battery_status_message(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767,
            [cell_mv] * 4 + [65535] * 6, self._current_ca(), round(used_wh / v.voltage * 1000),
            round(used_wh * 36), round(100 * fraction), time_left, charge, [0, 0, 0, 0], 0, 0)

    def extended_sys_state(self, t: float) -> Any:
        v = self.vehicle
        if v.landed:
            landed = mavlink.MAV_LANDED_STATE_ON_GROUND
        elif v.mode is Mode.TAKEOFF:
            landed = mavlink.MAV_LANDED_STATE_TAKEOFF
        elif v.mode is Mode.LAND:
            landed = mavlink.MAV_LANDED_STATE_LANDING
        else:
            landed = mavlink.MAV_LANDED_STATE_IN_AIR
        return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)

    def mission_current(self, t: float) -> Any:
        v = self.vehicle
        total = self.mission_total()
        mission, fence, rally = self.mission_ids()
        seq = min(v.current, max(0, total - 1)) if total else 0
        return MissionCurrent(seq, total if total else 65535, v.mission_state, 1 if v.mode is Mode.MISSION else 0,
                              mission, fence, rally)

    def gps_raw_int(self, t: float) -> Any:
        v = self.vehicle
        speed = math.hypot(v.vn, v.ve)
        cog = round(math.degrees(math.atan2(v.ve, v.vn)) % 360 * 100) if speed > 0.1 else 65535
        return mavlink.MAVLink_gps_raw_int_message(
            round(t * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX, round(v.lat * 1e7), round(v.lon * 1e7),
            round(v.alt * 1000), 80, 120, round(speed * 100), cog, 14, 0, 0, 0, 0, 0, 0)

    def home_position(self, t: float) -> Any:
        s = self.vehicle.spec
        return mavlink.MAVLink_home_position_message(
            round(s.home_lat * 1e7), round(s.home_lon * 1e7), round(s.home_alt * 1000), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, round(t * 1e6))

    def autopilot_version(self, t: float) -> Any:
        uid = 0x5157_0000_0000_0000 | self.vehicle.sysid
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, self.flavor.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)


def _ms(t: float) -> int:
    return round(t * 1000) & 0xFFFFFFFF


def _clamp16(value: float) -> int:
    return max(-32768, min(32767, round(value)))
