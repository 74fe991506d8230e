"""bench learning: one case runs, the summary reads its curves right, the command prints the table and a PNG."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from swarm_alloc.bench.learning import Case, build_cases, parse_sizes, rounds_to, run_case, summarize
from swarm_alloc.cli import main
from swarm_alloc.errors import InvalidProblemError


def test_rounds_to_reads_the_last_dip() -> None:
    curve = np.array([0.1, 0.96, 0.5, 0.97, 0.99, 1.0])
    assert rounds_to(curve, 0.95) == 4
    assert rounds_to(np.ones(5), 0.95) == 1
    assert rounds_to(np.array([1.0, 1.0, 0.2]), 0.95) is None
    drift = np.array([1.0, 1.0, 0.1, 0.5, 0.96, 0.97])
    assert rounds_to(drift, 0.95, start=2) == 5


def test_a_case_and_its_summary() -> None:
    runs = [run_case(Case("bayes", 2, 3, "experiment", seed, 25, error=0.1)) for seed in (0, 1)]
    assert all(len(r["coincidence"]) == 25 and "25" in r["exact"] for r in runs)
    (row,) = summarize(runs)
    assert row["seeds"] == 2 and row["estimator"] == "bayes"
    assert row["coincidence@25"] >= 0.8
    assert row["rounds_to_95"] is not None and row["rounds_to_95"] <= 25


def test_a_case_measures_what_its_posterior_learned_where_asked() -> None:
    run = run_case(Case("bayes", 2, 3, "experiment", 0, 12, error=0.1, checkpoints=(), learned_at=(4, 12)))
    early, late = run["learned"]["4"], run["learned"]["12"]
    assert 0.0 < early["bits"] < late["bits"] and late["ess"] > 10
    with pytest.raises(InvalidProblemError, match="no posterior"):
        run_case(Case("seed", 2, 3, "experiment", 0, 5, checkpoints=(), learned_at=(5,)))


def test_the_grid_follows_the_protocol() -> None:
    cases = build_cases(False, None)
    grid = [c for c in cases if c.label == "grid"]
    assert len(grid) == 2 * 3 * 2 * 3 * 2 * 10
    assert {(c.m, c.n) for c in grid} == {(2, 3), (3, 4), (5, 10)}
    assert {c.prior for c in grid} == {None, 0.3, 1.0} and {c.error for c in grid} == {0.0, 0.1}
    drift = [c for c in cases if c.label == "drift"]
    assert drift and all(c.drift_at == 100 for c in drift)
    by_comparisons = [c for c in cases if c.label == "drift, comparisons"]
    assert len(by_comparisons) == 2 * 10 and {(c.estimator, c.answer, c.drift_at) for c in by_comparisons} == {
        ("bayes", "comparison", 100)}
    assert {c.label for c in cases} >= {"lost 30%", "type I 0.1", "type II 0.1", "perception σ1", "unit loss 2%"}


def test_command_prints_json_and_writes_the_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "learning.png"
    args = [
        "bench",
        "learning",
        "--seeds",
        "1",
        "--rounds",
        "8",
        "--sizes",
        "2x3",
        "--jobs",
        "1",
        "--parts",
        "grid,uncertain",
    ]
    assert main([*args, "--json", "--png", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    estimators = {r["estimator"] for r in out["rows"]}
    assert estimators == {"seed", "bayes"}
    assert {"honest", "careless", "corrupt"} == set(out["audit_3x4"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_sizes_are_one_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(InvalidProblemError):
        parse_sizes("2by3")
    assert main(["bench", "learning", "--sizes", "1x3"]) == 2
    assert "--sizes" in capsys.readouterr().err
