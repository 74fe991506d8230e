"""``swarm-alloc solve FILE``: the example's optimal plan, JSON output, and one clear error per bad field."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm_alloc import cli, solve_transport

EXAMPLE = Path(__file__).resolve().parents[2] / "missions" / "examples" / "tp-2x3.toml"


def test_example_prints_the_optimal_plan(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["solve", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    assert "objective (maximum): 19" in out and "optimal" in out
    assert "unserved work: 1 unit (photograph 1)" in out
    lines = {line.split("│")[1].strip(): line for line in out.splitlines() if line.count("│") > 3}
    assert [c.strip() for c in lines["inspect"].split("│")[2:5]] == ["2", "·", "2"]
    assert [c.strip() for c in lines["photograph"].split("│")[2:5]] == ["·", "2", "·"]


def test_json_output_matches_the_library(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["solve", str(EXAMPLE), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    plan = solve_transport([[4.0, 1.0, 2.5], [2.0, 3.0, 1.0]], [4, 3], [2, 2, 2])
    assert data["flows"] == plan.flows.tolist() and data["objective"] == plan.objective == 19.0
    assert data["unserved_supply"] == [0, 1] and data["classes"] == ["inspect", "photograph"]


def test_console_script_runs_in_a_subprocess() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "swarm_alloc", "solve", str(EXAMPLE), "--method", "highs"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "objective (maximum): 19" in result.stdout and "method highs" in result.stdout


def write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "problem.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


GOOD = "value = [[1.0, 2.0], [3.0, 4.0]]\nsupply = [1, 2]\ndemand = [2, 1]\n"


@pytest.mark.parametrize(
    ("text", "field", "expected"),
    [
        ("value = [[1.0, 2.0], [3.0]]\nsupply = [1, 2]\ndemand = [2, 1]\n", "value[1]", "2 numbers like value[0]"),
        ('value = [[1.0, "x"]]\nsupply = [1]\ndemand = [1, 0]\n', "value[0][1]", "a finite number"),
        ("value = [[1.0, nan]]\nsupply = [1]\ndemand = [1, 0]\n", "value[0][1]", "a finite number"),
        ("value = 3\nsupply = [1]\ndemand = [1]\n", "value", "a list of rows of numbers"),
        ("value = [[1.0, 2.0]]\nsupply = [1, 1]\ndemand = [1, 1]\n", "supply", "1 non-negative integers"),
        ("value = [[1.0, 2.0]]\nsupply = [1.5]\ndemand = [1, 1]\n", "supply[0]", "a non-negative integer"),
        ("value = [[1.0, 2.0]]\nsupply = [2]\ndemand = [1, -1]\n", "demand[1]", "a non-negative integer"),
        ("value = [[1.0, 2.0]]\nsupply = [2]\n", "demand", "a value (the field is required)"),
        (GOOD + 'maximize = "yes"\n', "maximize", "true or false"),
        (GOOD + "maximise = true\n", "maximise", "a known key"),
        (GOOD + 'classes = ["a"]\n', "classes", "a list of 2 names"),
        (GOOD + 'method = "simplex"\n', "method", "one of auto, network-simplex"),
        (GOOD + "unmet_value = [1.0]\n", "unmet_value", "a number or a list of 2 numbers"),
        (GOOD + 'schema = "swarm-alloc/mission"\n', "schema", "'swarm-alloc/tp'"),
    ],
)
def test_bad_field_gives_one_error_line_naming_file_and_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, field: str, expected: str
) -> None:
    path = write(tmp_path, text)
    assert cli.main(["solve", path]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert err.startswith(f"swarm-alloc: error: {path}: {field}: expected {expected}"), err


def test_not_toml_and_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, "value = [[1.0\n")
    assert cli.main(["solve", path]) == 2
    assert f"{path}: expected valid TOML" in capsys.readouterr().err
    missing = str(tmp_path / "nope.toml")
    assert cli.main(["solve", missing]) == 2
    assert f"{missing}: expected an existing TOML problem file" in capsys.readouterr().err


def test_assignment_method_on_large_amounts_names_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["solve", write(tmp_path, GOOD), "--method", "assignment"]) == 2
    assert "supply[1]: expected 0 or 1 for method 'assignment', got 2" in capsys.readouterr().err


def test_minimization_and_unmet_demand(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, "value = [[1.0, 5.0, 2.0]]\nsupply = [2]\ndemand = [1, 1, 1]\nmaximize = false\n")
    assert cli.main(["solve", path, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["flows"] == [[1, 0, 1]] and data["objective"] == 3.0 and data["unmet_demand"] == [0, 1, 0]
    assert np.isclose(data["row_potentials"][0] + data["col_potentials"][0], 1.0)
