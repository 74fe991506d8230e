"""``bench learning --parts replays``: the built-in missions flown end to end, learning judged on the station.

Each of the missions demo, survey-10 and drift is replayed (:func:`swarm_alloc.station.replay.run_replay`: the
lockstep fleet, the station, the mission's simulated operator; no console, no progress output, its out dir a
temporary folder) for ``--seeds`` seeds (the mission's own seed and the next ones; default 10, quick 2), once with
each estimator of :data:`REPLAY_ESTIMATORS` — the mission's own first — (``learning.estimator`` overridden as a
study does, :mod:`swarm_alloc.study.overrides`; the mission's ``learning.options`` dropped for another
estimator), in ``--jobs`` processes.  From each ``report.json``, per cycle: ``regret`` (held-out, the estimate the
cycle planned with), ``plan_regret`` (the flown plan's own), ``units_planned`` and ``coincidence``.

Per mission × estimator (means over seeds; ``own``: the mission file's estimator)::

    prior      held-out regret of cycle 0 (the prior's)
    final      held-out regret of the last cycle
    flown      mean flown-plan regret, weighted by units planned
    worst      the worst held-out regret on the way
    coin       final coincidence

and the issue's three checks, per seed (the column says how many seeds pass; "pass" only if all do)::

    final ≤ ½ prior        flown ≤ prior        worst ≤ 1.25 × prior

The figure (``--png``, beside the protocol's: ``NAME-replays.png``) draws the held-out regret by cycle, the mean
over seeds, per estimator and mission, with DESIGN §5's information floor (one-bit answers at the operator's
flip rate) marked where the protocol defines one for the mission's size.
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

MISSIONS = ("demo", "survey-10", "drift")
#: the estimators every mission is flown with: the two posterior learners and the seed paper's
REPLAY_ESTIMATORS = ("bayes", "gaussian", "seed")
#: rounding slack of the checks (regret shares)
_SLACK = 1e-12
#: the issue's checks: name → (what it says, test on one seed's figures)
CHECKS: dict[str, tuple[str, Callable[[dict[str, float]], bool]]] = {
    "halved": ("final ≤ ½ prior", lambda f: f["final"] <= 0.5 * f["prior"] + _SLACK),
    "flown": ("flown ≤ prior", lambda f: f["flown"] <= f["prior"] + _SLACK),
    "bounded": ("worst ≤ 1.25 × prior", lambda f: f["worst"] <= 1.25 * f["prior"] + _SLACK),
}


@dataclass(frozen=True)
class ReplayTask:
    """One replay: a built-in mission (or a mission file) flown with ``estimator`` and ``seed``."""

    mission: str
    estimator: str
    seed: int
    duration: float | None = None
    #: ``estimator`` is the mission file's own
    own: bool = False


def mission_text(mission: str, estimator: str) -> str:
    """The mission's TOML text with ``learning.estimator`` set (and, for another estimator than the mission's
    own, ``learning.options`` emptied: they are the mission estimator's)."""
    import tomllib

    import tomli_w

    from swarm_alloc.mission import find_mission, parse_mission
    from swarm_alloc.study.overrides import apply_overrides

    path = find_mission(mission)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    overrides: dict[str, Any] = {"learning.estimator": estimator}
    if data.get("learning", {}).get("estimator", "bayes") != estimator:
        overrides["learning.options"] = {}
    text: str = tomli_w.dumps(apply_overrides(data, overrides))
    parse_mission(text, f"{mission} with learning.estimator = {estimator}")
    return text


def run_task(task: ReplayTask) -> dict[str, Any]:
    """Replay one task in a temporary folder; its per-cycle figures (report.json's) and the mission's size."""
    from swarm_alloc.station.replay import run_replay

    with tempfile.TemporaryDirectory(prefix="bench-learning-replay-") as tmp:
        folder = Path(tmp)
        path = folder / "mission.toml"
        path.write_text(mission_text(task.mission, task.estimator), encoding="utf-8")
        result = run_replay(str(path), seed=task.seed, out_dir=folder / "out", duration=task.duration,
                            progress=False)
        report = result.report
    cycles = report["cycles"]
    return {
        "task": asdict(task),
        "m": report["mission"]["m"],
        "n": report["mission"]["n"],
        "estimator": report["mission"]["estimator"],
        "regret": [c.get("regret") for c in cycles],
        "plan_regret": [c.get("plan_regret") for c in cycles],
        "units_planned": [int(c.get("units_planned") or 0) for c in cycles],
        "coincidence": [c.get("coincidence") for c in cycles],
    }


