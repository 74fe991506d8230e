"""Mission file → the ``sitl_mock`` scenario that flies it (the fleet side of a replay).

The scenario format belongs to ``sitl_mock`` (documented in :mod:`sitl_mock.scenario`); this module builds its
:class:`~sitl_mock.scenario.Scenario` from a :class:`~swarm_alloc.mission.Mission` and writes it with
``sitl_mock``'s own writer, so the two can never disagree on syntax. It is the station's (the application layer):
the mission package, part of the core, never imports ``sitl_mock``. The mapping:

===============================================  ===============================================================
mission file                                     scenario
===============================================  ===============================================================
``seed`` (or the replay's seed)                  ``[scenario] seed``; the work units are placed with it too
classes                                          ``[scenario] classes`` = m
``fleet.drones[*].flavor`` (all the same)        ``[scenario] flavor`` (sitl_mock flies one flavor per fleet)
sysid, home, ``speed_mps``, ``climb_mps``        ``sysid``, ``home``, ``speed``, ``climb_rate``
``battery_wh``, ``wh_per_km``, ``hover_w``       ``battery_wh``, ``energy_per_m`` = wh_per_km/1000,
                                                 ``energy_per_hover_s`` = hover_w/3600
``reserve_pct``, ``senses``                      ``reserve`` = reserve_pct/100, ``sensing``
each class's smallest ``acceptance_m``           the vehicles' ``acceptance_radius_m``
:func:`~swarm_alloc.mission.work_units`          ``[[units]]`` in uid order (scenario unit k is uid k): class,
                                                 position, ``appear_s``, ``hold_s``, ``radius_m`` = acceptance
``[sensing]`` noise, dropout, period             ``[sensors]`` noise_sigma, dropout, rate_hz = 1/period_s
``[faults]`` loss, duplicate, reorder, delay     ``[faults.uplink]`` and ``[faults.downlink]`` alike
``faults.vehicle_lost``                          ``[[faults.deaths]]``
``faults.blackouts`` (start, duration)           ``[[faults.blackouts]]`` (start, end)
``faults.sensor_failures`` (classes)             ``[[faults.sensor_failures]]``, one per class (or all)
===============================================  ===============================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from sitl_mock.scenario import (
    Blackout,
    Faults,
    LinkFaults,
    Scenario,
    SensorFailure,
    SensorSpec,
    VehicleDeath,
    VehicleSpec,
    format_scenario,
)
from sitl_mock.scenario import WorkUnit as ScenarioUnit
from swarm_alloc.errors import InputFileError
from swarm_alloc.mission import Mission, WorkUnit, work_units

#: the physics step of exported scenarios, virtual s (sitl_mock steps by exactly this)
DEFAULT_DT = 0.1


def fleet_flavor(mission: Mission) -> str:
    """The one autopilot flavor of the mission's fleet; InputFileError naming the first drone that differs."""
    first = mission.drones[0].flavor
    for j, drone in enumerate(mission.drones):
        if drone.flavor != first:
            raise InputFileError(
                mission.path,
                f"fleet.drones[{j}].flavor",
                f'"{first}" like fleet.drones[0] (a simulated fleet flies one autopilot flavor)',
                drone.flavor,
            )
    return first


def mission_scenario(
    mission: Mission,
    *,
    seed: int | None = None,
    dt: float = DEFAULT_DT,
    units: Sequence[WorkUnit] | None = None,
) -> Scenario:
    """The ``sitl_mock`` scenario of ``mission`` for ``seed`` (default: the mission's); ``units`` default to
    :func:`work_units` of that seed."""
    chosen = mission.seed if seed is None else seed
    placed = work_units(mission, chosen) if units is None else tuple(units)
    acceptance = min(c.acceptance_m for c in mission.classes)
    vehicles = tuple(
        VehicleSpec(
            sysid=d.sysid,
            home_lat=d.home.lat,
            home_lon=d.home.lon,
            home_alt=d.home.alt,
            speed=d.speed_mps,
            climb_rate=d.climb_mps,
            battery_wh=d.battery_wh,
            energy_per_m=d.wh_per_km / 1000.0,
            energy_per_hover_s=d.hover_w / 3600.0,
            reserve=d.reserve_pct / 100.0,
            sensing=tuple(d.senses),
            acceptance_radius_m=acceptance,
        )
        for d in mission.drones
    )
    scenario_units = tuple(
        ScenarioUnit(
            task_class=u.class_index,
            lat=u.position.lat,
            lon=u.position.lon,
            appear_s=u.appear_s,
            hold_s=u.hold_s,
            radius_m=u.acceptance_m,
        )
        for u in placed
    )
    f = mission.simulation.faults
    link = LinkFaults(loss=f.loss, dup=f.duplicate, reorder=f.reorder, delay_ms=f.delay_ms)
    failures: list[SensorFailure] = []
    for failure in f.sensor_failures:
        classes: Sequence[int | None] = failure.classes or (None,)
        failures += [SensorFailure(sysid=failure.sysid, at_s=failure.at_s, task_class=k) for k in classes]
    faults = Faults(
        uplink=link,
        downlink=link,
        blackouts=tuple(Blackout(b.start_s, b.start_s + b.duration_s, b.sysids) for b in f.blackouts),
        deaths=tuple(VehicleDeath(v.sysid, v.at_s) for v in f.vehicle_lost),
        sensor_failures=tuple(failures),
    )
    return Scenario(
        vehicles=vehicles,
        units=scenario_units,
        classes=mission.m,
        dt=dt,
        seed=chosen,
        flavor=fleet_flavor(mission),
        sensors=SensorSpec(
            noise_sigma=mission.sensing.noise_sigma,
            dropout=mission.sensing.dropout,
            rate_hz=1.0 / mission.sensing.period_s,
        ),
        faults=faults,
    )


def scenario_text(mission: Mission, *, seed: int | None = None, dt: float = DEFAULT_DT) -> str:
    """The scenario of ``mission`` as ``sitl_mock`` TOML text."""
    return format_scenario(mission_scenario(mission, seed=seed, dt=dt))


def write_scenario(mission: Mission, path: str | Path, *, seed: int | None = None, dt: float = DEFAULT_DT) -> Path:
    """Write the scenario of ``mission`` to ``path``; returns the path."""
    target = Path(path)
    target.write_text(scenario_text(mission, seed=seed, dt=dt), encoding="utf-8")
    return target
