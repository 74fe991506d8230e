"""``swarm-alloc bench tp`` on tiny sizes: every solver runs on the same instances, exact ones agree, ratios."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from swarm_alloc import cli
from swarm_alloc.bench import tp


def test_instances_follow_the_protocol() -> None:
    rng = np.random.default_rng(0)
    for m, n in [(3, 4), (3, 20), (10, 10)]:
        value, supply, demand = tp.cold_instance(rng, m, n)
        assert value.shape == (m, n) and (value >= 0).all() and (value <= 10).all()
        assert supply.min() >= 1 and supply.max() <= 9 and supply.sum() >= n
        assert demand.min() >= 1 and demand.sum() == supply.sum()


def test_resolve_sequence_moves_about_five_percent_and_stays_balanced() -> None:
    value, situations = tp.resolve_sequence(np.random.default_rng(1), 20, 30, 5)
    assert value.shape == (20, 30) and len(situations) == 6
    for (a0, _), (a1, b1) in itertools.pairwise(situations):
        assert a1.sum() == b1.sum() and a1.min() >= 1 and b1.min() >= 1
        change = np.abs(a1 - a0) / a0
        assert 0 < change.max() <= 0.2 and change.mean() < 0.06


def test_run_reports_every_solver_with_agreeing_objectives() -> None:
    results = tp.run_benchmarks(
        cold_sizes=[(3, 4), (6, 5)],
        assignment_sizes=[(4, 4)],
        resolve_sizes=[(6, 6)],
        instances=2,
        repeats=1,
        resolves=3,
    )
    by = {(r.workload, r.size, r.solver): r for r in results}
    for size in ("3×4", "6×5"):
        for name, _, _ in tp.COLD_SOLVERS:
            row = by[("cold", size, name)]
            assert row.median_s and row.median_s > 0 and row.correct, row
            assert row.ratio_to_fastest_peer is not None
        assert min(by[("cold", size, n)].ratio_to_fastest_peer for n, ours, _ in tp.COLD_SOLVERS if not ours) == 1.0
    fp = by[("cold", "3×4", "ours: fictitious-play")]
    assert {"gap_bound", "shortfall", "infeasibility", "iterations"} <= fp.extra.keys()
    assert fp.extra["gap_bound"] >= fp.extra["shortfall"] >= 0
    assert all(by[("assignment", "4×4", n)].correct for n, _, _ in tp.ASSIGNMENT_SOLVERS)
    warm = by[("re-solve ±5 %", "6×6", "ours: TransportSolver (warm)")]
    assert warm.correct and warm.samples == 3 and "ratio_to_cold_pot" in warm.extra


def test_the_assignment_goal_compares_ours_with_scipy_in_both_senses() -> None:
    results = tp.run_benchmarks(cold_sizes=[], assignment_sizes=[], resolve_sizes=[], goal_sizes=[3, 5])
    rows = [r for r in results if r.workload == tp.GOAL_WORKLOAD]
    assert [(r.size, r.ours) for r in rows] == [
        (f"{n}×{n} {sense}", ours) for n in (3, 5) for sense in ("max", "min") for ours in (True, False)
    ]
    for ours, peer in zip(rows[::2], rows[1::2], strict=True):
        assert ours.correct and ours.median_s and peer.median_s and ours.samples >= 7
        assert ours.ratio_to_fastest_peer == pytest.approx(ours.median_s / peer.median_s)
        assert ours.note.startswith("goal ≤ 1.1: ") and ours.extra["cpu_time_ratio"] > 0


def test_the_learner_batch_times_ours_beside_pot_on_the_whole_decision() -> None:
    results = tp.run_benchmarks(cold_sizes=[], assignment_sizes=[], resolve_sizes=[], batch_sizes=[(3, 5)])
    rows = {r.solver: r for r in results if r.workload == tp.BATCH_WORKLOAD}
    assert set(rows) == {"ours: whole_plans (batch)", "ours: whole_plan (one at a time)",
                         "ours: solve_transport (checked)", "POT ot.emd"}
    for row in rows.values():
        assert row.correct and row.median_s and row.median_s > 0 and row.size == "3×5"
    assert rows["POT ot.emd"].ratio_to_fastest_peer == 1.0 and not rows["POT ot.emd"].ours


def test_too_slow_solvers_are_skipped_with_a_note() -> None:
    results = tp.run_benchmarks(
        cold_sizes=[(3, 4), (30, 40)],
        assignment_sizes=[],
        resolve_sizes=[],
        instances=1,
        repeats=1,
        max_seconds=1e-9,
    )
    skipped = [r for r in results if r.size == "30×40" and r.note.startswith("skipped")]
    assert skipped and all(r.median_s is None for r in skipped)


def test_command_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "tp", "--sizes", "3x4", "--assignment-sizes", "", "--resolve-sizes", "", "--goal-sizes", "",
            "--batch-sizes", "", "--instances", "1"]
    assert cli.main([*argv, "--repeats", "1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {row["solver"] for row in data["results"]} >= {"ours: auto", "POT ot.emd", "OR-Tools min-cost flow"}
    assert data["environment"]["versions"]["pot"] and data["environment"]["cpus"] >= 1


def test_command_prints_a_table(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "tp", "--sizes", "", "--assignment-sizes", "3", "--resolve-sizes", "", "--goal-sizes", "4",
            "--instances", "1"]
    assert cli.main([*argv, "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "bench tp — assignment" in out and "scipy linear_sum_assignment" in out and "load average" in out
    assert "bench tp — assignment ÷ scipy (fresh arrays)" in out and "4×4 min" in out and "goal ≤ 1.1" in out


def test_bad_size_is_one_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["bench", "tp", "--sizes", "3by4"]) == 2
    assert "sizes: expected m×n" in capsys.readouterr().err
    assert cli.main(["bench", "tp", "--sizes", "2x30"]) == 2
    assert "2×30 cannot give every drone work" in capsys.readouterr().err
