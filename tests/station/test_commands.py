"""Each command's errors: one line naming the file, the field and what was expected, exit status 2."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from swarm_alloc import cli

ROOT = Path(__file__).resolve().parents[2]
INVALID = sorted((ROOT / "missions" / "invalid").glob("*.toml"))


def _expected(path: Path) -> str:
    first = path.read_text(encoding="utf-8", errors="replace").splitlines()[0]
    match = re.match(r"#\s*error:\s*(.+)", first)
    assert match, f"{path.name} has no '# error: …' first line"
    return match.group(1).strip()


def _error_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    status = cli.main(argv)
    err = capsys.readouterr().err
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("swarm-alloc: error: ")
    return lines[0]


def test_there_are_invalid_mission_examples() -> None:
    assert len(INVALID) >= 10


@pytest.mark.parametrize("path", INVALID, ids=[p.stem for p in INVALID])
def test_replay_of_an_invalid_mission_is_one_clear_error(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _error_line(capsys, ["replay", str(path), "--out", str(tmp_path / "out"), "--no-progress"])
    assert path.name in line
    assert _expected(path) in line
    assert not (tmp_path / "out").exists()  # nothing started, nothing written


@pytest.mark.parametrize("path", INVALID[:3], ids=[p.stem for p in INVALID[:3]])
def test_gcs_with_an_invalid_mission_is_one_clear_error(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _error_line(capsys, ["gcs", "--connect", "udpin:127.0.0.1:0", "--mission", str(path),
                                "--db", str(tmp_path / "s.db")])
    assert _expected(path) in line


def test_unknown_mission_name_lists_the_built_in_ones(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _error_line(capsys, ["replay", "no-such-mission", "--out", str(tmp_path), "--no-progress"])
    assert "no-such-mission" in line and "demo" in line and "survey-10" in line


def test_gcs_resume_with_nothing_to_resume(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _error_line(capsys, ["gcs", "--connect", "udpin:127.0.0.1:0", "--mission", "demo", "--resume",
                                "--db", str(tmp_path / "empty.db")])
    assert "empty.db: --resume: there is no session in this database to resume" in line


def test_gcs_store_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _error_line(capsys, ["gcs", "--connect", "udpin:127.0.0.1:0", "--mission", "demo",
                                "--db", str(tmp_path / "missing" / "s.db")])
    assert "its folder does not exist" in line
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"\x00not sqlite at all" * 64)
    line = _error_line(capsys, ["gcs", "--connect", "udpin:127.0.0.1:0", "--mission", "demo", "--db", str(junk)])
    assert "junk.db: not a usable SQLite database" in line


def test_gcs_bad_sign_key_and_bad_url(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _error_line(capsys, ["gcs", "--connect", "udpin:127.0.0.1:0", "--mission", "demo", "--sign-key", "abc",
                                "--db", str(tmp_path / "s.db")])
    assert "--sign-key" in line and "64 hexadecimal digits" in line
    line = _error_line(capsys, ["gcs", "--connect", "carrier-pigeon:1", "--mission", "demo",
                                "--db", str(tmp_path / "s.db")])
    assert "carrier-pigeon:1" in line


def test_replay_into_a_file_is_one_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "a-file"
    target.write_text("")
    line = _error_line(capsys, ["replay", "demo", "--out", str(target), "--no-progress"])
    assert "a-file" in line and "a folder" in line
