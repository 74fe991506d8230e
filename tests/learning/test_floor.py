"""One truth's information floor (DESIGN §5) by Monte Carlo: what a share of the sphere is worth in bits, checked
where it can be counted otherwise (a line, a circle), its screen exact, and the bench part that prints it."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from swarm_alloc.bench.learning_floor import format_floor, run_floor_part
from swarm_alloc.cli import main
from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.floor import bits_for_coincidence, bits_learned, bits_per_answer
from swarm_alloc.learning.protocol import true_matrix
from swarm_alloc.learning.scores import STRICT, held_out_situations
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import CertificateStack


def test_at_two_by_two_the_truths_half_line_is_one_bit() -> None:
    # d = 1: every direction of the truth's sign makes the truth's plans, the other sign none of them
    true = true_matrix(np.random.default_rng(3), 2, 2)
    floor = bits_for_coincidence(true, held_out_situations(2, 2, 3, 50), np.random.default_rng(0))
    assert floor.bits is not None and floor.low is not None and floor.high is not None
    assert floor.low <= 1.0 <= floor.high and abs(floor.bits - 1.0) < 0.01
    assert floor.answers(0.1) == pytest.approx(floor.bits / bits_per_answer(0.1))


def test_at_two_by_three_the_share_is_the_arc_counted_on_a_fine_grid() -> None:
    # d = 2: the directions are a circle; count the arc whose plans coincide on ≥ 95 % of the cases angle by angle
    true = true_matrix(np.random.default_rng(5), 2, 3)
    cases = held_out_situations(2, 3, 5, 100)
    angles = (np.arange(200_000) + 0.5) * (2 * math.pi / 200_000)
    circle = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    stack = CertificateStack([solve_transport(true, a, b).flows for a, b in cases])
    share = float(((~stack.optimal(circle, -STRICT)).sum(axis=0) <= 5).mean())
    floor = bits_for_coincidence(true, cases, np.random.default_rng(1), min_hits=5000)
    assert floor.low is not None and floor.high is not None
    assert 0.0 < share < 1.0 and floor.low <= math.log2(1.0 / share) <= floor.high


def test_the_screen_drops_only_directions_that_cannot_reach_the_level() -> None:
    true = true_matrix(np.random.default_rng(7), 3, 4)
    cases = held_out_situations(3, 4, 7, 100)
    screened = bits_for_coincidence(true, cases, np.random.default_rng(2), max_draws=200_000, screen=20)
    whole = bits_for_coincidence(true, cases, np.random.default_rng(2), max_draws=200_000, screen=0)
    assert screened.hits == whole.hits > 0 and screened.draws == whole.draws


def test_a_share_no_draw_reaches_says_more_than_the_draws() -> None:
    true = true_matrix(np.random.default_rng(0), 5, 10)
    floor = bits_for_coincidence(true, held_out_situations(5, 10, 0, 300), np.random.default_rng(0), max_draws=1000)
    assert floor.bits is None and floor.hits == 0 and floor.draws == 1000 and floor.answers(0.1) is None


@pytest.mark.parametrize(
    ("true", "kwargs"),
    [(np.ones(3), {}), (np.full((2, 3), np.nan), {}), (np.ones((2, 3)), {"level": 0.0}),
     (np.ones((2, 3)), {"max_draws": 0})],
)
def test_bad_input_is_one_clear_error(true: np.ndarray, kwargs: dict[str, float]) -> None:
    with pytest.raises(InvalidProblemError):
        bits_for_coincidence(true, held_out_situations(2, 3, 0, 10), np.random.default_rng(0), **kwargs)  # type: ignore[arg-type]


def test_a_posterior_on_a_quarter_of_the_sphere_has_learned_two_bits() -> None:
    def quarter(u: np.ndarray) -> np.ndarray:
        return np.where((u[:, 0] > 0) & (u[:, 1] > 0), 0.0, -np.inf)

    learned = bits_learned(quarter, 6, np.random.default_rng(0), draws=400_000)
    assert abs(learned.bits - 2.0) < 0.01 and learned.ess == pytest.approx(100_000, rel=0.02)


def test_a_soft_posterior_has_learned_its_divergence_from_the_sphere() -> None:
    # density ∝ 1 on one half, e^-3 on the other: KL = Σ p log2(2p) over the halves' masses p
    p = 1.0 / (1.0 + math.exp(-3.0))
    expected = p * math.log2(2 * p) + (1 - p) * math.log2(2 * (1 - p))
    learned = bits_learned(lambda u: np.where(u[:, 0] > 0, 0.0, -3.0), 6, np.random.default_rng(1), draws=400_000)
    assert abs(learned.bits - expected) < 0.01
    flat = bits_learned(lambda u: np.zeros(len(u)), 6, np.random.default_rng(2), draws=1000)
    assert flat.bits == 0.0 and flat.ess == pytest.approx(1000)


def test_learned_bits_refuse_bad_input() -> None:
    with pytest.raises(InvalidProblemError, match="no draw"):
        bits_learned(lambda u: np.full(len(u), -np.inf), 3, np.random.default_rng(0), draws=100)
    with pytest.raises(InvalidProblemError, match="at least 1"):
        bits_learned(lambda u: np.zeros(len(u)), 0, np.random.default_rng(0))


def test_the_part_gives_each_truth_its_floor_and_the_rounds_beside_it() -> None:
    args = argparse.Namespace(seeds=2, quick=True, rounds=30, jobs=1)
    part = run_floor_part(args, ((2, 3),))
    assert [r["seed"] for r in part["rows"]] == [0, 1]
    for row in part["rows"]:
        assert row["bits"] is not None and row["bits"] > 1.0 and row["answers"] > row["bits"]
        for kind in ("rating", "comparison"):
            assert row[f"rounds_{kind}"] is None or 1 <= row[f"rounds_{kind}"] <= 30
            # 30 answers about a circle teach something, and no more than their 30 bits
            assert 0.5 < row[f"learned_{kind}"] < 30.0
    summary = {s["answer"]: s for s in part["summary"]}
    assert set(summary) == {"rating", "comparison"} and all(s["truths"] == 2 for s in summary.values())
    assert all(0 <= s["learned_floor"] <= 2 and s["median_learned"] > 0.5 for s in summary.values())
    text = format_floor(part)
    assert "| 2×3 | 0 |" in text and "2×3 ratings: median" in text and "2×3 comparisons: median" in text
    assert "bits learned by 30" in text and "the posterior had learned a median of" in text


def test_the_part_refuses_a_size_no_draw_can_measure() -> None:
    with pytest.raises(InvalidProblemError, match="up to d"):
        run_floor_part(argparse.Namespace(seeds=1, quick=True, rounds=10, jobs=1), ((5, 10),))


def test_command_prints_the_part_as_json(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["bench", "learning", "--parts", "floor", "--sizes", "2x3", "--seeds", "1", "--rounds", "10",
                 "--quick", "--jobs", "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["floor"]["rows"][0]["m"] == 2 and out["floor"]["summary"][0]["truths"] == 1
