"""``bench learning --parts floor``: each truth's own information floor beside the rounds the learner takes.

Per truth (seed) at each size up to d = 12 (default 3×4; 10 seeds, quick 4): the bits for 95 % coincidence on the
truth's 300 held-out situations (:func:`~swarm_alloc.learning.floor.bits_for_coincidence`), the one-bit answers at
ε = 0.1 they take at least, and the round from which ``bayes``'s coincidence (experiment mode, no prior, ε = 0.1,
60 rounds) stays ≥ 0.95 — from ratings and from comparisons — with its ratio to the floor, and the bits its posterior
had learned by round 30 (:func:`~swarm_alloc.learning.floor.bits_learned`, in the floor's unit). The summary, per
answer kind: the median ratio, how many truths' floors lie within 30 answers, how many the learner reached by round
30 (DESIGN §5's goal of 95 % by round 30 asks nearly all of them), the median bits learned by then and for how many
truths they reach the floor. The learner can beat a truth's floor by luck: the floor bounds what the answers can
prove, and a point estimate may sit in the region before they prove it.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

import numpy as np

from swarm_alloc.bench.learning import Case, protocol_held_out, protocol_truth, run_case
from swarm_alloc.learning.floor import bits_for_coincidence, bits_per_answer
from swarm_alloc.learning.scores import rounds_to

#: the answer kinds the part compares
FLOOR_KINDS = ("rating", "comparison")
#: the flip rate of the part's operator
FLOOR_ERROR = 0.1
#: the round of DESIGN §5's goal (95 % by round 30)
GOAL_ROUND = 30
#: the largest d = (m − 1)(n − 1) whose floor a Monte Carlo can measure (3×4: 11–17 bits; 5×10: ≈ 210)
FLOOR_MAX_D = 12


def truth_floor(job: tuple[int, int, int, int]) -> dict[str, Any]:
    """(m, n, seed, max draws) → the seed's truth's floor (:class:`~swarm_alloc.learning.floor.FloorEstimate`)."""
    m, n, seed, draws = job
    _, true = protocol_truth(seed, m, n)
    estimate = bits_for_coincidence(true, protocol_held_out(seed, m, n), np.random.default_rng([seed, 0xF1]),
                                    max_draws=draws)
    return {"m": m, "n": n, "seed": seed, "bits": estimate.bits, "low": estimate.low, "high": estimate.high,
            "hits": estimate.hits, "draws": estimate.draws, "answers": estimate.answers(FLOOR_ERROR)}


def run_floor_part(args: argparse.Namespace, sizes: tuple[tuple[int, int], ...] | None) -> dict[str, Any]:
    """Run the part for the command's arguments (``--seeds``, ``--quick``, ``--rounds``, ``--jobs``): per truth
    its floor and the learner's rounds, and the summary per size and answer kind."""
    from swarm_alloc.errors import InvalidProblemError

    chosen = sizes or ((3, 4),)
    if any((m - 1) * (n - 1) > FLOOR_MAX_D for m, n in chosen):
        raise InvalidProblemError(
            f"--sizes: the floor part measures sizes up to d = (m − 1)(n − 1) = {FLOOR_MAX_D} (a Monte Carlo over the "
            f"sphere finds no direction in a share of 2^-210), got {','.join(f'{m}x{n}' for m, n in chosen)}"
        )
    seeds = args.seeds or (4 if args.quick else 10)
    rounds = args.rounds or 60
    draws = 1_000_000 if args.quick else 4_000_000
    cases = [Case("bayes", m, n, "experiment", s, rounds, error=FLOOR_ERROR, label="floor", answer=kind,
                  checkpoints=(), learned_at=(GOAL_ROUND,) if rounds >= GOAL_ROUND else ())
             for (m, n), kind, s in itertools.product(chosen, FLOOR_KINDS, range(seeds))]
    jobs = [(m, n, s, draws) for (m, n), s in itertools.product(chosen, range(seeds))]
    if args.jobs <= 1:
        runs = [run_case(c) for c in cases]
        floors = [truth_floor(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            floor_futures: list[Future[dict[str, Any]]] = [pool.submit(truth_floor, j) for j in jobs]
            runs = list(pool.map(run_case, cases, chunksize=1))
            floors = [f.result() for f in floor_futures]
    by_key = {(r["case"]["m"], r["case"]["n"], r["case"]["seed"], r["case"]["answer"]): r for r in runs}
    rows = []
    for floor in floors:
        row = dict(floor)
        for kind in FLOOR_KINDS:
            run = by_key[(floor["m"], floor["n"], floor["seed"], kind)]
            row[f"rounds_{kind}"] = rounds_to(np.array(run["coincidence"]), 0.95)
            learned = run["learned"].get(str(GOAL_ROUND))
            row[f"learned_{kind}"] = None if learned is None else learned["bits"]
        rows.append(row)
    return {"rows": rows, "summary": summarize_floor(rows, rounds), "rounds": rounds}


def summarize_floor(rows: list[dict[str, Any]], rounds: int) -> list[dict[str, Any]]:
    """Per size and answer kind: the median floor, the median ratio of the rounds to 95 % to the floor (a truth
    never reached counts at ``rounds`` + 1), the truths whose floor is within :data:`GOAL_ROUND` answers, those
    reached by then, the median bits the posterior had learned by then, and the truths whose floor they reach."""
    out = []
    for (m, n), kind in itertools.product(sorted({(r["m"], r["n"]) for r in rows}), FLOOR_KINDS):
        mine = [r for r in rows if (r["m"], r["n"]) == (m, n)]
        measured = [r for r in mine if r["answers"] is not None]
        taken = [r[f"rounds_{kind}"] if r[f"rounds_{kind}"] is not None else rounds + 1 for r in measured]
        ratios = [t / r["answers"] for t, r in zip(taken, measured, strict=True)]
        learned = [r[f"learned_{kind}"] for r in mine if r[f"learned_{kind}"] is not None]
        out.append({
            "m": m, "n": n, "answer": kind, "truths": len(mine),
            "median_bits": statistics.median(r["bits"] for r in measured) if measured else None,
            "median_floor": statistics.median(r["answers"] for r in measured) if measured else None,
            "median_rounds": statistics.median(taken) if taken else None,
            "median_ratio": statistics.median(ratios) if ratios else None,
            "floor_within_goal": sum(r["answers"] <= GOAL_ROUND for r in measured),
            "reached_by_goal": sum(r[f"rounds_{kind}"] is not None and r[f"rounds_{kind}"] <= GOAL_ROUND for r in mine),
            "median_learned": statistics.median(learned) if learned else None,
            "learned_floor": sum(r[f"learned_{kind}"] is not None and r[f"learned_{kind}"] >= r["bits"]
                                 for r in measured),
        })
    return out


def format_floor(part: dict[str, Any]) -> str:
    """The part's table (one line per truth) and summary, in markdown."""
    rounds = part["rounds"]

    def reach(value: int | None) -> str:
        return f">{rounds}" if value is None else str(value)

    def bits_text(value: float | None) -> str:
        return "—" if value is None else f"{value:.1f}"

    lines = [
        f"information floor per truth (bayes, experiment mode, ε {FLOOR_ERROR}, no prior; rounds: the coincidence "
        "stays ≥ 0.95 from then on):",
        f"| m×n | truth | bits for 95 % | floor (answers ≥) | rounds, ratings | rounds, comparisons | bits learned by "
        f"{GOAL_ROUND}, ratings | comparisons |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in part["rows"]:
        bits = (f"> {np.log2(r['draws']):.1f}" if r["bits"] is None
                else f"{r['bits']:.1f} ({r['low']:.1f}–{r['high']:.1f})")
        floor = "—" if r["answers"] is None else f"{r['answers']:.0f}"
        lines.append(f"| {r['m']}×{r['n']} | {r['seed']} | {bits} | {floor} | {reach(r['rounds_rating'])} | "
                     f"{reach(r['rounds_comparison'])} | {bits_text(r['learned_rating'])} | "
                     f"{bits_text(r['learned_comparison'])} |")
    for s in part["summary"]:
        if s["median_ratio"] is None:
            continue
        lines.append(
            f"{s['m']}×{s['n']} {s['answer']}s: median {s['median_rounds']:g} rounds against a median floor of "
            f"{s['median_floor']:.1f} answers ({s['median_bits']:.1f} bits), ratio {s['median_ratio']:.2f}; "
            f"floor within {GOAL_ROUND} answers for {s['floor_within_goal']} of {s['truths']} truths, "
            f"reached by round {GOAL_ROUND} for {s['reached_by_goal']}"
            + ("" if s["median_learned"] is None else
               f"; by round {GOAL_ROUND} the posterior had learned a median of {s['median_learned']:.1f} bits "
               f"({s['median_learned'] / GOAL_ROUND:.2f} per answer, of the {bits_per_answer(FLOOR_ERROR):.2f} one "
               f"can carry at ε {FLOOR_ERROR}), the truth's floor for {s['learned_floor']}")
        )
    return "\n".join(lines)
