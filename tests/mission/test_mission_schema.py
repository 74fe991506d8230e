"""The mission file's schema: each kind of mistake msgspec finds is one InputFileError naming the file, the dotted
field, what the schema expects there in words and what the file has."""

from __future__ import annotations

import pytest

from swarm_alloc.errors import InputFileError
from swarm_alloc.learning.estimators import ESTIMATORS
from swarm_alloc.mission import parse_mission, schema

MISSION = """
schema = "swarm-alloc/mission"
version = 1
name = "t"
[origin]
lat = 47.0
lon = 8.0
[timing]
duration_s = 600.0
[fleet.defaults]
battery_wh = 90.0
[[fleet.drones]]
sysid = 7
home = { east_m = 0.0, north_m = 0.0 }
[[fleet.drones]]
sysid = 8
home = { east_m = 10.0, north_m = 0.0 }
[[classes]]
name = "a"
area = { east_m = 300.0, north_m = 0.0, radius_m = 50.0 }
initial_units = 2
[[classes]]
name = "b"
area = { east_m = 0.0, north_m = 300.0, radius_m = 50.0 }
arrivals = [{ t_s = 10.0, units = 1 }]
[operator.truth]
rewards = { a = 12.0 }
[smoothing]
model = "level"
"""


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("duration_s = 600.0", 'duration_s = "long"', "timing.duration_s: expected a finite number, got 'long'"),
        ("duration_s = 600.0", "duration_s = inf", "timing.duration_s: expected a finite number, got inf"),
        ("duration_s = 600.0", "duration_s = 0.0", "timing.duration_s: expected a number > 0, got 0.0"),
        ("lat = 47.0", "lat = -91.0", "origin.lat: expected a number in [-90, 90], got -91.0"),
        ("duration_s = 600.0", "duration = 600.0",
         "timing.duration: expected a known key (one of decision_period_s, duration_s, speedup), got 'duration'"),
        ("sysid = 8\n", "", "fleet.drones[1].sysid: expected an integer in [1, 255] (required)"),
        ("sysid = 8\n", "sysid = 8.0\n", "fleet.drones[1].sysid: expected an integer, got 8.0"),
        ('model = "level"', 'model = "median"', 'smoothing.model: expected one of "level", "trend", "count", '
                                                "got 'median'"),
        ("rewards = { a = 12.0 }", 'rewards = { a = 12.0, b = "x" }',
         "operator.truth.rewards.b: expected a finite number, got 'x'"),
        ("units = 1 }", "units = -1 }", "classes[1].arrivals[0].units: expected an integer >= 0, got -1"),
        ("battery_wh = 90.0", "battery_wh = -90.0", "fleet.defaults.battery_wh: expected a number > 0, got -90.0"),
        ("[fleet.defaults]", "[fleet.defaults]\nsysid = 3",
         "fleet.defaults.sysid: expected a known key (one of speed_mps, climb_mps"),
        ('[[classes]]\nname = "a"', "[[classes]]\nname = 3", "classes[0].name: expected a string, got 3"),
        ("home = { east_m = 10.0, north_m = 0.0 }", "home = [10.0, 0.0]",
         "fleet.drones[1].home: expected a table, got [10.0, 0.0]"),
        ("[smoothing]", "[[smoothing]]", "smoothing: expected a table, got [{"),
    ],
)
def test_each_kind_of_mistake_is_one_line_naming_the_field_and_what_was_expected(old: str, new: str,
                                                                                message: str) -> None:
    assert old in MISSION
    with pytest.raises(InputFileError) as caught:
        parse_mission(MISSION.replace(old, new, 1), "m.toml")
    assert str(caught.value).startswith(f"m.toml: {message}"), str(caught.value)
    assert "\n" not in str(caught.value)


def test_the_error_carries_its_fields() -> None:
    with pytest.raises(InputFileError) as caught:
        parse_mission(MISSION.replace("lat = 47.0", "lat = 91.5", 1), "m.toml")
    error = caught.value
    assert (error.path, error.field, error.expected, error.got) == ("m.toml", "origin.lat", "a number in [-90, 90]",
                                                                    91.5)


def test_the_minimal_mission_is_valid_and_simulation_holds_operator_and_faults() -> None:
    mission = parse_mission(MISSION, "m.toml")
    assert mission.operator is mission.simulation.operator and mission.faults is mission.simulation.faults
    assert mission.operator.truth.rewards == {0: 12.0}
    assert [d.battery_wh for d in mission.drones] == [90.0, 90.0]


def test_the_schema_names_the_estimators_the_learning_layer_has() -> None:
    assert tuple(ESTIMATORS) == schema.ESTIMATOR_NAMES
