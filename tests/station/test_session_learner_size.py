"""A mission whose learner cannot hold its size, or does not take its options, is refused in one line naming the
file and the field, before the store records a session."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_alloc.bench.station import widened_mission_text
from swarm_alloc.errors import InputFileError
from swarm_alloc.mission import find_mission
from swarm_alloc.station.session import open_session, resolve_mission
from swarm_alloc.station.store import Store


def test_a_learner_too_small_for_the_fleet_names_the_file_and_the_field(tmp_path: Path) -> None:
    text = widened_mission_text(find_mission("survey-10").read_text(), 60)  # survey-10 learns with gaussian
    path = tmp_path / "survey-60.toml"
    path.write_text(text)
    mission = resolve_mission(str(path))
    with Store.open(tmp_path / "station.db") as store:
        with pytest.raises(InputFileError, match=r"learning\.estimator") as raised:
            open_session(store, mission, seed=1, resume=False, config={})
        assert str(path) in str(raised.value) and "bayes" in str(raised.value)
        assert store.latest_session() is None
    bayes = tmp_path / "survey-60-bayes.toml"
    bayes.write_text(text.replace('estimator = "gaussian"', 'estimator = "bayes"'))
    with Store.open(tmp_path / "other.db") as store:
        assert open_session(store, resolve_mission(str(bayes)), seed=1, resume=False, config={}).estimator.name


def test_options_the_learner_does_not_take_name_learning_options(tmp_path: Path) -> None:
    path = tmp_path / "demo-bogus.toml"
    text = find_mission("demo").read_text()
    path.write_text(text.replace("candidates = 20", "candidates = 20\noptions = { bogus = 1 }"))
    with Store.open(tmp_path / "station.db") as store:
        with pytest.raises(InputFileError, match=r"learning\.options: .*bogus") as raised:
            open_session(store, resolve_mission(str(path)), seed=1, resume=False, config={})
        assert str(path) in str(raised.value)
        assert store.latest_session() is None
