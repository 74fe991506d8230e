"""``swarm-alloc bench learning``: every inverse-TP estimator side by side on the protocol of DESIGN §5.

The grid: estimator × (m, n) ∈ {(2, 3), (3, 4), (5, 10)} × ε ∈ {0, 0.1} × prior ∈ {none, σ 0.3, σ 1.0} × mode ∈
{normal, experiment}, 10 seeds, 250 rounds; a drift case (C* replaced at round 100; ratings, and comparisons alone);
and the uncertainty cases at 3×4 (30 % of ratings lost; type I 0.1 alone; type II 0.1 alone; a noisy perceived
situation; execution losing units). Per cell: rounds to 95 % (the first round after which the seed-mean coincidence
stays ≥ 0.95), exact coincidence and regret at rounds 25/100/250 on 300 held-out situations, recovery after the
drift. Runs are paired: a seed fixes C*, the prior, the held-out set and the operator for every estimator and mode.
``--png`` draws angle and coincidence against the round per estimator (the seed paper's Fig. 2). Last, the
supervisor's audit (:func:`swarm_alloc.learning.audit.audit_power`): how often honest, careless and corrupt
operators are flagged.

More parts: ``answers`` (:mod:`swarm_alloc.bench.learning_answers`: ratings, comparisons and corrections side
by side, beside the information floor), ``floor`` (:mod:`swarm_alloc.bench.learning_floor`: each truth's own floor
beside the rounds the posterior learner takes) and ``replays`` (:mod:`swarm_alloc.bench.learning_replays`: the built-in
missions flown end to end, learning judged on the station's own reports; asked for by name, it takes long).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from swarm_alloc.learning.scores import rounds_to

ESTIMATOR_NAMES = ("seed", "bayes")
SIZES = ((2, 3), (3, 4), (5, 10))
CHECKPOINTS = (25, 100, 250)
ERRORS = (0.0, 0.1)


@dataclass(frozen=True)
class Case:
    """One run: an estimator on one seed of one configuration."""

    estimator: str
    m: int
    n: int
    mode: str
    seed: int
    rounds: int
    error: float = 0.1
    type_one: float | None = None
    type_two: float | None = None
    prior: float | None = None
    drift_at: int | None = None
    loss: float = 0.0
    perception_noise: float = 0.0
    unit_loss: float = 0.0
    label: str = "grid"
    answer: str = "rating"
    options: dict[str, Any] = field(default_factory=dict)
    #: the rounds of exact scores (coincidence and regret on the held-out set)
    checkpoints: tuple[int, ...] = CHECKPOINTS
    #: the rounds at which what the posterior learned is measured (:func:`~swarm_alloc.learning.floor.bits_learned`;
    #: estimators with a ``log_posterior``, d ≤ 12)
    learned_at: tuple[int, ...] = ()

    def group(self) -> tuple[Any, ...]:
        """The key of the seed-mean this run belongs to."""
        return (
            self.label,
            self.estimator,
            self.m,
            self.n,
            self.mode,
            self.error,
            self.type_one,
            self.type_two,
            self.prior,
            self.drift_at,
            self.loss,
            self.perception_noise,
            self.unit_loss,
            self.answer,
        )


def estimator_options(name: str, m: int, n: int) -> dict[str, Any]:
    """Benchmark settings: the posterior learner is thinned at 5×10 to keep the full grid in minutes."""
    if name in ("bayes", "posterior") and (m - 1) * (n - 1) > 20:
        return {"particles": 500, "samples_per_candidate": 3}
    return {}


def protocol_truth(seed: int, m: int, n: int) -> tuple[np.random.Generator, np.ndarray]:
    """A seed's C* (m, n) at one size, and the generator that then draws its prior: every part's truth of a seed."""
    from swarm_alloc.learning.protocol import true_matrix

    rng = np.random.default_rng([seed, m, n])
    return rng, true_matrix(rng, m, n)


def protocol_held_out(seed: int, m: int, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """A seed's 300 held-out situations at one size (their own seed): every part scores a seed's truth on these."""
    from swarm_alloc.learning.scores import held_out_situations

    return held_out_situations(m, n, 1000 + seed)


def run_case(case: Case) -> dict[str, Any]:
    """Run one case; the learning curves (fast coincidence and angle per round), the exact checkpoints and, at the
    ``learned_at`` rounds, the bits the posterior learned."""
    from swarm_alloc.errors import InvalidProblemError
    from swarm_alloc.learning.estimators import make_estimator
    from swarm_alloc.learning.floor import bits_learned
    from swarm_alloc.learning.protocol import noisy_prior
    from swarm_alloc.learning.simulated_operator import Drift, SimulatedOperator
    from swarm_alloc.planning.adaptive_loop import AdaptiveLoop, unsupported

    rng, true = protocol_truth(case.seed, case.m, case.n)
    prior = noisy_prior(rng, true, case.prior)
    operator = SimulatedOperator(
        true,
        error=case.error,
        type_one=case.type_one,
        type_two=case.type_two,
        loss=case.loss,
        drift=[Drift(at=case.drift_at)] if case.drift_at is not None else [],
        seed=case.seed,
    )
    options = {**estimator_options(case.estimator, case.m, case.n), **case.options}
    estimator = make_estimator(case.estimator, case.m, case.n, prior=prior, seed=case.seed, **options)
    reason = unsupported(estimator, case.answer)
    if reason is not None:
        return {"case": asdict(case), "unsupported": reason}
    loop = AdaptiveLoop(
        estimator,
        operator,
        mode=case.mode,
        answer=case.answer,
        held_out=protocol_held_out(case.seed, case.m, case.n),
        exact_at=[c for c in case.checkpoints if c <= case.rounds],
        perception_noise=case.perception_noise,
        unit_loss=case.unit_loss,
        seed=case.seed,
    )
    learned: dict[str, dict[str, float]] = {}
    log_posterior = getattr(estimator, "log_posterior", None)
    if case.learned_at and log_posterior is None:
        raise InvalidProblemError(f"learned_at: {case.estimator} keeps no posterior to measure")

    def measure_learned(_: int) -> None:
        if loop.rounds in case.learned_at:
            assert log_posterior is not None
            estimate = bits_learned(log_posterior, (case.m - 1) * (case.n - 1),
                                    np.random.default_rng([case.seed, loop.rounds]))
            learned[str(loop.rounds)] = {"bits": estimate.bits, "ess": estimate.ess}

    try:
        records = loop.run(case.rounds, progress=measure_learned if case.learned_at else None)
    except (InvalidProblemError, NotImplementedError) as error:
        # an estimator refusing an answer kind says so when first given one: "—" and its reason in the table
        if case.answer == "rating":
            raise
        return {"case": asdict(case), "unsupported": str(error) or f"{case.estimator}: not implemented"}
    exact = {
        str(r.round): {"coincidence": r.exact.coincidence, "regret": r.exact.regret, "angle": r.exact.angle}
        for r in records
        if r.exact is not None
    }
    return {
        "case": asdict(case),
        "coincidence": [float(r.coincidence or 0.0) for r in records],
        "angle": [float(r.angle or 0.0) for r in records],
        "exact": exact,
        "learned": learned,
        "good": sum(r.rating is True for r in records),
        "lost": sum(not r.answered for r in records),
    }


_ROW_KEYS = (
    "label",
    "estimator",
    "m",
    "n",
    "mode",
    "answer",
    "error",
    "type_one",
    "type_two",
    "prior",
    "drift_at",
    "loss",
    "perception_noise",
    "unit_loss",
    "rounds",
)


def _row_keys(case: dict[str, Any]) -> dict[str, Any]:
    return {k: case.get(k, "rating" if k == "answer" else None) for k in _ROW_KEYS}


def summarize(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Seed means per configuration."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for res in results:
        groups.setdefault(Case(**res["case"]).group(), []).append(res)
    rows: list[dict[str, Any]] = []
    for runs in groups.values():
        case = runs[0]["case"]
        reasons = sorted({r["unsupported"] for r in runs if "unsupported" in r})
        if reasons:
            rows.append({**_row_keys(case), "seeds": len(runs), "unsupported": "; ".join(reasons), "curve": [],
                         "angle_curve": []})
            continue
        curve = np.mean([r["coincidence"] for r in runs], axis=0)
        angle = np.mean([r["angle"] for r in runs], axis=0)
        row = _row_keys(case)
        row["seeds"] = len(runs)
        row["rounds_to_95"] = rounds_to(curve, 0.95)
        for c in case["checkpoints"]:
            vals = [r["exact"][str(c)] for r in runs if str(c) in r["exact"]]
            if vals:
                row[f"coincidence@{c}"] = float(np.mean([v["coincidence"] for v in vals]))
                row[f"regret@{c}"] = float(np.mean([v["regret"] for v in vals]))
        if case["drift_at"] is not None:
            at = int(case["drift_at"])
            back = rounds_to(curve, 0.95, at)
            row["recovery_rounds"] = None if back is None else back - at
            # round ``at`` is scored on the new truth already (the operator changes before its next answer):
            # the last score on the old one is round at − 1's, curve[at − 2]
            row["coincidence_before_drift"] = float(curve[at - 2])
        row["curve"] = curve.tolist()
        row["angle_curve"] = angle.tolist()
        rows.append(row)
    return rows


PARTS = ("grid", "drift", "uncertain", "speed", "answers", "floor", "replays")
#: what runs without --parts (the replays take half an hour: asked for by name)
DEFAULT_PARTS = ("grid", "drift", "uncertain", "speed", "answers", "floor")


def build_cases(
    quick: bool,
    seeds: int | None,
    rounds: int | None = None,
    sizes: tuple[tuple[int, int], ...] | None = None,
    parts: tuple[str, ...] = DEFAULT_PARTS,
) -> list[Case]:
    """The grid, the drift case and the uncertainty cases (smaller with ``quick``)."""
    n_seeds = seeds or (4 if quick else 10)
    rounds = rounds or (100 if quick else 250)
    sizes = sizes or (SIZES[:2] if quick else SIZES)
    errors = ERRORS[1:] if quick else ERRORS
    priors: tuple[float | None, ...] = (None,) if quick else (None, 0.3, 1.0)
    cases = (
        []
        if "grid" not in parts
        else [
            Case(e, m, n, mode, s, rounds, error=err, prior=p)
            for e, (m, n), err, p, mode, s in itertools.product(
                ESTIMATOR_NAMES, sizes, errors, priors, ("normal", "experiment"), range(n_seeds)
            )
        ]
    )
    drift_at = min(50 if quick else 100, rounds // 2)
    small = [s for s in sizes if s[0] * s[1] <= 12] or [min(sizes, key=lambda s: s[0] * s[1])]
    drift_sizes = small[-1:] if quick else small
    cases += (
        []
        if "drift" not in parts
        else [
            Case(e, m, n, mode, s, rounds, error=0.1, drift_at=drift_at, label="drift")
            for e, (m, n), mode, s in itertools.product(ESTIMATOR_NAMES, drift_sizes, ("experiment",), range(n_seeds))
        ]
        # the station's default question: comparisons alone must show the change too (the seed's eq. (14) takes none)
        + [
            Case("bayes", m, n, "experiment", s, rounds, error=0.1, drift_at=drift_at, label="drift, comparisons",
                 answer="comparison")
            for (m, n), s in itertools.product(drift_sizes, range(n_seeds))
        ]
    )
    u_seeds = 2 if quick else n_seeds
    u_rounds = min(60, rounds) if quick else rounds
    um, un = small[-1]
    uncertain: list[dict[str, Any]] = [
        {"label": "lost 30%", "loss": 0.3},
        {"label": "type I 0.1", "error": 0.0, "type_one": 0.1},
        {"label": "type II 0.1", "error": 0.0, "type_two": 0.1},
        {"label": "perception σ1", "perception_noise": 1.0},
        {"label": "unit loss 2%", "unit_loss": 0.02},
    ]
    for spec, e, s in itertools.product(uncertain if "uncertain" in parts else [], ESTIMATOR_NAMES, range(u_seeds)):
        cases.append(Case(e, um, un, "experiment", s, u_rounds, **{"error": 0.1, **spec}))
    return cases


def format_table(rows: list[dict[str, Any]]) -> str:
    """A markdown table of the seed means."""

    def f(v: Any, pct: bool = False) -> str:
        if v is None:
            return "–"
        if isinstance(v, float):
            return f"{100 * v:.1f}" if pct else f"{v:.3g}"
        return str(v)

    head = (
        "case",
        "est",
        "m×n",
        "mode",
        "ε",
        "prior",
        "seeds",
        "r→95%",
        "coin@25",
        "coin@100",
        "coin@250",
        "regret@25 %",
        "regret@250 %",
        "recover",
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        err = (f"I {r['type_one']}" if r["type_one"] is not None else "") + (
            f" II {r['type_two']}" if r["type_two"] is not None else ""
        )
        prior = "none" if r["prior"] is None else f"σ {r['prior']}"
        rounds_to_95 = r["rounds_to_95"]
        lines.append(
            "| "
            + " | ".join(
                [
                    r["label"],
                    r["estimator"],
                    f"{r['m']}×{r['n']}",
                    r["mode"][:3],
                    err.strip() or f(r["error"]),
                    prior,
                    str(r["seeds"]),
                    f">{r['rounds']}" if rounds_to_95 is None else str(rounds_to_95),
                    f(r.get("coincidence@25")),
                    f(r.get("coincidence@100")),
                    f(r.get("coincidence@250")),
                    f(r.get("regret@25"), True),
                    f(r.get("regret@250"), True),
                    (
                        "–"
                        if r["drift_at"] is None
                        else f">{r['rounds'] - r['drift_at']}"
                        if r.get("recovery_rounds") is None
                        else str(r["recovery_rounds"])
                    ),
                ]
            )
            + " |"
        )
    return "\n".join(lines)


def plot_curves(rows: list[dict[str, Any]], path: str) -> None:
    """Angle and coincidence against the round per estimator and mode (3×4 if run, ε 0.1, no prior): Fig. 2."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plain = [r for r in rows if r["label"] == "grid" and r["prior"] is None and r["error"] == max(ERRORS)]
    sizes = sorted({(r["m"], r["n"]) for r in plain}, key=lambda s: (s != (3, 4), s[0] * s[1]))
    chosen = [r for r in plain if sizes and (r["m"], r["n"]) == sizes[0]]
    fig, (ax_angle, ax_coin) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for r in chosen:
        style = "-" if r["mode"] == "experiment" else "--"
        label = f"{r['estimator']} ({r['mode']})"
        x = np.arange(1, len(r["curve"]) + 1)
        ax_angle.plot(x, r["angle_curve"], style, label=label)
        ax_coin.plot(x, r["curve"], style, label=label)
    ax_angle.set_ylabel("angle to C* (degrees)")
    where = f"{sizes[0][0]}×{sizes[0][1]}" if sizes else "–"
    ax_angle.set_title(f"Learning at {where}, ε = {max(ERRORS)}, no prior (mean of seeds)")
    ax_coin.set_ylabel("coincidence on held-out situations")
    ax_coin.axhline(0.95, color="grey", lw=0.8, ls=":")
    ax_coin.set_xlabel("round")
    if chosen:
        ax_coin.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def choose_observe_seconds(m: int = 5, n: int = 10, rounds: int = 30, candidates: int = 30) -> dict[str, float]:
    """Wall time of one ``choose`` over ``candidates`` situations plus one ``observe``, for the posterior learner."""
    import time

    from swarm_alloc.learning.estimators import make_estimator
    from swarm_alloc.learning.protocol import situations, true_matrix
    from swarm_alloc.learning.simulated_operator import SimulatedOperator

    rng = np.random.default_rng(0)
    operator = SimulatedOperator(true_matrix(rng, m, n), error=0.1, seed=0)
    estimator = make_estimator("bayes", m, n, seed=0)
    times = []
    for t in range(rounds):
        offered = situations(rng, m, n, candidates)
        start = time.perf_counter()
        k, plan = estimator.choose(offered)
        a, b = offered[k]
        rating = operator.rate(a, b, plan)
        estimator.observe(a, b, plan, bool(rating))
        times.append(time.perf_counter() - start)
        if t % 3 == 0:
            # the operator's own plan now and then: good ratings make the learner resample, move and fit cones
            estimator.observe(a, b, operator.best_plan(a, b), True)
    return {"median": float(np.median(times)), "p90": float(np.percentile(times, 90)), "max": float(np.max(times))}


