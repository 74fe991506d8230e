"""A mission that names no question kinds asks comparisons when its estimator can learn from them, and ratings
when it cannot (the seed's eq. 14): end to end through a short replay (sitl_mock subprocess, lockstep time)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm_alloc.mission import find_mission, load_mission
from swarm_alloc.station.questions import default_kinds
from swarm_alloc.station.replay import run_replay

pytestmark = pytest.mark.timeout(300)


def _mission(tmp: Path, estimator: str) -> Path:
    text = Path(find_mission("demo")).read_text()
    head, _, _ = text.partition("[learning]")
    path = tmp / f"demo-{estimator}.toml"
    path.write_text(head + f'[learning]\nestimator = "{estimator}"\nmode = "experiment"\nprior = "value-model"\n'
                    "candidates = 8\nexperiment_budget = 0.0\nquestions_per_hour = 3600\n")
    return path


def test_the_default_kinds_follow_what_the_estimator_can_learn_from() -> None:
    assert default_kinds("bayes", "experiment") == ("comparison",)
    assert default_kinds("seed", "experiment") == ("rating",)
    assert default_kinds("bayes", "normal") == default_kinds("seed", "normal") == ()


@pytest.mark.parametrize(("estimator", "kind"), [("bayes", "comparison"), ("seed", "rating")])
def test_a_mission_without_question_kinds_asks_the_default(tmp_path: Path, estimator: str, kind: str) -> None:
    mission = _mission(tmp_path, estimator)
    assert load_mission(mission).learning.questions is None
    run_replay(str(mission), seed=3, out_dir=tmp_path / "out", duration=240.0, progress=False)
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    kinds = [q["kind"] for c in report["cycles"] for q in c.get("questions", [])]
    assert kinds, "no question was asked"
    assert set(kinds) == {kind}
