"""sitl_mock: a simulated fleet of MAVLink vehicles (PX4 or ArduPilot flavor) that real ground stations accept.

Uses pymavlink directly; never imports ``link`` or ``swarm_alloc``. Entry points:

- ``python -m sitl_mock`` / ``swarm-alloc sim`` — the fleet as a process (:mod:`sitl_mock.cli`);
- :func:`start_fleet` — that process started from Python, with its ports (:mod:`sitl_mock.process`);
- :func:`start_in_process` — the fleet in a thread of this process (:mod:`sitl_mock.runner`);
- :class:`Scenario`, :func:`load_scenario`, :func:`write_scenario` — the scenario file (:mod:`sitl_mock.scenario`);
- :class:`Fleet` — the simulation without I/O, lockstep semantics in its docstring (:mod:`sitl_mock.fleet`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl_mock.errors import FleetStartError, ScenarioError, SitlMockError
    from sitl_mock.fleet import MAV_CMD_ADVANCE, Fleet, FleetOptions
    from sitl_mock.process import FleetProcess, start_fleet
    from sitl_mock.runner import RunConfig, RunningFleet, start_in_process
    from sitl_mock.scenario import (
        Blackout,
        Faults,
        LinkFaults,
        Scenario,
        SensorFailure,
        SensorSpec,
        VehicleDeath,
        VehicleSpec,
        WorkUnit,
        format_scenario,
        load_scenario,
        parse_scenario,
        scenario_from_options,
        write_scenario,
    )

#: public name → defining module (imported on first use, so ``import sitl_mock`` stays cheap for the CLI)
_HOMES = {
    **dict.fromkeys(("FleetStartError", "ScenarioError", "SitlMockError"), "sitl_mock.errors"),
    **dict.fromkeys(("MAV_CMD_ADVANCE", "Fleet", "FleetOptions"), "sitl_mock.fleet"),
    **dict.fromkeys(("FleetProcess", "start_fleet"), "sitl_mock.process"),
    **dict.fromkeys(("RunConfig", "RunningFleet", "start_in_process"), "sitl_mock.runner"),
    **dict.fromkeys(("Blackout", "Faults", "LinkFaults", "Scenario", "SensorFailure", "SensorSpec", "VehicleDeath",
                     "VehicleSpec", "WorkUnit", "format_scenario", "load_scenario", "parse_scenario",
                     "scenario_from_options", "write_scenario"), "sitl_mock.scenario"),
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'sitl_mock' has no attribute {name!r}")
    return getattr(importlib.import_module(home), name)


__all__ = [
    "MAV_CMD_ADVANCE",
    "Blackout",
    "Faults",
    "Fleet",
    "FleetOptions",
    "FleetProcess",
    "FleetStartError",
    "LinkFaults",
    "RunConfig",
    "RunningFleet",
    "Scenario",
    "ScenarioError",
    "SensorFailure",
    "SensorSpec",
    "SitlMockError",
    "VehicleDeath",
    "VehicleSpec",
    "WorkUnit",
    "format_scenario",
    "load_scenario",
    "parse_scenario",
    "scenario_from_options",
    "start_fleet",
    "start_in_process",
    "write_scenario",
]