def parse_sizes(text: str | None) -> tuple[tuple[int, int], ...] | None:
    """``"2x3,3x4"`` → ((2, 3), (3, 4)); None stays None."""
    from swarm_alloc.errors import InvalidProblemError

    if text is None:
        return None
    sizes = []
    for part in text.split(","):
        try:
            m, n = (int(v) for v in part.lower().replace("×", "x").split("x"))
        except ValueError:
            raise InvalidProblemError(f"--sizes: expected sizes like 2x3,3x4, got {text!r}") from None
        if m < 2 or n < 2 or 9 * m < n:
            raise InvalidProblemError(f"--sizes: expected m, n ≥ 2 and n ≤ 9m, got {part!r}")
        sizes.append((m, n))
    return tuple(sizes)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="a small grid (about a minute or two)")
    parser.add_argument("--seeds", type=int, help="seeds per configuration (default 10, quick 4)")
    parser.add_argument("--rounds", type=int, help="rounds per run (default 250, quick 100)")
    parser.add_argument("--sizes", help="comma-separated m×n sizes, e.g. 2x3,3x4 (default 2x3,3x4,5x10)")
    parser.add_argument(
        "--checkpoints",
        help="comma-separated rounds of exact scores, e.g. 25,30,100,150 (default 25,100,250; the answers table "
        "shows coincidence and regret at each)",
    )
    parser.add_argument(
        "--parts",
        default=",".join(DEFAULT_PARTS),
        help=f"which of {','.join(PARTS)} to run (default {','.join(DEFAULT_PARTS)})",
    )
    parser.add_argument("--missions", help="replays: comma-separated missions (default demo,survey-10,drift)")
    parser.add_argument("--duration", type=float, metavar="S", help="replays: fly only the first S s of each mission")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    parser.add_argument("--png", default="learning.png", help="where to write the learning-curve figure")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")


