"""The simulated vehicle: a multicopter as a pure ``step(dt)`` — no I/O, no clock, no randomness.

State: position (lat/lon deg, alt m AMSL), velocity (north/east/down m/s) toward the current target,
flight mode, arming, battery (Wh; remaining %, voltage of a 4S pack), the mission being flown.
The ground is flat at the home altitude. Modes:

- STANDBY — on the ground (or holding, if commanded while airborne);
- TAKEOFF — climb vertically to the takeoff altitude, then HOLD;
- MISSION — fly the mission items in order (see :meth:`Vehicle.step`), then HOLD (or stay landed);
- HOLD — hover where the mode was entered;
- RTL — climb to at least ``rtl_height_m`` (15 m) above home, fly home, land, disarm;
- LAND — descend where it is, disarm on touchdown.

Mission items: a navigation item is *reached* when the vehicle is within the acceptance radius horizontally
(param2 of a waypoint if > 0, else the vehicle's ``acceptance_radius_m``) and within ``ALT_TOLERANCE_M``
vertically; a waypoint then holds param1 s, a loiter-time item param1 s, a delay item param1 s. Every item —
navigation or not — produces one :class:`ItemReached` when it is reached or executed. A vehicle on the ground
that flies toward a target climbs vertically to ``MIN_CRUISE_ALT_M`` first (an implicit takeoff, as PX4 does in a
mission).
At ``reserve`` of its capacity an airborne vehicle switches to RTL; at zero energy it lands where it is.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.geo import local_m, offset
from sitl_mock.mission_items import RELATIVE_FRAMES, MissionItem
from sitl_mock.scenario import VehicleSpec

#: RTL climbs to at least this height above home, m
RTL_ALT_M = 15.0
#: default takeoff height above home, m (PX4's MIS_TAKEOFF_ALT)
TAKEOFF_ALT_M = 2.5
#: a vehicle leaving the ground climbs this high before it moves horizontally, m
MIN_CRUISE_ALT_M = 2.0
#: vertical tolerance for reaching a target, m
ALT_TOLERANCE_M = 0.5
#: landing descent speed, m/s
LAND_SPEED = 1.0
#: 4S LiPo: full and empty voltage, V
VOLT_FULL = 16.8
VOLT_EMPTY = 13.2


class Mode(enum.Enum):
    STANDBY = "standby"
    TAKEOFF = "takeoff"
    MISSION = "mission"
    HOLD = "hold"
    RTL = "rtl"
    LAND = "land"


@dataclass(frozen=True)
class ItemReached:
    """Mission item ``seq`` was reached (navigation) or executed (other items)."""

    seq: int


@dataclass(frozen=True)
class StatusText:
    """Something to tell the operator; severity is a MAV_SEVERITY."""

    severity: int
    text: str


@dataclass(frozen=True)
class MissionChanged:
    """The current item or the mission state changed (send MISSION_CURRENT now)."""


Event = ItemReached | StatusText | MissionChanged


class Vehicle:
    """One multicopter. Commands return a MAV_RESULT; :meth:`step` advances ``dt`` virtual seconds."""

    def __init__(self, spec: VehicleSpec, first_item: int = 0) -> None:
        """``first_item`` is the seq a mission starts at (0; 1 for ArduPilot, whose item 0 is home)."""
        self.spec = spec
        self.sysid = spec.sysid
        self.first_item = first_item
        self.lat, self.lon, self.alt = spec.home_lat, spec.home_lon, spec.home_alt
        self.vn = self.ve = self.vd = 0.0
        self.heading_deg = 0.0
        self.armed = False
        self.landed = True
        self.dead = False
        self.mode = Mode.STANDBY
        self.energy_wh = spec.battery_wh
        self.speed = spec.speed
        self.acceptance_radius_m = spec.acceptance_radius_m
        self.takeoff_height_m = TAKEOFF_ALT_M
        self.rtl_height_m = RTL_ALT_M
        self.distance_m = 0.0
        self.airborne_s = 0.0
        self.mission: tuple[MissionItem, ...] = ()
        self.current = first_item
        self.mission_started = False
        self.mission_complete = False
        self._hold_left: float | None = None
        self._hold_point: tuple[float, float, float] = (self.lat, self.lon, self.alt)
        self._takeoff_alt = self.alt + TAKEOFF_ALT_M
        self._jumps_done: dict[int, int] = {}
        self._reserve_warned = False
        self._pending: list[Event] = []

    # ------------------------------------------------------------------------------------------------ state

    @property
    def rel_alt(self) -> float:
        """Height above home, m."""
        return self.alt - self.spec.home_alt

    @property
    def battery_fraction(self) -> float:
        """Remaining energy as a fraction of capacity, 0..1."""
        return max(0.0, self.energy_wh / self.spec.battery_wh)

    @property
    def voltage(self) -> float:
        """Pack voltage, V (linear between empty and full)."""
        return VOLT_EMPTY + (VOLT_FULL - VOLT_EMPTY) * self.battery_fraction

    @property
    def mission_state(self) -> int:
        """MISSION_STATE of the stored mission."""
        if not self.mission or len(self.mission) <= self.first_item:
            return int(mavlink.MISSION_STATE_NO_MISSION)
        if self.mission_complete:
            return int(mavlink.MISSION_STATE_COMPLETE)
        if not self.mission_started:
            return int(mavlink.MISSION_STATE_NOT_STARTED)
        if self.mode is Mode.MISSION:
            return int(mavlink.MISSION_STATE_ACTIVE)
        return int(mavlink.MISSION_STATE_PAUSED)

    # ------------------------------------------------------------------------------------------------ commands

    def arm(self) -> int:
        if self.dead:
            return int(mavlink.MAV_RESULT_FAILED)
        if self.armed:
            return int(mavlink.MAV_RESULT_ACCEPTED)
        if self.battery_fraction <= self.spec.reserve:
            return int(mavlink.MAV_RESULT_DENIED)
        self.armed = True
        return int(mavlink.MAV_RESULT_ACCEPTED)

    def disarm(self, force: bool = False) -> int:
        if not self.landed and not force:
            return int(mavlink.MAV_RESULT_DENIED)
        if not self.landed:  # forced in the air: it drops
            self.alt = self.spec.home_alt
            self._touch_down()
        self.armed = False
        return int(mavlink.MAV_RESULT_ACCEPTED)

    def takeoff(self, alt_amsl: float | None) -> int:
        """Take off to ``alt_amsl`` (None: the default height above home)."""
        if self.dead or not self.armed:
            return int(mavlink.MAV_RESULT_DENIED)
        minimum = self.spec.home_alt + self.takeoff_height_m
        target = minimum if alt_amsl is None else alt_amsl
        if target < minimum:  # as PX4 does: a takeoff below the minimum height goes to the minimum
            self._pending.append(StatusText(mavlink.MAV_SEVERITY_WARNING,
                                            f"Takeoff altitude below home+{self.takeoff_height_m:g} m: using it"))
            target = minimum
        self._takeoff_alt = max(target, self.alt) if not self.landed else target
        self.mode = Mode.TAKEOFF
        return int(mavlink.MAV_RESULT_ACCEPTED)

    def goto(self, lat: float | None, lon: float | None, alt_amsl: float | None) -> int:
        """MAV_CMD_DO_REPOSITION: fly to the point and hold there (None: keep that coordinate)."""
        if self.dead or not self.armed:
            return int(mavlink.MAV_RESULT_DENIED)
        target_alt = self.alt if alt_amsl is None else max(alt_amsl, self.spec.home_alt + MIN_CRUISE_ALT_M)
        self._hold_point = (self.lat if lat is None else lat, self.lon if lon is None else lon, target_alt)
        if self.mode is Mode.MISSION:
            self._pending.append(MissionChanged())
        self.mode = Mode.HOLD
        return int(mavlink.MAV_RESULT_ACCEPTED)

    def set_mode(self, mode: Mode) -> int:
        if self.dead:
            return int(mavlink.MAV_RESULT_FAILED)
        if mode is Mode.TAKEOFF:
            return self.takeoff(None)
        if mode is Mode.STANDBY and not self.landed:
            mode = Mode.HOLD
        if mode is Mode.HOLD:
            self._hold_point = (self.lat, self.lon, self.alt)
        if mode is Mode.MISSION:
            if self.mission_state == mavlink.MISSION_STATE_NO_MISSION:
                return int(mavlink.MAV_RESULT_DENIED)
            if self.mission_complete:  # PX4 restarts a completed mission
                self.restart_mission()
            self.mission_started = True
        changed = (mode is Mode.MISSION) != (self.mode is Mode.MISSION)
        self.mode = mode
        if changed:
            self._pending.append(MissionChanged())
        return int(mavlink.MAV_RESULT_ACCEPTED)

    def start_mission(self, first: int | None = None) -> int:
        """MAV_CMD_MISSION_START: fly the mission from ``first`` (None: from the current item)."""
        if self.dead or not self.armed:
            return int(mavlink.MAV_RESULT_DENIED)
        if first is not None:
            if not self.first_item <= first < len(self.mission):
                return int(mavlink.MAV_RESULT_DENIED)
            self.current, self.mission_complete = first, False
            self._hold_left = None
        return self.set_mode(Mode.MISSION)

    def set_current(self, seq: int, reset: bool = False) -> bool:
        """Make ``seq`` the current item (``reset``: also clear jump counters and completion). False if invalid."""
        if not self.first_item <= seq < len(self.mission):
            return False
        self.current, self._hold_left = seq, None
        self.mission_complete = False
        if reset:
            self._jumps_done.clear()
            self.mission_started = self.mode is Mode.MISSION
        self._pending.append(MissionChanged())
        return True

    def restart_mission(self) -> None:
        self.current, self._hold_left, self.mission_complete = self.first_item, None, False
        self._jumps_done.clear()

    def load_mission(self, items: Sequence[MissionItem]) -> None:
        """Replace the mission (fully uploaded and accepted); it starts again from its first item."""
        self.mission = tuple(items)
        self.restart_mission()
        self.mission_started = self.mode is Mode.MISSION and bool(self.mission)
        if self.mode is Mode.MISSION and len(self.mission) <= self.first_item:
            self.set_mode(Mode.HOLD)
        self._pending.append(MissionChanged())

    def kill(self) -> None:
        """The vehicle dies: it stops where it is, disarmed, and answers nothing."""
        self.dead = True
        self.armed = False
        self.vn = self.ve = self.vd = 0.0

    # ------------------------------------------------------------------------------------------------ physics

    def drain_events(self) -> list[Event]:
        """The events since the last call (commands also produce some)."""
        events, self._pending = self._pending, []
        return events

    def step(self, dt: float) -> list[Event]:
        """Advance ``dt`` virtual seconds; the events that happened since the last drain."""
        if self.dead:
            return self.drain_events()
        if self.armed:
            self._battery_checks()
            target = self._target(dt)
            if target is not None:
                self._move_toward(target, dt)
            else:
                self.vn = self.ve = self.vd = 0.0
        else:
            self.vn = self.ve = self.vd = 0.0
        return self.drain_events()

    def _battery_checks(self) -> None:
        if self.landed:
            return
        fraction = self.battery_fraction
        if fraction <= 0.0 and self.mode is not Mode.LAND:
            self.mode = Mode.LAND
            self._pending.append(StatusText(mavlink.MAV_SEVERITY_EMERGENCY, "Battery empty: landing"))
        elif fraction <= self.spec.reserve and self.mode not in (Mode.RTL, Mode.LAND) and not self._reserve_warned:
            self._reserve_warned = True
            self.mode = Mode.RTL
            self._pending.append(StatusText(mavlink.MAV_SEVERITY_CRITICAL, "Battery reserve reached: returning"))

    def _target(self, dt: float) -> tuple[float, float, float] | None:
        """Where to fly this step (lat, lon, alt AMSL), advancing mode/mission logic; None: stay put."""
        mode = self.mode
        home_alt = self.spec.home_alt
        if mode is Mode.STANDBY:
            return None
        if mode is Mode.TAKEOFF:
            if self.alt >= self._takeoff_alt - ALT_TOLERANCE_M:
                self._hold_point = (self.lat, self.lon, self._takeoff_alt)
                self.mode = Mode.HOLD
                return self._hold_point
            return (self.lat, self.lon, self._takeoff_alt)
        if mode is Mode.HOLD:  # on the ground with a hold point above it (DO_REPOSITION): it takes off
            return self._hold_point
        if mode is Mode.LAND:
            return (self.lat, self.lon, home_alt - 1.0)
        if mode is Mode.RTL:
            return self._rtl_target()
        return self._mission_target(dt)

    def _rtl_target(self) -> tuple[float, float, float] | None:
        home_lat, home_lon, home_alt = self.spec.home_lat, self.spec.home_lon, self.spec.home_alt
        north, east = local_m(self.lat, self.lon, home_lat, home_lon)
        if self.landed:
            return None
        if math.hypot(north, east) > self.acceptance_radius_m:
            return (home_lat, home_lon, max(self.alt, home_alt + self.rtl_height_m))
        return (home_lat, home_lon, home_alt - 1.0)

    def _mission_target(self, dt: float) -> tuple[float, float, float] | None:
        for _ in range(len(self.mission) + 1):  # non-navigation items are executed within the same step
            if self.mission_complete or self.current >= len(self.mission):
                self._finish_mission()
                return None if self.landed else self._hold_point
            item = self.mission[self.current]
            result = self._run_item(item, dt)
            if result is not None:
                return result
        return None

    def _finish_mission(self) -> None:
        if not self.mission_complete:
            self.mission_complete = True
            self._pending.append(MissionChanged())
            self._pending.append(StatusText(mavlink.MAV_SEVERITY_INFO, "Mission finished"))
        self._hold_point = (self.lat, self.lon, self.alt)
        self.mode = Mode.HOLD

    def _advance(self, item: MissionItem) -> None:
        self._pending.append(ItemReached(item.seq))
        self.current += 1
        self._hold_left = None
        if self.current >= len(self.mission):
            self._finish_mission()
        else:
            self._pending.append(MissionChanged())

    def _item_point(self, item: MissionItem) -> tuple[float, float, float]:
        if item.has_position:
            lat, lon = item.lat, item.lon
        else:
            lat, lon = self.lat, self.lon
        alt = item.z + self.spec.home_alt if item.frame in RELATIVE_FRAMES else item.z
        return lat, lon, alt

    def _run_item(self, item: MissionItem, dt: float) -> tuple[float, float, float] | None:
        """Fly or execute ``item``: the target, or None when it was finished within this step."""
        cmd = item.command
        if cmd == mavlink.MAV_CMD_DO_JUMP:
            target, repeat = int(item.param1), int(item.param2)
            done = self._jumps_done.get(item.seq, 0)
            if (repeat < 0 or done < repeat) and self.first_item <= target < len(self.mission):
                self._jumps_done[item.seq] = done + 1
                self._pending.append(ItemReached(item.seq))
                self.current, self._hold_left = target, None
                self._pending.append(MissionChanged())
            else:
                self._advance(item)
            return None
        if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            if item.param2 > 0:
                self.speed = float(item.param2)
            self._advance(item)
            return None
        if cmd in (mavlink.MAV_CMD_NAV_DELAY, mavlink.MAV_CMD_CONDITION_DELAY):
            return self._hold_then_advance(item, max(0.0, item.param1), dt, (self.lat, self.lon, self.alt))
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if self.landed:
                self._advance(item)
                return None
            return self._rtl_target()
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            lat, lon, _ = self._item_point(item)
            if self.landed:
                self._advance(item)
                return None
            north, east = local_m(self.lat, self.lon, lat, lon)
            if math.hypot(north, east) > self.acceptance_radius_m:
                return (lat, lon, self.alt)
            return (lat, lon, self.spec.home_alt - 1.0)
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            _, _, alt = self._item_point(item)
            if self.alt >= alt - ALT_TOLERANCE_M:
                self._hold_point = (self.lat, self.lon, alt)
                self._advance(item)
                return None
            return (self.lat, self.lon, alt)
        if cmd not in (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_TIME,
                       mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TURNS):
            self._advance(item)  # other DO_ commands: executed at once
            return None
        point = self._item_point(item)
        if self._hold_left is None:
            radius = item.param2 if cmd == mavlink.MAV_CMD_NAV_WAYPOINT and item.param2 > 0 else \
                self.acceptance_radius_m
            north, east = local_m(self.lat, self.lon, point[0], point[1])
            if math.hypot(north, east) > radius or abs(self.alt - point[2]) > ALT_TOLERANCE_M:
                return point
            self._pending.append(ItemReached(item.seq))
            if cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
                self._hold_left = math.inf
            elif cmd == mavlink.MAV_CMD_NAV_LOITER_TURNS:
                self._hold_left = 10.0 * max(0.0, item.param1)  # ≈10 s per turn
            else:
                self._hold_left = max(0.0, item.param1)
        self._hold_left -= dt
        if self._hold_left > 0:
            return point
        self.current += 1  # ItemReached was sent on arrival
        self._hold_left = None
        if self.current >= len(self.mission):
            self._finish_mission()
        else:
            self._pending.append(MissionChanged())
        return None

    def _hold_then_advance(self, item: MissionItem, seconds: float, dt: float,
                           where: tuple[float, float, float]) -> tuple[float, float, float] | None:
        if self._hold_left is None:
            self._hold_left = seconds
            self._hold_point = where
        self._hold_left -= dt
        if self._hold_left > 0:
            return self._hold_point
        self._advance(item)
        return None

    def _move_toward(self, target: tuple[float, float, float], dt: float) -> None:
        lat, lon, alt = target
        north, east = local_m(self.lat, self.lon, lat, lon)
        horizontal = math.hypot(north, east)
        down = alt - self.alt
        if self.landed and down <= 0:
            self.vn = self.ve = self.vd = 0.0
            return
        climb_first = self.rel_alt < MIN_CRUISE_ALT_M - 1e-9 and horizontal > self.acceptance_radius_m
        if climb_first:
            down = max(down, self.spec.home_alt + MIN_CRUISE_ALT_M - self.alt)
        # horizontal: at most speed·dt, never past the target; not until the vehicle is off the ground
        step_h = 0.0 if climb_first else min(horizontal, self.speed * dt)
        vmax = LAND_SPEED if down < 0 and self.mode in (Mode.LAND, Mode.RTL) else self.spec.climb_rate
        step_v = math.copysign(min(abs(down), vmax * dt), down)
        if horizontal > 1e-9 and step_h > 0:
            dn, de = north / horizontal * step_h, east / horizontal * step_h
            self.heading_deg = math.degrees(math.atan2(de, dn)) % 360.0
        else:
            dn = de = 0.0
        self.lat, self.lon = offset(self.lat, self.lon, dn, de)
        self.alt += step_v
        self.vn, self.ve, self.vd = dn / dt, de / dt, -step_v / dt
        moved = math.sqrt(dn * dn + de * de + step_v * step_v)
        self.distance_m += moved
        if self.alt <= self.spec.home_alt:
            self.alt = self.spec.home_alt
            if not self.landed:
                self._touch_down()
        else:
            if self.landed:
                self.landed = False
                self._reserve_warned = False
        if not self.landed:
            self.airborne_s += dt
            self.energy_wh -= self.spec.energy_per_m * moved + self.spec.energy_per_hover_s * dt
            self.energy_wh = max(0.0, self.energy_wh)

    def _touch_down(self) -> None:
        self.landed = True
        self.vn = self.ve = self.vd = 0.0
        disarm = self.mode in (Mode.LAND, Mode.RTL, Mode.MISSION)
        if self.mode is Mode.MISSION and self.current < len(self.mission) and self.mission[self.current].command in (
                mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            self._advance(self.mission[self.current])
        if disarm:
            self.armed = False  # auto-disarm on touchdown
            self._pending.append(StatusText(mavlink.MAV_SEVERITY_INFO, "Landed: disarmed"))
