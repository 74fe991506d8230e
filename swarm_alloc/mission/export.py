"""The drones' missions as files: QGC WPL 110 (``.waypoints``) and QGroundControl ``.plan`` (JSON).

Each drone's mission (:class:`~swarm_alloc.planning.routes.DroneMission`, planned by
:func:`~swarm_alloc.planning.routes.plan_missions`) is written as ``<prefix>drone-<sysid>.waypoints`` and
``.plan``, which QGroundControl, MAVProxy and pymavlink's ``mavwp`` open. Items are
:class:`~swarm_alloc.mission.model.MissionItem`; coordinates are written in degrees with the float variant of
the INT frames. Home: line 0 of a WPL file is always home (a PX4 mission, which has no home item, gets one
prepended); in a ``.plan`` home is not an item but ``plannedHomePosition`` (an ArduPilot mission's seq 0 is left
out). NaN parameters (yaw: keep heading) are ``nan`` in WPL and null in ``.plan``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol

from swarm_alloc.mission.geodesy import GeoPoint
from swarm_alloc.mission.model import (
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    Mission,
    MissionItem,
)

#: INT frames → the float frames files and legacy messages use
FLOAT_FRAME = {MAV_FRAME_GLOBAL_INT: MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: MAV_FRAME_GLOBAL_RELATIVE_ALT}
#: QGroundControl's MAV_AUTOPILOT numbers in ``.plan`` files, and MAV_TYPE_QUADROTOR
QGC_FIRMWARE = {"px4": 12, "ardupilot": 3}
MAV_TYPE_QUADROTOR = 2


class DroneItems(Protocol):
    """What the files need of one drone's mission (``planning.routes.DroneMission`` has it)."""

    @property
    def sysid(self) -> int: ...

    @property
    def flavor(self) -> str: ...

    @property
    def home(self) -> GeoPoint: ...

    @property
    def items(self) -> Sequence[MissionItem]: ...


class PlanItems(Protocol):
    """What the files need of a plan: every drone's mission (``planning.routes.MissionPlan`` has it)."""

    @property
    def missions(self) -> Sequence[DroneItems]: ...


def _number(value: float) -> str:
    return "nan" if math.isnan(value) else f"{value:.8g}"


def _home_item(home: GeoPoint) -> MissionItem:
    return MissionItem(seq=0, frame=MAV_FRAME_GLOBAL, command=MAV_CMD_NAV_WAYPOINT, current=1, autocontinue=1,
                       param1=0.0, param2=0.0, param3=0.0, param4=0.0, x=round(home.lat * 1e7),
                       y=round(home.lon * 1e7), z=home.alt)


def to_qgc_wpl(mission: DroneItems) -> str:
    """The mission as a QGC WPL 110 text file (tab-separated; the format QGroundControl, MAVProxy and
    pymavlink's ``mavwp`` read). Line 0 is always home, as those tools expect: a PX4 mission, which has no
    home item, gets one prepended. Coordinates are written in degrees with the float variant of INT frames."""
    items = list(mission.items)
    if mission.flavor != "ardupilot":
        items = [_home_item(mission.home), *(replace(item, seq=item.seq + 1, current=0) for item in items)]
    lines = ["QGC WPL 110"]
    for item in items:
        frame = FLOAT_FRAME.get(item.frame, item.frame)
        fields = [
            str(item.seq),
            str(1 if item.seq == 0 else 0),
            str(frame),
            str(item.command),
            *(_number(p) for p in (item.param1, item.param2, item.param3, item.param4)),
            f"{item.x / 1e7:.7f}",
            f"{item.y / 1e7:.7f}",
            f"{item.z:.6f}",
            str(item.autocontinue),
        ]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def to_qgc_plan(mission: DroneItems, *, cruise_speed: float | None = None) -> dict[str, Any]:
    """The mission as a QGroundControl ``.plan`` document (JSON-ready dict, format version 1, mission
    version 2). The home item is not an item there but ``plannedHomePosition``; NaN parameters are null."""
    items = [item for item in mission.items if not (mission.flavor == "ardupilot" and item.seq == 0)]
    plan_items = []
    for k, item in enumerate(items):
        frame = FLOAT_FRAME.get(item.frame, item.frame)
        positional = item.command != MAV_CMD_NAV_RETURN_TO_LAUNCH
        params = [item.param1, item.param2, item.param3, item.param4,
                  item.x / 1e7 if positional else 0.0, item.y / 1e7 if positional else 0.0, item.z]
        entry: dict[str, Any] = {
            "autoContinue": bool(item.autocontinue),
            "command": item.command,
            "doJumpId": k + 1,
            "frame": frame,
            "params": [None if math.isnan(p) else p for p in params],
            "type": "SimpleItem",
        }
        if positional:
            entry.update({"AMSLAltAboveTerrain": None, "Altitude": item.z, "AltitudeMode": 1})
        plan_items.append(entry)
    speed = cruise_speed if cruise_speed is not None else 10.0
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "swarm-alloc",
        "mission": {
            "cruiseSpeed": speed,
            "firmwareType": QGC_FIRMWARE.get(mission.flavor, 0),
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": speed,
            "items": plan_items,
            "plannedHomePosition": [mission.home.lat, mission.home.lon, mission.home.alt],
            "vehicleType": MAV_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_mission_files(mission: Mission, plan: PlanItems, folder: str | Path, *, prefix: str = "") -> list[Path]:
    """Write each drone's mission as ``<prefix>drone-<sysid>.waypoints`` (QGC WPL 110) and ``.plan`` into
    ``folder`` (created if needed); return the paths written."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    speeds = {d.sysid: d.speed_mps for d in mission.drones}
    written = []
    for drone_mission in plan.missions:
        stem = f"{prefix}drone-{drone_mission.sysid}"
        wpl = out / f"{stem}.waypoints"
        wpl.write_text(to_qgc_wpl(drone_mission), encoding="utf-8")
        qgc = out / f"{stem}.plan"
        document = to_qgc_plan(drone_mission, cruise_speed=speeds.get(drone_mission.sysid))
        qgc.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
        written += [wpl, qgc]
    return written