def figures(run: dict[str, Any]) -> dict[str, float] | None:
    """One replay's prior / final / flown / worst regret and final coincidence (None: no scored cycle)."""
    regret = [float(r) for r in run["regret"] if r is not None]
    if not regret:
        return None
    flown = [(float(p), u) for p, u in zip(run["plan_regret"], run["units_planned"], strict=True)
             if p is not None and u > 0]
    units = sum(u for _p, u in flown)
    coincidence = [float(c) for c in run["coincidence"] if c is not None]
    return {
        "prior": regret[0],
        "final": regret[-1],
        "flown": sum(p * u for p, u in flown) / units if units else float("nan"),
        "worst": max(regret),
        "coincidence": coincidence[-1] if coincidence else float("nan"),
    }


def summarize_replays(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per mission × estimator: seed means of the figures, the checks' pass counts, the mean regret curve."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for run in runs:
        groups.setdefault((run["task"]["mission"], run["task"]["estimator"]), []).append(run)
    rows = []
    for (mission, estimator), group in groups.items():
        scored = [(run, f) for run in group if (f := figures(run)) is not None]
        row: dict[str, Any] = {"mission": mission, "estimator": estimator, "m": group[0]["m"], "n": group[0]["n"],
                               "seeds": len(group), "scored": len(scored),
                               "own": bool(group[0]["task"].get("own", False))}
        for key in ("prior", "final", "flown", "worst", "coincidence"):
            values = [f[key] for _run, f in scored if np.isfinite(f[key])]
            row[key] = float(np.mean(values)) if values else None
        for name, (_text, test) in CHECKS.items():
            row[f"{name}_passed"] = sum(bool(test(f)) for _run, f in scored)
        length = max((len(run["regret"]) for run in group), default=0)
        curve = []
        for k in range(length):
            at_k = [run["regret"][k] for run in group if k < len(run["regret"])]
            values = [float(v) for v in at_k if v is not None]
            curve.append(float(np.mean(values)) if values else None)
        row["curve"] = curve
        rows.append(row)
    rows.sort(key=lambda r: (MISSIONS.index(r["mission"]) if r["mission"] in MISSIONS else len(MISSIONS),
                             r["mission"], not r["own"], REPLAY_ESTIMATORS.index(r["estimator"])
                             if r["estimator"] in REPLAY_ESTIMATORS else 9))
    return rows


def format_replays(result: dict[str, Any]) -> str:
    """The part's table (markdown), regrets in %."""

    def pct(v: Any) -> str:
        return "–" if v is None else f"{100 * v:.2f}"

    head = ["mission", "m×n", "est", "seeds", "prior %", "final %", "flown %", "worst %", "coin",
            *(text for text, _test in CHECKS.values())]
    lines = [f"replays of the built-in missions ({result['duration']}); regret held out unless 'flown':",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result["rows"]:
        checks = []
        for name in CHECKS:
            passed = r[f"{name}_passed"]
            checks.append(f"{'pass' if r['scored'] and passed == r['scored'] else 'fail'} ({passed}/{r['scored']})")
        coin = "–" if r["coincidence"] is None else f"{r['coincidence']:.3f}"
        estimator = f"{r['estimator']} (own)" if r.get("own") else r["estimator"]
        lines.append("| " + " | ".join([r["mission"], f"{r['m']}×{r['n']}", estimator, str(r["seeds"]),
                                         pct(r["prior"]), pct(r["final"]), pct(r["flown"]), pct(r["worst"]), coin,
                                         *checks]) + " |")
    if result.get("figure"):
        lines.append(f"\nfigure: {result['figure']}")
    return "\n".join(lines)


def plot_replays(rows: list[dict[str, Any]], path: str, floors: dict[str, int | None]) -> None:
    """Held-out regret by cycle (seed mean) per estimator, one panel per mission; the information floor (in
    cycles: one answer per cycle) as a dotted line where DESIGN §5 defines one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    missions = list(dict.fromkeys(r["mission"] for r in rows))
    fig, axes = plt.subplots(len(missions) or 1, 1, figsize=(8, 3.2 * max(1, len(missions))), squeeze=False)
    for ax, mission in zip(axes[:, 0], missions, strict=False):
        for r in (r for r in rows if r["mission"] == mission):
            x = [k for k, v in enumerate(r["curve"]) if v is not None]
            ax.plot(x, [100 * r["curve"][k] for k in x], label=f"{r['estimator']} ({r['seeds']} seeds)")
        floor = floors.get(mission)
        m, n = next((r["m"], r["n"]) for r in rows if r["mission"] == mission)
        if floor is not None:
            ax.axvline(floor, color="grey", lw=0.8, ls=":", label=f"information floor ({floor} answers)")
        ax.set_title(f"{mission} ({m}×{n})" + ("" if floor is not None else ": no DESIGN §5 floor for this size"))
        ax.set_ylabel("held-out regret (%)")
        ax.legend(loc="upper right")
    axes[-1, 0].set_xlabel("decision cycle")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def mission_floor(mission: str, m: int, n: int) -> int | None:
    """DESIGN §5's floor in one-bit answers for the mission's size at its operator's flip rate (None: none)."""
    from swarm_alloc.bench.learning_answers import floor_answers
    from swarm_alloc.station.session import resolve_mission

    spec = resolve_mission(mission).operator
    return floor_answers(m, n, max(float(spec.type_i), float(spec.type_ii)))


def build_tasks(missions: tuple[str, ...], seeds: int, duration: float | None) -> list[ReplayTask]:
    """Every mission × estimator × seed (the mission's own seed and the next ``seeds − 1``), the mission's own
    estimator first."""
    from swarm_alloc.station.session import resolve_mission

    tasks: list[ReplayTask] = []
    for mission in missions:
        spec = resolve_mission(mission)
        first, own = int(spec.seed), str(spec.learning.estimator)
        for estimator in sorted(REPLAY_ESTIMATORS, key=lambda e: e != own):
            tasks.extend(ReplayTask(mission, estimator, first + k, duration, own=estimator == own)
                         for k in range(seeds))
    return tasks


def run_replays_part(
    args: argparse.Namespace, runner: Callable[[ReplayTask], dict[str, Any]] = run_task
) -> dict[str, Any]:
    """Run the part for the command's arguments (``--missions``, ``--seeds``, ``--quick``, ``--duration``,
    ``--jobs``, ``--png``): the rows with their mean curves, and where the figure went.  ``runner`` replays one
    task (another one than :func:`run_task` runs in this process, one task after the other)."""
    from swarm_alloc.errors import InvalidProblemError

    missions = tuple(m.strip() for m in (getattr(args, "missions", None) or ",".join(MISSIONS)).split(",") if m.strip())
    if not missions:
        raise InvalidProblemError("--missions: expected a comma-separated list of missions")
    duration = getattr(args, "duration", None)
    if duration is not None and not duration > 0:
        raise InvalidProblemError(f"--duration: expected seconds > 0, got {duration!r}")
    seeds = args.seeds or (2 if args.quick else 10)
    tasks = build_tasks(missions, seeds, duration)
    if args.jobs <= 1 or runner is not run_task:
        runs = [runner(task) for task in tasks]
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            runs = list(pool.map(runner, tasks, chunksize=1))
    rows = summarize_replays(runs)
    floors = {r["mission"]: mission_floor(r["mission"], r["m"], r["n"]) for r in rows}
    figure = None
    if args.png:
        stem = Path(args.png)
        figure = str(stem.with_name(f"{stem.stem}-replays{stem.suffix or '.png'}"))
        plot_replays(rows, figure, floors)
    for row in rows:
        row["floor_answers"] = floors[row["mission"]]
    return {
        "duration": "full missions" if duration is None else f"first {duration:g} s of each mission",
        "rows": rows,
        "figure": figure,
    }
