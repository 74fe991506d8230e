"""A study's tasks are submitted longest first (mission time × drones, by the mission parser's own reading), ties
in the study's order."""

from __future__ import annotations

from pathlib import Path

from swarm_alloc.mission import parse_mission
from swarm_alloc.study import parse_study
from swarm_alloc.study.runner import expected_cost, longest_first

ROOT = Path(__file__).resolve().parents[2]
TEXT = 'schema = "swarm-alloc/study"\nversion = 1\nname = "order"\nmissions = ["demo", "survey-10"]\nseeds = [1, 2]\n'


def test_the_expected_cost_is_the_missions_drone_seconds() -> None:
    study = parse_study(TEXT, "order.toml", base=ROOT)
    for task in study.tasks:
        mission = parse_mission(task.mission_text, "m.toml")
        assert expected_cost(task) == mission.timing.duration_s * mission.n
    short = parse_study(TEXT + "duration_s = 60.0\n", "order.toml", base=ROOT)
    assert {expected_cost(t) for t in short.tasks} == {
        60.0 * parse_mission(t.mission_text, "m.toml").n for t in short.tasks
    }


def test_tasks_are_submitted_longest_first_and_ties_keep_the_study_order() -> None:
    study = parse_study(TEXT, "order.toml", base=ROOT)
    ordered = longest_first(list(study.tasks))
    costs = [expected_cost(t) for t in ordered]
    assert costs == sorted(costs, reverse=True) and len(set(costs)) == 2  # the two missions differ
    assert sorted(ordered, key=lambda t: t.task_id) == sorted(study.tasks, key=lambda t: t.task_id)
    for cost in set(costs):
        same = [t for t in ordered if expected_cost(t) == cost]
        assert same == [t for t in study.tasks if expected_cost(t) == cost]  # the study's order among equals
    assert [t.mission for t in ordered[:2]] != [t.mission for t in study.tasks[:2]]  # the order did change
