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


# -- big and extreme inputs ----------------------------------------------------------------------------------


def _problem_text(rng: np.random.Generator, m: int, n: int, *, trailing_commas: bool = True) -> str:
    value = np.round(rng.uniform(-5.0, 10.0, (m, n)), 3)
    value[-1, -1] = 7  # an integer among floats
    rows = ",\n".join("  [" + ", ".join(repr(float(x)) if x % 1 else str(int(x)) for x in row) + "]" for row in value)
    close = ",\n]" if trailing_commas else "\n]"
    supply = ", ".join(str(int(k)) for k in rng.integers(0, 4, m))
    demand = ", ".join(str(int(k)) for k in rng.integers(0, 4, n))
    return f'description = "seeded {m}x{n}"\nvalue = [\n{rows}{close}\nsupply = [{supply}]\ndemand = [{demand}]\n'


def test_a_plan_too_big_for_a_table_prints_a_summary_and_all_of_it_with_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from swarm_alloc.commands.solve import TABLE_COLUMNS, TABLE_ROWS

    path = write(tmp_path, _problem_text(np.random.default_rng(5), TABLE_ROWS + 10, TABLE_COLUMNS + 5))
    assert cli.main(["solve", path]) == 0
    out = capsys.readouterr().out
    assert f"{TABLE_ROWS + 10} classes × {TABLE_COLUMNS + 5} drones" in out and "--json" in out
    assert "objective (maximum):" in out and "│" not in out and len(out.splitlines()) <= 6
    assert cli.main(["solve", path, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    problem = tomllib_problem(path)
    plan = solve_transport(problem["value"], problem["supply"], problem["demand"])
    assert data["flows"] == plan.flows.tolist() and data["objective"] == plan.objective
    assert cli.main(["solve", path, "--table"]) == 0
    assert capsys.readouterr().out.count("│") > (TABLE_ROWS + 10) * (TABLE_COLUMNS + 5)


def tomllib_problem(path: str) -> dict[str, object]:
    import tomllib

    return tomllib.loads(Path(path).read_text())


PLAIN = "value = [[1, -2.5], [3e2, 0.125e-1]]\nsupply = [1, 2]\ndemand = [2, 1]\n"


@pytest.mark.parametrize(
    ("text", "fast"),
    [
        (PLAIN, True),
        (PLAIN.replace("]]", "],]").replace("\n", "\r\n"), True),
        ("# a comment\n" + PLAIN.replace("[[", "[\n\t[").replace("], [", "],\n\n   ["), True),
        ("value = []\nsupply = []\ndemand = []\n", True),
        (PLAIN.replace("[[1,", "[[+1,"), False),  # TOML's own: a plus sign
        (PLAIN.replace("3e2", "3_00"), False),  # underscores
        (PLAIN.replace("[[1,", "[[1, # one\n"), False),  # a comment inside the array
        ('description = """\nvalue = [[9, 9], [9, 9]]\n"""\n' + PLAIN, False),  # a long string before the key
        (PLAIN.replace("demand = [2, 1]", "demand = [2, 1]\nunmet_value = [0.5, -1E3]"), True),
    ],
)
def test_the_fast_reader_reads_every_file_as_tomllib_does(tmp_path: Path, text: str, fast: bool) -> None:
    import tomllib

    from swarm_alloc.commands.solve import _fast_read, load_problem, parse_problem

    assert (_fast_read(text) is not None) == fast
    got = load_problem(write(tmp_path, text))
    want = parse_problem(tomllib.loads(text), got.path)
    np.testing.assert_array_equal(got.value, want.value)
    assert got.value.dtype == np.float64 and got.value.shape == (len(got.supply), len(got.demand))
    assert (got.supply, got.demand, got.unmet_value, got.description) == (want.supply, want.demand, want.unmet_value,
                                                                          want.description)
    if text.startswith('description = """'):
        assert got.value.tolist() == [[1.0, -2.5], [300.0, 0.0125]]


def test_the_fast_reader_reads_a_seeded_big_file_as_tomllib_does(tmp_path: Path) -> None:
    import tomllib

    from swarm_alloc.commands.solve import _fast_read, load_problem

    for seed, commas in ((1, True), (2, False)):
        text = _problem_text(np.random.default_rng(seed), 120, 90, trailing_commas=commas)
        assert _fast_read(text) is not None
        got = load_problem(write(tmp_path, text)).value
        np.testing.assert_array_equal(got, np.array(tomllib.loads(text)["value"], dtype=float))


@pytest.mark.parametrize(
    ("text", "field", "expected"),
    [
        ("value = [[1.7e308, 1.0], [1.0, -1.7e308]]\nsupply = [1, 1]\ndemand = [1, 1]\n", "value[0][0]",
         "a number in [-1e+15, 1e+15], got 1.7e+308"),
        ("value = [[1.0, 1.0], [1.0, -1.7e308]]\nsupply = [1, 1]\ndemand = [1, 1]\n", "value[1][1]",
         "a number in [-1e+15, 1e+15], got -1.7e+308"),
        ("value = [[1" + "0" * 400 + ", 1.0]]\nsupply = [1]\ndemand = [1, 1]\n", "value[0][0]", "a number in"),
        ("value = [[1.0, 2.0]]\nsupply = [1" + "0" * 400 + "]\ndemand = [1, 1]\n", "supply[0]",
         "a non-negative integer of at most 2**52"),
        ("value = [[1.0, 2.0]]\nsupply = [1]\ndemand = [1, 1]\nunserved_value = 1e300\n", "unserved_value",
         "a number in [-1e+15, 1e+15]"),
        ("value = [[1.0, 2.0]]\nsupply = [1]\ndemand = [1, 1]\nunmet_value = [0, -2e15]\n", "unmet_value[1]",
         "a number in [-1e+15, 1e+15]"),
    ],
)
def test_values_out_of_the_accepted_range_are_one_line_naming_the_field_and_the_range(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, field: str, expected: str
) -> None:
    import warnings

    path = write(tmp_path, text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning on the way
        assert cli.main(["solve", path]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "infeasible" not in err
    assert err.startswith(f"swarm-alloc: error: {path}: {field}: expected {expected}"), err


def test_values_at_the_edge_of_the_range_solve_to_the_optimum(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, "value = [[1e15, 1.0], [1.0, -1e15]]\nsupply = [1, 1]\ndemand = [1, 1]\n")
    for method in ("auto", "network-simplex", "highs"):  # the exact solvers (fictitious play is approximate)
        assert cli.main(["solve", path, "--json", "--method", method]) == 0
        data = json.loads(capsys.readouterr().out)
        assert data["flows"] == [[0, 1], [1, 0]] and data["objective"] == 2.0, (method, data)  # not the diagonal's 0
