"""Study files: the grid expands into tasks, overrides reach the mission, and every mistake is one clear error."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from swarm_alloc.errors import InputFileError
from swarm_alloc.mission import parse_mission
from swarm_alloc.study import load_study, parse_study
from swarm_alloc.study.overrides import OverrideError, apply_overrides, split_path

ROOT = Path(__file__).resolve().parents[2]
STUDIES = sorted((ROOT / "missions" / "studies").glob("*.toml"))

HEAD = 'schema = "swarm-alloc/study"\nversion = 1\nname = "t"\nmissions = ["demo"]\nseeds = [1, 2]\n'


def study(text: str) -> object:
    return parse_study(HEAD + text, "s.toml", base=ROOT)


def test_grid_is_the_product_of_its_axes_crossed_with_missions_and_seeds() -> None:
    s = parse_study(HEAD.replace('["demo"]', '["demo", "drift"]') + """
[grid]
"learning.estimator" = ["seed", "bayes"]
learning.mode = ["normal", "experiment"]
error = [{ label = "0", "operator.type_i" = 0.0, "operator.type_ii" = 0.0 },
         { label = "0.1", "operator.type_i" = 0.1, "operator.type_ii" = 0.1 }]
""", "s.toml", base=ROOT)
    assert len(s.configurations) == 8
    assert len(s.tasks) == 2 * 8 * 2
    assert s.axes == ("learning.estimator", "learning.mode", "error")
    assert len({t.task_id for t in s.tasks}) == len(s.tasks)
    labels = [c.label for c in s.configurations]
    assert "estimator=bayes mode=experiment error=0.1" in labels
    task = next(t for t in s.tasks if t.config == "estimator=bayes mode=experiment error=0.1" and t.mission == "drift")
    mission = parse_mission(task.mission_text)
    assert (mission.learning.estimator, mission.learning.mode) == ("bayes", "experiment")
    assert (mission.operator.type_i, mission.operator.type_ii) == (0.1, 0.1)
    assert mission.name == "drift"
    assert task.params == {"learning.estimator": "bayes", "learning.mode": "experiment", "error": "0.1"}


def test_set_variants_and_indexed_fields_reach_the_mission() -> None:
    s = study("""
