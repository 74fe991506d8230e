"""What differs between a PX4 and an ArduPilot (ArduCopter) vehicle as a ground station sees it.

Heartbeat autopilot type and custom modes (PX4: ``main << 16 | sub << 24``; ArduCopter: the mode number),
the first mission item a mission flies (ArduPilot's item 0 is home), the software version it reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.vehicle import Mode

# PX4 main modes and AUTO sub-modes (px4_custom_mode.h)
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_SUB_READY, PX4_SUB_TAKEOFF, PX4_SUB_LOITER, PX4_SUB_MISSION, PX4_SUB_RTL, PX4_SUB_LAND = 1, 2, 3, 4, 5, 6

# ArduCopter mode numbers
AC_STABILIZE, AC_ALT_HOLD, AC_AUTO, AC_GUIDED, AC_LOITER, AC_RTL, AC_LAND, AC_POSHOLD, AC_BRAKE = \
    0, 2, 3, 4, 5, 6, 9, 16, 17


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class Flavor:
    """One autopilot flavor: identity, mode numbering, mission conventions."""

    name: str
    autopilot: int
    mode_to_custom: dict[Mode, int]
    custom_to_mode: dict[int, Mode]
    first_item: int
    flight_sw_version: int

    def custom_mode(self, mode: Mode) -> int:
        return self.mode_to_custom[mode]

    def mode_from_command(self, param2: float, param3: float) -> Mode | None:
        """The mode asked by MAV_CMD_DO_SET_MODE (param2 custom mode / PX4 main mode, param3 PX4 sub mode)."""
        if not (math.isfinite(param2) and math.isfinite(param3)):
            return None
        custom = _px4(int(param2), int(param3)) if self.name == "px4" else int(param2)
        return self.mode_from_custom(custom)

    def mode_from_custom(self, custom: int) -> Mode | None:
        if self.name == "px4":
            main = (custom >> 16) & 0xFF
            sub = (custom >> 24) & 0xFF
            if main != PX4_MAIN_AUTO:
                return Mode.HOLD if main == PX4_MAIN_POSCTL else None
            return self.custom_to_mode.get(_px4(main, sub))
        return self.custom_to_mode.get(custom)


PX4 = Flavor(
    name="px4",
    autopilot=mavlink.MAV_AUTOPILOT_PX4,
    mode_to_custom={
        Mode.STANDBY: _px4(PX4_MAIN_AUTO, PX4_SUB_READY),
        Mode.TAKEOFF: _px4(PX4_MAIN_AUTO, PX4_SUB_TAKEOFF),
        Mode.MISSION: _px4(PX4_MAIN_AUTO, PX4_SUB_MISSION),
        Mode.HOLD: _px4(PX4_MAIN_AUTO, PX4_SUB_LOITER),
        Mode.RTL: _px4(PX4_MAIN_AUTO, PX4_SUB_RTL),
        Mode.LAND: _px4(PX4_MAIN_AUTO, PX4_SUB_LAND),
    },
    custom_to_mode={
        _px4(PX4_MAIN_AUTO, PX4_SUB_READY): Mode.STANDBY,
        _px4(PX4_MAIN_AUTO, PX4_SUB_TAKEOFF): Mode.TAKEOFF,
        _px4(PX4_MAIN_AUTO, PX4_SUB_MISSION): Mode.MISSION,
        _px4(PX4_MAIN_AUTO, PX4_SUB_LOITER): Mode.HOLD,
        _px4(PX4_MAIN_AUTO, PX4_SUB_RTL): Mode.RTL,
        _px4(PX4_MAIN_AUTO, PX4_SUB_LAND): Mode.LAND,
    },
    first_item=0,
    flight_sw_version=(1 << 24) | (15 << 16) | (0 << 8) | 255,  # 1.15.0 release
)

ARDUPILOT = Flavor(
    name="ardupilot",
    autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    mode_to_custom={
        Mode.STANDBY: AC_STABILIZE,
        Mode.TAKEOFF: AC_GUIDED,
        Mode.MISSION: AC_AUTO,
        Mode.HOLD: AC_LOITER,
        Mode.RTL: AC_RTL,
        Mode.LAND: AC_LAND,
    },
    custom_to_mode={
        AC_STABILIZE: Mode.STANDBY, AC_ALT_HOLD: Mode.HOLD, AC_AUTO: Mode.MISSION, AC_GUIDED: Mode.HOLD,
        AC_LOITER: Mode.HOLD, AC_RTL: Mode.RTL, AC_LAND: Mode.LAND, AC_POSHOLD: Mode.HOLD, AC_BRAKE: Mode.HOLD,
    },
    first_item=1,
    flight_sw_version=(4 << 24) | (6 << 16) | (0 << 8) | 255,  # 4.6.0 official
)

FLAVORS = {"px4": PX4, "ardupilot": ARDUPILOT}
