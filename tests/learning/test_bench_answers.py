"""bench learning --parts answers: the answer kinds' cases, the floor beside them, "—" with the reason for an
estimator that cannot take a kind (a stand-in takes comparisons and corrections until the real ones do)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from numpy.typing import ArrayLike

from swarm_alloc.bench.learning import Case, run_case, summarize
from swarm_alloc.bench.learning_answers import (
    bits_per_answer,
    build_answer_cases,
    floor_answers,
    format_answers_table,
)
from swarm_alloc.cli import main
from swarm_alloc.learning.estimators import ESTIMATORS, SeedEstimator
from swarm_alloc.learning.estimators.base import dtp_plan


class SeedWithAnswers(SeedEstimator):
    """A stand-in: eq. (14) taking a preferred plan or a correction as one more good plan."""

    def choose_comparison(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Any, Any]:
        k, plan = self.choose(candidates)
        a, b = candidates[k]
        return k, plan, dtp_plan(self.matrix(), np.asarray(a), np.asarray(b))

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike, other: ArrayLike) -> None:
        self.observe(supply, demand, preferred, True)

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike, corrected: ArrayLike) -> None:
        self.observe(supply, demand, corrected, True)


def test_the_floor_is_the_design_table() -> None:
    assert abs(bits_per_answer(0.1) - 0.531) < 1e-3 and bits_per_answer(0.0) == 1.0
    assert floor_answers(3, 4, 0.1) == 24 and floor_answers(3, 4, 0.0) == 13
    assert floor_answers(5, 10, 0.1) == 400 and floor_answers(5, 10, 0.0) == 210
    assert floor_answers(3, 4, 0.05) == round(13 / bits_per_answer(0.05))
    assert floor_answers(4, 10, 0.1) is None


def test_the_answer_cases_cover_kinds_sizes_and_the_three_estimators() -> None:
    cases = build_answer_cases(False, None)
    assert len(cases) == 3 * 3 * 3 * 10
    assert {c.answer for c in cases} == {"rating", "comparison", "correction"}
    assert {(c.m, c.n) for c in cases} == {(3, 4), (4, 10), (5, 10)}
    assert {c.estimator for c in cases} == {"seed", "bayes", "gaussian"}
    assert all(c.rounds == 250 and c.mode == "experiment" and c.error == 0.1 for c in cases)


def test_a_kind_the_estimator_cannot_take_is_a_dash_with_the_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(ESTIMATORS, "stand-in", SeedWithAnswers)  # type: ignore[arg-type]
    runs = [run_case(Case(e, 3, 4, "experiment", s, 25, label="answers", answer=kind))
            for e in ("seed", "stand-in") for kind in ("comparison", "correction") for s in (0, 1)]
    rows = summarize(runs)
    by = {(r["estimator"], r["answer"]): r for r in rows}
    # eq. (14) refuses comparisons (it says why when given the first); it takes a correction as a good plan
    assert "comparison" in by["seed", "comparison"]["unsupported"]
    assert "unsupported" not in by["seed", "correction"]
    for kind in ("comparison", "correction"):
        row = by["stand-in", kind]
        assert "unsupported" not in row and row["seeds"] == 2 and 0.0 <= row["regret@25"] < 1.0
    table = format_answers_table(rows)
    assert "| comparison | 3×4 | seed | 2 | — (" in table
    assert "| correction | 3×4 | stand-in | 2 |" in table and "| 24 (1-bit) |" in table


def test_command_prints_the_answers_table(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "learning", "--seeds", "1", "--rounds", "6", "--sizes", "2x3", "--jobs", "1",
            "--parts", "answers", "--png", ""]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "answer kinds" in out and "| rating | 2×3 | seed | 1 |" in out
    assert "| comparison | 2×3 | seed | 1 | — (" in out and "| comparison | 2×3 | bayes | 1 | — (" not in out
    assert "| comparison | 2×3 | gaussian | 1 |" in out and "| comparison | 2×3 | gaussian | 1 | — (" not in out
    assert main([*args, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert {r["answer"] for r in rows} == {"rating", "comparison", "correction"} and {r["label"] for r in rows} == {
        "answers"
    }


def test_checkpoints_choose_the_rounds_of_exact_scores(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "learning", "--seeds", "1", "--rounds", "6", "--sizes", "2x3", "--jobs", "1",
            "--parts", "answers", "--png", "", "--checkpoints", "4,2", "--json"]
    assert main(args) == 0
    every = json.loads(capsys.readouterr().out)["rows"]
    rows = [r for r in every if "unsupported" not in r]
    assert rows and all({"coincidence@2", "regret@2", "coincidence@4", "regret@4"} <= set(r) for r in rows)
    assert all("regret@25" not in r for r in rows)
    table = format_answers_table(every)
    assert "coin / regret % @2" in table and "coin / regret % @4" in table and "@25" not in table


@pytest.mark.parametrize("bad", ["x", "0,5", ","])
def test_bad_checkpoints_are_one_clear_error(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "learning", "--seeds", "1", "--rounds", "6", "--sizes", "2x3", "--jobs", "1",
            "--parts", "answers", "--png", "", "--checkpoints", bad]
    assert main(args) != 0
    assert "--checkpoints" in capsys.readouterr().err
