"""Mission file → sitl_mock scenario: what the fleet flies is what the mission file says."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sitl_mock.scenario import load_scenario
from swarm_alloc.errors import InputFileError
from swarm_alloc.mission import find_mission, load_mission, parse_mission, work_units
from swarm_alloc.station.scenario_export import mission_scenario, scenario_text, write_scenario


@pytest.mark.parametrize("name", ["demo", "survey-10", "lossy-link", "drift"])
def test_every_shipped_mission_exports_a_scenario_sitl_mock_reads_back_equal(name: str, tmp_path: Path) -> None:
    mission = load_mission(find_mission(name))
    path = write_scenario(mission, tmp_path / "scenario.toml", seed=5)
    assert load_scenario(str(path)) == mission_scenario(mission, seed=5)


def test_vehicles_units_and_sensors_carry_over_with_their_units_converted() -> None:
    mission = load_mission(find_mission("demo"))
    scenario = mission_scenario(mission)
    assert scenario.classes == mission.m and scenario.seed == mission.seed and scenario.flavor == "px4"
    for drone, vehicle in zip(mission.drones, scenario.vehicles, strict=True):
        assert vehicle.sysid == drone.sysid
        home = (drone.home.lat, drone.home.lon, drone.home.alt)
        assert (vehicle.home_lat, vehicle.home_lon, vehicle.home_alt) == home
        assert vehicle.energy_per_m == pytest.approx(drone.wh_per_km / 1000)
        assert vehicle.energy_per_hover_s == pytest.approx(drone.hover_w / 3600)
        assert vehicle.reserve == pytest.approx(drone.reserve_pct / 100)
        assert vehicle.speed == drone.speed_mps and vehicle.sensing == drone.senses
    units = work_units(mission)
    assert len(scenario.units) == len(units)
    for ours, theirs in zip(units, scenario.units, strict=True):  # scenario unit k is uid k
        assert (theirs.task_class, theirs.lat, theirs.lon) == (ours.class_index, ours.position.lat, ours.position.lon)
        assert (theirs.appear_s, theirs.hold_s, theirs.radius_m) == (ours.appear_s, ours.hold_s, ours.acceptance_m)
    assert scenario.sensors.noise_sigma == mission.sensing.noise_sigma
    assert scenario.sensors.rate_hz == pytest.approx(1 / mission.sensing.period_s)
    assert mission_scenario(mission, seed=99).units != scenario.units


def test_faults_map_to_both_directions_and_scheduled_failures() -> None:
    mission = load_mission(find_mission("lossy-link"))
    faults = mission_scenario(mission).faults
    assert faults.uplink == faults.downlink
    assert faults.uplink.loss == pytest.approx(0.2) and faults.uplink.dup == pytest.approx(0.05)
    assert [(d.sysid, d.at_s) for d in faults.deaths] == [(3, 900.0)]
    assert [(b.start_s, b.end_s, b.sysids) for b in faults.blackouts] == [(1300.0, 1330.0, (1, 2))]
    assert [(s.sysid, s.task_class, math.isinf(s.until_s)) for s in faults.sensor_failures] == [(4, 1, True)]


def test_a_fleet_of_mixed_flavors_is_refused_naming_the_drone() -> None:
    text = (find_mission("demo")).read_text(encoding="utf-8").replace(
        'name = "echo"\n', 'name = "echo"\nflavor = "ardupilot"\n'
    )
    mission = parse_mission(text, "mixed.toml")
    with pytest.raises(InputFileError, match=r"mixed\.toml: fleet\.drones\[4\]\.flavor: expected \"px4\""):
        scenario_text(mission)