duration_s = 120
[set]
"faults.loss" = 0.05
"fleet.drones[1].battery_wh" = 321.0
[[variants]]
name = "thin"
set = { "learning.estimator" = "bayes", "learning.options.particles" = 300 }
[[variants]]
name = "seed"
set = { "learning.estimator" = "seed" }
""")
    assert [c.label for c in s.configurations] == ["thin", "seed"]
    thin = parse_mission(s.tasks[0].mission_text)
    assert thin.faults.loss == 0.05
    assert thin.drones[1].battery_wh == 321.0
    assert dict(thin.learning.options) == {"particles": 300}
    assert all(t.duration_s == 120.0 for t in s.tasks)


def test_task_keys_are_stable_and_change_with_what_changes_the_result() -> None:
    grid = '[grid]\n"learning.estimator" = ["seed", "bayes"]\n'
    first, again = study(grid), study(grid)
    assert [t.key for t in first.tasks] == [t.key for t in again.tasks]
    other_seeds = parse_study(HEAD + grid, "s.toml", base=ROOT, seeds=[2, 3])
    shared = {t.key for t in first.tasks} & {t.key for t in other_seeds.tasks}
    assert len(shared) == 2  # seed 2 of both configurations: the same replays, found again when resuming
    shorter = parse_study(HEAD + grid, "s.toml", base=ROOT, duration_s=60)
    assert not {t.key for t in first.tasks} & {t.key for t in shorter.tasks}


@pytest.mark.parametrize(
    ("text", "field", "expected"),
    [
        ('[grid]\n"learning.estimatr" = ["seed"]\n', 'grid."learning.estimatr"[0]', "a known key"),
        ('[grid]\n"learning.estimator" = ["nope"]\n', 'grid."learning.estimator"[0]', "one of"),
        ('[grid]\n"operator.type_i" = [0.1, 1.5]\n', 'grid."operator.type_i"[1]', "in [0, 1]"),
        ('[set]\n"faults.loss" = "lots"\n', 'set."faults.loss"', "a finite number"),
        ('[set]\n"fleet.drones[9].speed_mps" = 3.0\n', 'set."fleet.drones[9].speed_mps"', "index [9]"),
        ('[grid]\n"learning.estimator" = []\n', 'grid."learning.estimator"', "non-empty array"),
        ('[grid]\n"learning.mode" = ["normal", "normal"]\n', 'grid."learning.mode"', "distinct"),
        ('[[variants]]\nname = "x"\nset = { "learning.estimator" = "bayes", "learning.options.bogus" = 1 }\n',
         "variants[0].set", "estimator options"),
        ("retries = -1\n", "retries", "[0, 10]"),
        ("wat = 1\n", "wat", "a known key"),
    ],
)
def test_a_mistake_is_one_error_naming_the_study_field(text: str, field: str, expected: str) -> None:
    with pytest.raises(InputFileError) as caught:
        study(text)
    assert caught.value.path == "s.toml"
    assert caught.value.field.startswith(field), str(caught.value)
    assert expected in str(caught.value)


@pytest.mark.parametrize(
    ("head", "field"),
    [
        (HEAD.replace('schema = "swarm-alloc/study"', 'schema = "swarm-alloc/mission"'), "schema"),
        (HEAD.replace("version = 1", "version = 2"), "version"),
        (HEAD.replace('["demo"]', '["no-such-mission"]'), "missions[0]"),
        (HEAD.replace('["demo"]', '["demo", "demo"]'), "missions[1]"),
        (HEAD.replace("[1, 2]", "[1, 1]"), "seeds"),
        (HEAD.replace("[1, 2]", '{ first = 3 }'), "seeds.count"),
        (HEAD.replace("[1, 2]", "[]"), "seeds"),
        (HEAD.replace('["demo"]', '[""]'), "missions[0]"),
        (HEAD.replace('name = "t"\n', ""), "name"),
    ],
)
def test_header_mistakes_name_their_field(head: str, field: str) -> None:
    with pytest.raises(InputFileError) as caught:
        parse_study(head, "s.toml", base=ROOT)
    assert caught.value.field == field, str(caught.value)


def test_not_toml_and_missing_file() -> None:
    with pytest.raises(InputFileError, match="valid TOML"):
        parse_study("schema = [", "s.toml")
    with pytest.raises(InputFileError, match="an existing study file"):
        load_study(ROOT / "missions" / "studies" / "nope.toml")


def test_seeds_as_a_range_and_missions_relative_to_the_study(tmp_path: Path) -> None:
    (tmp_path / "mine.toml").write_text((ROOT / "missions" / "demo.toml").read_text().replace('"demo"', '"mine"', 1))
    path = tmp_path / "s.toml"
    path.write_text(HEAD.replace('["demo"]', '["mine.toml"]').replace("[1, 2]", "{ first = 5, count = 3 }"))
    s = load_study(path)
    assert s.seeds == (5, 6, 7)
    assert [m.name for m in s.missions] == ["mine"]


def test_overrides_create_tables_and_refuse_bad_paths() -> None:
    data = {"fleet": {"drones": [{"sysid": 1}]}}
    out = apply_overrides(data, {"learning.options.particles": 5, "fleet.drones[0].sysid": 7})
    assert out == {"fleet": {"drones": [{"sysid": 7}]}, "learning": {"options": {"particles": 5}}}
    assert data == {"fleet": {"drones": [{"sysid": 1}]}}  # the input is left alone
    assert split_path("a.b[2].c") == ["a", "b", 2, "c"]
    for bad in ("a..b", "a.b[x]", ""):
        with pytest.raises(OverrideError):
            split_path(bad)
    with pytest.raises(OverrideError):
        apply_overrides(data, {"fleet.drones.sysid": 2})


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_shipped_studies_load(path: Path) -> None:
    s = load_study(path)
    assert s.tasks
    assert tomllib.loads(path.read_text())["name"] == s.name


def test_timeout_is_read_and_does_not_change_what_a_task_is() -> None:
    plain = study("")
    timed = study("timeout_s = 600\n")
    assert timed.timeout_s == 600.0 and all(t.timeout_s == 600.0 for t in timed.tasks)
    assert [t.key for t in plain.tasks] == [t.key for t in timed.tasks]  # finished results stay valid
    with pytest.raises(InputFileError, match="timeout_s"):
        study("timeout_s = 0\n")


def test_a_learner_that_cannot_hold_a_missions_whole_decision_is_refused_before_any_task(tmp_path: Path) -> None:
    from swarm_alloc.bench.station import widened_mission_text
    from swarm_alloc.mission import find_mission

    # 4 classes × 50 drones: the whole decision learns 4 × 50 = 200 values, at gaussian's limit; × 51 is past it
    for drones, refused in ((50, False), (51, True)):
        mission = tmp_path / f"survey-{drones}.toml"
        mission.write_text(widened_mission_text(find_mission("survey-10").read_text(), drones))
        text = HEAD.replace('["demo"]', f'["{mission}"]')
        if refused:
            with pytest.raises(InputFileError, match="gaussian"):
                parse_study(text, "s.toml", base=tmp_path)
        else:
            parse_study(text, "s.toml", base=tmp_path)
