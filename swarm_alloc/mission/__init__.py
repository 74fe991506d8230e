"""The mission: what a mission file says, read once and checked (pure core: no sockets, no asyncio).

    model             the flyable mission (fleet, classes, sites, timing, learning) and its work units
    scenario_export   the simulated fleet's scenario file written from a mission (truth, faults)

Imports nothing of the rest of ``swarm_alloc`` but ``errors``.
"""

from swarm_alloc.mission.model import (
    Drone,
    GeoPoint,
    Mission,
    TaskClass,
    TruthSpec,
    ValueModelSpec,
    WorkUnit,
    builtin_mission_names,
    find_mission,
    load_mission,
    parse_mission,
    work_units,
)

__all__ = [
    "Drone",
    "GeoPoint",
    "Mission",
    "TaskClass",
    "TruthSpec",
    "ValueModelSpec",
    "WorkUnit",
    "builtin_mission_names",
    "find_mission",
    "load_mission",
    "parse_mission",
    "work_units",
]
