"""``swarm-alloc study`` on the command line: one-line errors, the task list, the seeds option."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_alloc.cli import main
from swarm_alloc.commands.study import parse_seeds
from swarm_alloc.errors import InputFileError

ROOT = Path(__file__).resolve().parents[2]
CI_STUDY = ROOT / "missions" / "studies" / "ci-small.toml"


def test_a_bad_study_file_is_one_line_naming_file_and_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(CI_STUDY.read_text().replace('"learning.mode" = "normal"', '"learning.mode" = "sometimes"'))
    assert main(["study", str(bad), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert f"{bad}: set.\"learning.mode\": expected a value mission demo accepts" in err
    assert "sometimes" in err
    assert not (tmp_path / "out").exists()  # nothing was started


def test_dry_run_lists_every_task_and_runs_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", str(CI_STUDY), "--out", str(tmp_path / "out"), "--dry-run", "--seeds", "4-5"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 * 2
    assert all(line.endswith("to run") for line in lines)
    assert {line.split("\t")[3] for line in lines} == {"seed 4", "seed 5"}
    assert not (tmp_path / "out").exists()


def test_seed_lists() -> None:
    assert parse_seeds("1-3,7") == [1, 2, 3, 7]
    assert parse_seeds("5") == [5]
    for bad in ("", "a", "3-1", "1,1", "-2"):
        with pytest.raises(InputFileError):
            parse_seeds(bad)
