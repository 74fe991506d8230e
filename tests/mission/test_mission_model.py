"""Mission files: the shipped missions load, every invalid example gives its own one-line error."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_alloc.errors import InputFileError
from swarm_alloc.mission import (
    GeoPoint,
    builtin_mission_names,
    find_mission,
    load_mission,
    parse_mission,
    work_units,
)

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
INVALID = sorted((MISSIONS / "invalid").glob("*.toml"))

MINIMAL = """
schema = "swarm-alloc/mission"
version = 1
name = "t"
[origin]
lat = 47.0
lon = 8.0
alt = 400.0
[fleet.defaults]
battery_wh = 90.0
[[fleet.drones]]
sysid = 7
home = { lat = 47.001, lon = 8.0 }
[[fleet.drones]]
sysid = 8
home = { east_m = 100.0, north_m = -50.0 }
battery_wh = 60.0
[[classes]]
name = "a"
area = { east_m = 500.0, north_m = 0.0, radius_m = 80.0 }
initial_units = 5
arrivals = [{ t_s = 100.0, units = 2 }]
units = [{ east_m = 10.0, north_m = 10.0, t_s = 50.0 }]
[[classes]]
name = "b"
area = { lat = 47.01, lon = 8.01, radius_m = 30.0 }
arrival_rate_per_min = 3.0
"""


def test_shipped_missions_load_with_their_documented_shape() -> None:
    shapes = {name: load_mission(find_mission(name)) for name in ("demo", "survey-10", "lossy-link", "drift")}
    assert (shapes["demo"].m, shapes["demo"].n) == (3, 5)
    assert (shapes["survey-10"].m, shapes["survey-10"].n) == (4, 10)
    lossy = shapes["lossy-link"].faults
    assert lossy.loss == pytest.approx(0.2)
    assert lossy.vehicle_lost and lossy.vehicle_lost[0].at_s < shapes["lossy-link"].timing.duration_s
    assert shapes["drift"].operator.drift
    for mission in shapes.values():
        assert 20 <= mission.timing.cycles <= 60
        assert len(work_units(mission)) > 50


def test_builtin_names_are_found_from_any_working_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert {"demo", "survey-10", "lossy-link", "drift"} <= set(builtin_mission_names())
    assert find_mission("demo").name == "demo.toml"
    with pytest.raises(InputFileError, match=r"nope: expected a mission file path or a built-in mission name \(.*demo"):
        find_mission("nope")


@pytest.mark.parametrize("path", INVALID, ids=[p.stem for p in INVALID])
def test_each_invalid_mission_gives_its_documented_error(path: Path) -> None:
    first_line = path.read_text(encoding="utf-8").splitlines()[0]
    assert first_line.startswith("# error: ")
    expected = first_line.removeprefix("# error: ")
    with pytest.raises(InputFileError) as info:
        load_mission(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert expected in message
    assert "\n" not in message


def test_there_are_invalid_examples_for_every_kind_of_mistake() -> None:
    assert len(INVALID) >= 12


def test_defaults_merge_and_positions_in_either_form() -> None:
    mission = parse_mission(MINIMAL, "m.toml")
    first, second = mission.drones
    assert first.battery_wh == 90.0 and second.battery_wh == 60.0
    assert first.home == GeoPoint(47.001, 8.0, 400.0)
    east, north = second.home.local_to(mission.origin)
    assert east == pytest.approx(100.0, abs=1e-6) and north == pytest.approx(-50.0, abs=1e-6)
    assert first.capabilities == (0, 1) and first.senses == (0, 1)
    assert mission.drone_index(8) == 1 and mission.class_index("b") == 1


def test_work_units_are_deterministic_inside_their_areas_and_timed() -> None:
    mission = parse_mission(MINIMAL, "m.toml")
    units = work_units(mission)
    assert units == work_units(mission)
    assert units != work_units(mission, seed=99)
    assert [u.uid for u in units] == list(range(len(units)))
    class_a = [u for u in units if u.class_index == 0]
    assert len(class_a) == 1 + 5 + 2
    assert sorted(u.appear_s for u in class_a) == [0.0] * 5 + [50.0, 100.0, 100.0]
    for u in units:
        area = mission.classes[u.class_index].area
        if u.uid != 0:  # the explicit unit may lie anywhere
            assert u.position.distance_to(area.center) <= area.radius_m + 1e-6
    class_b = [u for u in units if u.class_index == 1]
    # a Poisson stream of 3/min over 30 min: about 90 units, all within the mission
    assert 50 < len(class_b) < 140
    assert all(0 < u.appear_s < mission.timing.duration_s for u in class_b)


def test_position_in_both_forms_is_refused() -> None:
    text = MINIMAL.replace('home = { lat = 47.001, lon = 8.0 }', 'home = { lat = 47.001, lon = 8.0, east_m = 3.0 }')
    with pytest.raises(InputFileError, match=r"fleet\.drones\[0\]\.home: expected either lat/lon or east_m/north_m"):
        parse_mission(text, "m.toml")


def test_unreadable_file_names_the_path(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match=r"missing\.toml: expected an existing mission file"):
        load_mission(tmp_path / "missing.toml")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputFileError, match=r"binary\.toml: expected a readable UTF-8 text file"):
        load_mission(binary)


def test_explicit_truth_matrix_and_model_terms_are_exclusive() -> None:
    text = MINIMAL + "[operator.truth]\nmatrix = [[1.0, 2.0], [3.0, 4.0]]\nperturbation_sigma = 1.0\n"
    with pytest.raises(InputFileError, match=r"operator\.truth\.matrix: expected either an explicit matrix"):
        parse_mission(text, "m.toml")
    ok = parse_mission(MINIMAL + "[operator.truth]\nmatrix = [[1.0, 2.0], [3.0, 4.0]]\n", "m.toml")
    assert ok.operator.truth.matrix == ((1.0, 2.0), (3.0, 4.0))


def test_truth_cells_refer_to_declared_classes_and_drones() -> None:
    text = MINIMAL + '[operator.truth]\ncells = [{ class = "a", drone = 3, delta = 1.0 }]\n'
    with pytest.raises(InputFileError, match=r"operator\.truth\.cells\[0\]\.drone: expected a system id of the fleet"):
        parse_mission(text, "m.toml")
    good = parse_mission(MINIMAL + '[operator.truth]\ncells = [{ class = "b", drone = 8, delta = 1.5 }]\n', "m.toml")
    assert good.operator.truth.cells == {(1, 1): 1.5}
