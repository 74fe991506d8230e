"""A vehicle's parameters and the MAVLink parameter protocol (PARAM_REQUEST_LIST / _READ, PARAM_SET → PARAM_VALUE).

A small set per flavor, all MAV_PARAM_TYPE_REAL32, some of them live (they change how the vehicle flies):

| PX4 | ArduPilot | meaning |
|---|---|---|
| MIS_TAKEOFF_ALT (m) | PILOT_TKOFF_ALT (cm) | default takeoff height above home (live) |
| MPC_XY_CRUISE (m/s) | WPNAV_SPEED (cm/s) | cruise speed (live) |
| NAV_ACC_RAD (m) | WPNAV_RADIUS (cm) | acceptance radius (live) |
| RTL_RETURN_ALT (m) | RTL_ALT (cm) | return altitude above home (live) |
| BAT1_CAPACITY (mAh) | BATT_CAPACITY (mAh) | battery capacity (read only: the scenario's Wh) |
| MAV_SYS_ID | SYSID_THISMAV | system id (read only) |

A PARAM_SET of an unknown or read-only name is answered with the current PARAM_VALUE (unknown: nothing), as
autopilots do.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.vehicle import Vehicle


@dataclass(frozen=True)
class _Param:
    name: str
    scale: float  # parameter value = model value × scale
    get: Callable[[Vehicle], float]
    set: Callable[[Vehicle, float], None] | None


def _set_takeoff(v: Vehicle, value: float) -> None:
    v.takeoff_height_m = max(0.5, value)


def _set_speed(v: Vehicle, value: float) -> None:
    v.speed = max(0.1, value)


def _set_radius(v: Vehicle, value: float) -> None:
    v.acceptance_radius_m = max(0.1, value)


def _set_rtl(v: Vehicle, value: float) -> None:
    v.rtl_height_m = max(1.0, value)


def _capacity_mah(v: Vehicle) -> float:
    return v.spec.battery_wh / 14.8 * 1000.0  # 4S nominal voltage


def _table(names: tuple[str, ...], centimetres: bool) -> tuple[_Param, ...]:
    unit = 100.0 if centimetres else 1.0
    takeoff, cruise, radius, rtl, capacity, sysid = names
    return (
        _Param(takeoff, unit, lambda v: v.takeoff_height_m, _set_takeoff),
        _Param(cruise, unit, lambda v: v.speed, _set_speed),
        _Param(radius, unit, lambda v: v.acceptance_radius_m, _set_radius),
        _Param(rtl, unit, lambda v: v.rtl_height_m, _set_rtl),
        _Param(capacity, 1.0, _capacity_mah, None),
        _Param(sysid, 1.0, lambda v: float(v.sysid), None),
    )


TABLES = {
    "px4": _table(("MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "NAV_ACC_RAD", "RTL_RETURN_ALT", "BAT1_CAPACITY",
                   "MAV_SYS_ID"), centimetres=False),
    "ardupilot": _table(("PILOT_TKOFF_ALT", "WPNAV_SPEED", "WPNAV_RADIUS", "RTL_ALT", "BATT_CAPACITY",
                         "SYSID_THISMAV"), centimetres=True),
}


class ParameterServer:
    """Answers the parameter protocol for one vehicle."""

    def __init__(self, vehicle: Vehicle, flavor: str) -> None:
        self.vehicle = vehicle
        self.params = TABLES[flavor]
        self.index = {p.name: i for i, p in enumerate(self.params)}

    def value(self, i: int) -> Any:
        param = self.params[i]
        return mavlink.MAVLink_param_value_message(
            param.name.encode(), float(param.get(self.vehicle) * param.scale), mavlink.MAV_PARAM_TYPE_REAL32,
            len(self.params), i)

    def handle(self, msg: Any) -> list[Any]:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return [self.value(i) for i in range(len(self.params))]
        if kind == "PARAM_REQUEST_READ":
            i = msg.param_index if msg.param_index >= 0 else self.index.get(msg.param_id, -1)
            return [self.value(i)] if 0 <= i < len(self.params) else []
        if kind == "PARAM_SET":
            i = self.index.get(msg.param_id, -1)
            if i < 0:
                return []
            param = self.params[i]
            if param.set is not None and math.isfinite(msg.param_value):
                param.set(self.vehicle, msg.param_value / param.scale)
            return [self.value(i)]
        return []
