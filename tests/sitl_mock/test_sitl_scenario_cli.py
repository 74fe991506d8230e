"""The scenario file format, the command line (bad input → one clear line, exit 2) and the subprocess launcher."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import sitl_mock
from sitl_mock.errors import ScenarioError
from sitl_mock.process import start_fleet
from sitl_mock.scenario import (
    Blackout,
    Faults,
    LinkFaults,
    SensorFailure,
    VehicleDeath,
    format_scenario,
    load_scenario,
    parse_scenario,
    scenario_from_options,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "missions" / "scenarios" / "three_classes.toml"
MINIMAL = """
[[vehicles]]
sysid = 3
home = { lat = 47.0, lon = 8.0, alt = 400.0 }
"""


def test_example_scenario_loads_and_round_trips_through_the_writer() -> None:
    scenario = load_scenario(str(EXAMPLE))
    assert scenario.classes == 3 and [v.sysid for v in scenario.vehicles] == [1, 2, 3, 4]
    assert scenario.vehicles[1].sensing == (0, 1) and scenario.vehicles[0].sensing is None
    assert scenario.sensing_of(scenario.vehicles[0]) == (0, 1, 2)
    assert scenario.vehicles[2].speed == 12.0 and scenario.vehicles[0].speed == 8.0
    assert scenario.faults.deaths[0].sysid == 4 and scenario.faults.sensor_failures[0].until_s == math.inf
    assert parse_scenario(tomllib.loads(format_scenario(scenario))) == scenario


def test_the_writer_writes_what_a_toml_reader_reads_back_equal_with_every_fault_and_option() -> None:
    faults = Faults(uplink=LinkFaults(loss=0.1, delay_ms=20.0), blackouts=(Blackout(1.0, math.inf, (2,)),),
                    deaths=(VehicleDeath(1, 5.0),),
                    sensor_failures=(SensorFailure(2, 1.0, None), SensorFailure(1, 2.0, 1, until_s=9.0)))
    scenario = scenario_from_options(sysids=[1, 2], demand=[2, 1], seed=3, flavor="ardupilot", faults=faults)
    text = format_scenario(scenario)
    assert text.startswith("# sitl_mock scenario")
    assert parse_scenario(tomllib.loads(text)) == scenario


def test_defaults_fill_a_minimal_scenario() -> None:
    scenario = parse_scenario(tomllib.loads(MINIMAL))
    (vehicle,) = scenario.vehicles
    assert (vehicle.sysid, vehicle.home_alt, vehicle.battery_wh, vehicle.reserve) == (3, 400.0, 80.0, 0.2)
    assert scenario.classes == 1 and scenario.dt == 0.05 and scenario.flavor == "px4"


@pytest.mark.parametrize(("text", "field", "expected"), [
    (MINIMAL + "speed = -1\n", "vehicles[0].speed", "a number in (0.0"),
    (MINIMAL + "batery_wh = 5\n", "vehicles[0].batery_wh", "one of the keys"),
    ("[[vehicles]]\nsysid = 1\n", "vehicles[0].home", "(required)"),
    (MINIMAL + "[[vehicles]]\nsysid = 3\nhome = { lat = 1.0, lon = 1.0 }\n", "vehicles[1].sysid", "not used"),
    (MINIMAL + "[[units]]\nclass = 0\nlat = 47.0\n", "units[0].lon", "(required)"),
    ("[scenario]\nclasses = 2\n" + MINIMAL + "[[units]]\nclass = 2\nlat = 1.0\nlon = 1.0\n", "units[0].class",
     "[0, 1]"),
    (MINIMAL + "[faults.uplink]\nloss = 1.5\n", "faults.uplink.loss", "[0.0, 1.0]"),
    (MINIMAL + "[[faults.deaths]]\nsysid = 9\nat_s = 1.0\n", "faults.deaths[0].sysid", "sysid of a vehicle"),
    ("[scenario]\nflavor = \"apm\"\n" + MINIMAL, "scenario.flavor", "px4, ardupilot"),
    ("", "vehicles", "at least one"),
    (MINIMAL + "[[faults.sensor_failures]]\nsysid = 3\nbogus = 1\n", "faults.sensor_failures[0].bogus",
     "one of the keys sysid, at_s, class, until_s"),
    ("[[vehicles]]\nsysid = 1\nhome = { lat = 1.0 }\n", "vehicles[0].home.lon",
     "a number in [-180.0, 180.0] (required)"),
    (MINIMAL + "[[faults.blackouts]]\nstart_s = 5.0\nend_s = 4.0\n", "faults.blackouts[0].end_s", "[5.0, inf]"),
    (MINIMAL + "sensing = [1]\n", "vehicles[0].sensing[0]", "a task class index in [0, 0]"),
])
def test_bad_fields_raise_one_error_naming_the_field(text: str, field: str, expected: str) -> None:
    with pytest.raises(ScenarioError) as error:
        parse_scenario(tomllib.loads(text), "x.toml")
    assert error.value.field == field and expected in error.value.expected
    assert str(error.value).startswith(f"x.toml: {field}: expected")


def test_per_direction_fault_options_override_the_shared_ones() -> None:
    import argparse

    from sitl_mock.cli import add_arguments, build

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    scenario, _, _ = build(parser.parse_args(["--loss", "0.1", "--downlink", "loss=0.3,delay_ms=20"]))
    assert (scenario.faults.uplink.loss, scenario.faults.downlink.loss) == (0.1, 0.3)
    assert (scenario.faults.uplink.delay_ms, scenario.faults.downlink.delay_ms) == (0.0, 20.0)
    with pytest.raises(ScenarioError, match="--uplink"):
        build(parser.parse_args(["--uplink", "lost=0.1"]))


def test_random_units_are_seeded() -> None:
    a = scenario_from_options(sysids=[1, 2], demand=[3, 2], seed=4)
    assert scenario_from_options(sysids=[1, 2], demand=[3, 2], seed=4) == a
    assert scenario_from_options(sysids=[1, 2], demand=[3, 2], seed=5) != a
    assert [u.task_class for u in a.units] == [0, 0, 0, 1, 1] and a.classes == 2


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "swarm_alloc", "sim", *args], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize(("args", "needle"), [
    (["--scenario", "MISSING.toml"], "MISSING.toml: expected an existing TOML file"),
    (["--loss", "1.5"], "<options>: --loss: expected a probability in [0, 1]"),
    (["--kill", "7@3"], "<options>: --kill: expected the sysid of a vehicle of the fleet"),
    (["--gcs", "localhost"], "<options>: --gcs: expected HOST:PORT"),
    (["--sign-key", "abcd"], "<options>: --sign-key: expected 64 hexadecimal digits"),
])
def test_bad_input_is_one_line_on_stderr_and_exit_status_2(args: list[str], needle: str) -> None:
    result = run_cli(*args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and lines[0].startswith("swarm-alloc: error: ")


def test_bad_scenario_file_names_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(MINIMAL + "reserve = 2.0\n")
    result = run_cli("--scenario", str(path))
    assert result.returncode == 2
    assert f"{path}: vehicles[0].reserve: expected a number in [0.0, 0.95], got 2.0" in result.stderr


def test_launcher_reports_ports_stops_on_sigterm_with_status_0_and_the_summary_is_written(tmp_path: Path) -> None:
    summary_path = tmp_path / "summary.json"
    with start_fleet(["--drones", "3", "--listen", "127.0.0.1:0", "--speedup", "20", "--demand", "2,1",
                      "--summary", str(summary_path), "--status-s", "0.2"]) as fleet:
        assert fleet.sysids == [1, 2, 3] and len(set(fleet.ports.values())) == 3
        assert fleet.running()
        import time

        time.sleep(0.8)
    assert fleet.returncode == 0
    summary = json.loads(summary_path.read_text())
    assert summary["truth"][0] == {"t": 0.0, "demand": [2, 1]} and summary["virtual_time_s"] > 5
    assert [v["sysid"] for v in summary["vehicles"]] == [1, 2, 3]
    assert fleet.status_lines and fleet.events[-1]["event"] == "stopped"


def test_launcher_raises_with_the_error_when_the_fleet_cannot_start() -> None:
    with pytest.raises(sitl_mock.FleetStartError) as error:
        start_fleet(["--drones", "0"])
    assert "--drones" in str(error.value) and "exit status 2" in str(error.value)


def test_public_api() -> None:
    assert set(sitl_mock.__all__) >= {"start_fleet", "FleetProcess", "start_in_process", "RunningFleet",
                                      "Scenario", "load_scenario", "write_scenario", "ScenarioError"}
    for name in sitl_mock.__all__:
        assert getattr(sitl_mock, name) is not None
