"""The mission: what a mission file says, read once and checked (pure core: no sockets, no asyncio).

    model             the flyable mission (fleet, classes, timing, sensing, learning) and its work units
    simulation        what only a simulated run uses: the simulated operator, the faults
    geodesy           the one geodesy of swarm_alloc (one Earth radius; local east/north ↔ lat/lon; distances)
    schema            the mission file's schema as msgspec Structs (types, bounds, defaults)
    decode            TOML → a schema, every problem one InputFileError (mission and study files)
    parser            mission files read and cross-checked; built-in missions found by name
    export            the drones' missions as QGC WPL 110 and QGroundControl ``.plan`` files

Everybody imports these names from ``swarm_alloc.mission``. Imports nothing of the rest of ``swarm_alloc`` but
``errors`` (the estimator names a file may give are the schema's own; a test keeps them equal to the registry).
"""

from swarm_alloc.mission.export import to_qgc_plan, to_qgc_wpl, write_mission_files
from swarm_alloc.mission.geodesy import EARTH_RADIUS_M, GeoPoint, haversine_m, local_m, offset_deg
from swarm_alloc.mission.model import (
    Area,
    Arrival,
    Drone,
    LearningSpec,
    Mission,
    MissionItem,
    Sensing,
    SituationSpec,
    SmoothingSpec,
    TaskClass,
    Timing,
    UnitSpec,
    ValueModelSpec,
    WorkUnit,
    work_units,
)
from swarm_alloc.mission.parser import (
    builtin_mission_names,
    builtin_missions_dir,
    find_mission,
    load_mission,
    parse_mission,
)
from swarm_alloc.mission.simulation import (
    Blackout,
    DriftSpec,
    Faults,
    OperatorSpec,
    SensorFailure,
    SimulationSpec,
    TruthSpec,
    VehicleLost,
)

__all__ = [
    "EARTH_RADIUS_M",
    "Area",
    "Arrival",
    "Blackout",
    "DriftSpec",
    "Drone",
    "Faults",
    "GeoPoint",
    "LearningSpec",
    "Mission",
    "MissionItem",
    "OperatorSpec",
    "Sensing",
    "SensorFailure",
    "SimulationSpec",
    "SituationSpec",
    "SmoothingSpec",
    "TaskClass",
    "Timing",
    "TruthSpec",
    "UnitSpec",
    "ValueModelSpec",
    "VehicleLost",
    "WorkUnit",
    "builtin_mission_names",
    "builtin_missions_dir",
    "find_mission",
    "haversine_m",
    "load_mission",
    "local_m",
    "offset_deg",
    "parse_mission",
    "to_qgc_plan",
    "to_qgc_wpl",
    "work_units",
    "write_mission_files",
]