def parse_checkpoints(text: str) -> tuple[int, ...]:
    """``--checkpoints``: sorted distinct rounds ≥ 1."""
    from swarm_alloc.errors import InvalidProblemError

    try:
        rounds = sorted({int(part) for part in text.split(",") if part.strip()})
    except ValueError:
        raise InvalidProblemError(
            f"--checkpoints: expected comma-separated rounds, e.g. 25,100, got {text!r}"
        ) from None
    if not rounds or rounds[0] < 1:
        raise InvalidProblemError(f"--checkpoints: expected rounds ≥ 1, got {text!r}")
    return tuple(rounds)


def run(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from swarm_alloc.errors import InvalidProblemError

    if args.seeds is not None and args.seeds < 1:
        raise InvalidProblemError("--seeds: expected at least 1")
    if args.rounds is not None and args.rounds < 2:
        raise InvalidProblemError("--rounds: expected at least 2")
    parts = tuple(p.strip() for p in args.parts.split(","))
    if not parts or any(p not in PARTS for p in parts):
        raise InvalidProblemError(
            f"--parts: expected a comma-separated subset of {','.join(PARTS)}, got {args.parts!r}"
        )
    sizes = parse_sizes(args.sizes)
    cases = build_cases(args.quick, args.seeds, args.rounds, sizes, parts)
    if "answers" in parts:
        from swarm_alloc.bench.learning_answers import build_answer_cases

        cases += build_answer_cases(args.quick, args.seeds, args.rounds, sizes)
    if args.checkpoints:
        checkpoints = parse_checkpoints(args.checkpoints)
        cases = [replace(c, checkpoints=checkpoints) for c in cases]
    # the slow cases first, so that the workers finish together
    cases.sort(key=lambda c: -(c.m * c.n * c.rounds * (3 if c.mode == "experiment" else 1)))
    results: list[dict[str, Any]] = []
    with Progress(transient=True, disable=not sys.stderr.isatty()) as progress:
        task = progress.add_task("learning benchmark", total=len(cases))
        if args.jobs <= 1:
            for case in cases:
                results.append(run_case(case))
                progress.advance(task)
        else:
            with ProcessPoolExecutor(max_workers=args.jobs) as pool:
                for res in pool.map(run_case, cases, chunksize=1):
                    results.append(res)
                    progress.advance(task)
    rows = summarize(results) if results else []
    rows.sort(
        key=lambda r: (
            r["label"] != "grid",
            r["label"],
            r["m"] * r["n"],
            r["error"],
            str(r["prior"]),
            r["mode"],
            r["answer"],
            r["estimator"],
        )
    )
    from swarm_alloc.learning.audit import audit_power

    audit = audit_power(3, 4, trials=100 if args.quick else 300, seed=0)
    speed = choose_observe_seconds() if "speed" in parts else None
    drawn = args.png and any(r["label"] == "grid" for r in rows)
    if drawn:
        plot_curves(rows, args.png)
    floor = None
    if "floor" in parts:
        from swarm_alloc.bench.learning_floor import run_floor_part

        floor = run_floor_part(args, sizes)
    replays = None
    if "replays" in parts:
        from swarm_alloc.bench.learning_replays import run_replays_part

        replays = run_replays_part(args)
    if args.json:
        out = {"rows": rows, "audit_3x4": audit, "speed_5x10": speed}
        if floor is not None:
            out["floor"] = floor
        if replays is not None:
            out["replays"] = replays
        print(json.dumps(out, allow_nan=False))
    else:
        protocol_rows = [r for r in rows if r["label"] != "answers"]
        if protocol_rows:
            print(format_table(protocol_rows))
        if "answers" in parts:
            from swarm_alloc.bench.learning_answers import format_answers_table

            print("\nanswer kinds (experiment mode, ε 0.1, no prior; floor: DESIGN §5, one-bit answers at ε):")
            print(format_answers_table(rows))
        if floor is not None:
            from swarm_alloc.bench.learning_floor import format_floor

            print("\n" + format_floor(floor))
        if replays is not None:
            from swarm_alloc.bench.learning_replays import format_replays

            print("\n" + format_replays(replays))
        print("\nsupervisor's audit at 3×4 (share flagged within k ratings; honest = type I/II 0.1):")
        for kind, shares in audit.items():
            print(f"  {kind:9s} " + "  ".join(f"k={k}: {100 * v:5.1f} %" for k, v in shares.items()))
        if speed is not None:
            print(
                f"\nbayes at 5×10, choose over 30 candidates + observe: median {speed['median']:.3f} s, "
                f"p90 {speed['p90']:.3f} s, max {speed['max']:.3f} s (wall time, load-dependent)"
            )
        if drawn:
            print(f"\nfigure: {args.png}")
    return 0 if all(math.isfinite(sum(r["curve"])) for r in rows) else 1
