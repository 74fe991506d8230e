"""``bench learning --parts answers``: what each kind of answer teaches — ratings, comparisons, corrections.

Per answer kind × size ∈ {3×4, 4×10, 5×10} × estimator (the seed's eq. 14 beside the posterior learner "bayes" and
the Gaussian learner "gaussian", the one for comparisons in high dimension),
experiment mode, ε = 0.1 (ratings flipped, comparisons flipped; corrections are the operator's optimal plan after
a bad rating), no prior, 10 seeds, 250 rounds: rounds to 95 % and the exact regret at rounds 25 / 100 / 250, beside
the information floor of DESIGN §5 — the answers a learner needs at least when each answer is one bit at flip
rate ε (a rating or a comparison; a correction carries up to log2(number of vertices) bits, so it may beat the
floor).  An estimator that cannot take an answer kind (it lacks the methods, or refuses the first answer of the
kind with an error) gets a row with "—" and the reason.
"""

from __future__ import annotations

import itertools
from typing import Any

from swarm_alloc.bench.learning import CHECKPOINTS, ESTIMATOR_NAMES, Case
from swarm_alloc.learning.floor import bits_per_answer

ANSWER_KINDS = ("rating", "comparison", "correction")
#: the estimators of the answers part
ANSWER_ESTIMATORS = (*ESTIMATOR_NAMES, "gaussian")
ANSWER_SIZES = ((3, 4), (4, 10), (5, 10))
#: DESIGN §5's information floor: size → bits for 95 % coincidence (median of 10 truths)
FLOOR_BITS: dict[tuple[int, int], float] = {(3, 4): 13.0, (5, 10): 210.0}
#: its table's answer counts: size → {flip rate: one-bit answers at least}
FLOOR_ANSWERS: dict[tuple[int, int], dict[float, int]] = {(3, 4): {0.0: 13, 0.1: 24}, (5, 10): {0.0: 210, 0.1: 400}}
#: the flip rate of the answers part
ANSWER_ERROR = 0.1


def floor_answers(m: int, n: int, error: float) -> int | None:
    """One-bit answers needed at least for 95 % coincidence at m×n and flip rate ε: DESIGN §5's table, or its
    bits / (1 − H(ε)) for another ε (None: DESIGN §5 gives no floor at this size)."""
    bits = FLOOR_BITS.get((m, n))
    if bits is None:
        return None
    listed = FLOOR_ANSWERS[(m, n)].get(round(error, 6))
    return listed if listed is not None else round(bits / bits_per_answer(error))


def build_answer_cases(
    quick: bool,
    seeds: int | None,
    rounds: int | None = None,
    sizes: tuple[tuple[int, int], ...] | None = None,
) -> list[Case]:
    """The answers part's cases (``quick``: 3×4 only, 4 seeds, 100 rounds)."""
    n_seeds = seeds or (4 if quick else 10)
    rounds = rounds or (100 if quick else 250)
    sizes = sizes or (ANSWER_SIZES[:1] if quick else ANSWER_SIZES)
    return [
        Case(e, m, n, "experiment", s, rounds, error=ANSWER_ERROR, label="answers", answer=kind)
        for kind, (m, n), e, s in itertools.product(ANSWER_KINDS, sizes, ANSWER_ESTIMATORS, range(n_seeds))
    ]


def _order(estimator: str) -> int:
    """The row order of an estimator in the answers table (the answers part's order; others last)."""
    return ANSWER_ESTIMATORS.index(estimator) if estimator in ANSWER_ESTIMATORS else len(ANSWER_ESTIMATORS)


def format_answers_table(rows: list[dict[str, Any]]) -> str:
    """A markdown table of the answers part's rows (the summary rows labelled "answers"): rounds to 95 %, and the
    mean coincidence / regret at each checkpoint the rows have (:data:`CHECKPOINTS` unless ``--checkpoints``)."""
    chosen = [r for r in rows if r["label"] == "answers"]
    chosen.sort(key=lambda r: (ANSWER_KINDS.index(r["answer"]), r["m"] * r["n"], _order(r["estimator"])))
    checkpoints = sorted({int(k.split("@")[1]) for r in chosen for k in r if k.startswith("regret@")}) or list(
        CHECKPOINTS
    )
    head = ["answer", "m×n", "est", "seeds", "r→95%", *(f"coin / regret % @{c}" for c in checkpoints),
            "floor (answers ≥)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in chosen:
        floor = floor_answers(r["m"], r["n"], r["error"])
        floor_text = "—" if floor is None else f"{floor}" + (" (1-bit)" if r["answer"] == "correction" else "")
        if r.get("unsupported"):
            cells = [f"— ({r['unsupported']})", *("—" for _ in checkpoints)]
        else:
            reached = r["rounds_to_95"]
            cells = [f">{r['rounds']}" if reached is None else str(reached)]
            for c in checkpoints:
                coin, regret = r.get(f"coincidence@{c}"), r.get(f"regret@{c}")
                cells.append("–" if coin is None or regret is None else f"{coin:.2f} / {100 * regret:.2f}")
        lines.append(
            "| "
            + " | ".join([r["answer"], f"{r['m']}×{r['n']}", r["estimator"], str(r["seeds"]), *cells, floor_text])
            + " |"
        )
    return "\n".join(lines)
