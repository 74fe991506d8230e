"""``swarm-alloc bench smoothing``: raw against Kalman-smoothed sensed demand, on the same seeded runs.

A run simulates a mission's demand truth (its work units appearing over time, the fleet completing them as a
Poisson process at about the arrival rate, so open work wanders), and every drone's noisy, dropping-out
readings once per sensing period. At each decision instant it compares:

- **raw**: per class, the mean of each sensing drone's latest reading (what a station without a filter sees);
- **smoothed**: :class:`~swarm_alloc.planning.smoothing.DemandSmoother` (the mission's Kalman model) fed every reading
  as it arrives, with the completions as its control input (``stream``), or only the latest readings at
  decision instants (``snapshot``: a station that polls telemetry once per cycle);
- **count**: the same stream through the ``"count"`` model (a posterior over whole units), for comparison.

Scores: RMSE against the truth (units), and the regret of the plans made from each: the plan solved with the
rounded estimate a, fleet capacity b and the operator's true matrix C, flown against the true demand — a class
given more units than it has yields only its true open units (scaled down over its drones) — compared with the
plan made from the true demand: regret = mean over cycles of (L(X*) − L(X̂)) / L(X*).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_alloc.mission import Mission, find_mission, load_mission, work_units
from swarm_alloc.planning.smoothing import DemandSmoother, Reading, raw_levels

#: the estimates compared, in report order
ESTIMATES = ("raw", "snapshot", "stream", "count")


@dataclass(frozen=True)
class DemandTrace:
    """One simulated run: at each decision instant (k,), the truth and each estimate, (k, m) units."""

    times: NDArray[np.float64]
    truth: NDArray[np.float64]
    estimates: dict[str, NDArray[np.float64]]


def simulate_demand(mission: Mission, seed: int, *, model: str | None = None) -> DemandTrace:
    """Simulate one run of ``mission``'s demand truth and readings for ``seed`` (see the module docstring)."""
    rng = np.random.default_rng([seed, 1])
    m = mission.m
    period = mission.sensing.period_s
    steps = math.floor(mission.timing.duration_s / period)
    units = work_units(mission, seed)
    arrivals = np.zeros((steps + 1, m))
    for u in units:
        k = math.ceil(u.appear_s / period)
        if k <= steps:  # units appearing after the (possibly shortened) mission never show up
            arrivals[k, u.class_index] += 1
    # the fleet works off each class at its long-run arrival rate (units per step)
    service = arrivals.sum(axis=0) / max(1, steps)
    every = max(1, round(mission.timing.decision_period_s / period))
    smooth_spec = mission.smoothing

    def smoother(kind: str | None = None) -> DemandSmoother:
        return DemandSmoother(
            m,
            model=kind or model or smooth_spec.model,
            measurement_sigma=max(mission.sensing.noise_sigma, 1e-6),
            process_sigma=smooth_spec.process_sigma,
            gate_sigma=smooth_spec.gate_sigma,
        )

    stream, snapshot, count = smoother(), smoother(), smoother("count")
    latest: dict[tuple[int, int], Reading] = {}
    open_units = np.zeros(m)
    done_since_cycle = np.zeros(m)
    times: list[float] = []
    truth_rows: list[NDArray[np.float64]] = []
    rows: dict[str, list[NDArray[np.float64]]] = {name: [] for name in ESTIMATES}
    senses = [(d.sysid, i) for d in mission.drones for i in d.senses]
    for k in range(steps + 1):
        t = k * period
        open_units += arrivals[k]
        done = np.minimum(open_units, rng.poisson(service))
        open_units -= done
        done_since_cycle += done
        fresh = []
        keep = rng.random(len(senses)) >= mission.sensing.dropout
        noise = rng.normal(0.0, mission.sensing.noise_sigma, len(senses))
        for (sysid, i), kept, e in zip(senses, keep, noise, strict=True):
            if kept:
                reading = Reading(sysid, i, float(open_units[i] + e), t)
                latest[(sysid, i)] = reading
                fresh.append(reading)
        stream.step(t, fresh, done=done.tolist())
        count.step(t, fresh, done=done.tolist())
        if k % every == 0 and k > 0:
            snapshot.step(t, list(latest.values()), done=done_since_cycle.tolist())
            done_since_cycle[:] = 0
            times.append(t)
            truth_rows.append(open_units.copy())
            rows["raw"].append(raw_levels(latest.values(), m))
            rows["snapshot"].append(snapshot.levels())
            rows["stream"].append(stream.levels())
            rows["count"].append(count.levels())
    return DemandTrace(
        np.array(times),
        np.array(truth_rows).reshape(len(times), m),
        {name: np.nan_to_num(np.array(r).reshape(len(times), m), nan=0.0) for name, r in rows.items()},
    )


def rmse(estimate: NDArray[np.float64], truth: NDArray[np.float64]) -> float:
    """Root mean square error over every cycle and class, units."""
    return float(np.sqrt(np.mean((estimate - truth) ** 2)))


def realized_value(value: NDArray[np.float64], flows: NDArray[np.int64], true_supply: NDArray[np.float64]) -> float:
    """L of ``flows`` flown against the true demand: class i yields at most its true open units, the
    shortfall spread over its drones in proportion."""
    planned = flows.sum(axis=1).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(planned > 0, np.minimum(1.0, true_supply / np.maximum(planned, 1.0)), 0.0)
    return float(np.sum(value * flows * scale[:, None]))


def plan_regret(
    value: NDArray[np.float64], truth: NDArray[np.float64], estimate: NDArray[np.float64], capacity: NDArray[np.int64]
) -> float:
    """Mean over cycles of (L(X*) − L(X̂)) / L(X*): plans from the rounded ``estimate`` (k, m) against the
    plans from the true demand, with drone capacities ``capacity`` (n,) and the true matrix ``value``."""
    from swarm_alloc.tp import solve_transport

    regrets = []
    for true_row, est_row in zip(truth, estimate, strict=True):
        a_true = np.rint(true_row).astype(np.int64)
        a_est = np.rint(np.maximum(est_row, 0.0)).astype(np.int64)
        best = solve_transport(value, a_true, capacity).objective
        if best <= 0:
            continue
        made = solve_transport(value, a_est, capacity).flows
        regrets.append((best - realized_value(value, made, true_row)) / best)
    return float(np.mean(regrets)) if regrets else 0.0


def fleet_capacity(mission: Mission) -> NDArray[np.int64]:
    """b for the regret: each drone takes one sortie of ``max_units_per_drone`` units (4 if uncapped)."""
    per = mission.situation.max_units_per_drone or 4
    return np.full(mission.n, per, dtype=np.int64)


def compare(mission: Mission, seeds: list[int], *, model: str | None = None) -> dict[str, Any]:
    """RMSE and regret of each estimate over the seeded runs (same runs for every estimate)."""
    from swarm_alloc.learning.value_model import operator_truth

    value = operator_truth(mission).matrix
    capacity = fleet_capacity(mission)
    per_seed: dict[str, dict[str, list[float]]] = {name: {"rmse": [], "regret": []} for name in ESTIMATES}
    for seed in seeds:
        trace = simulate_demand(mission, seed, model=model)
        for name in ESTIMATES:
            per_seed[name]["rmse"].append(rmse(trace.estimates[name], trace.truth))
            per_seed[name]["regret"].append(plan_regret(value, trace.truth, trace.estimates[name], capacity))
    summary: dict[str, Any] = {
        "mission": mission.name,
        "model": model or mission.smoothing.model,
        "noise_sigma": mission.sensing.noise_sigma,
        "dropout": mission.sensing.dropout,
        "seeds": seeds,
        "estimates": {},
    }
    raw_rmse = float(np.mean(per_seed["raw"]["rmse"]))
    for name in ESTIMATES:
        mean_rmse = float(np.mean(per_seed[name]["rmse"]))
        summary["estimates"][name] = {
            "rmse": mean_rmse,
            "rmse_reduction": 1.0 - mean_rmse / raw_rmse if raw_rmse > 0 else 0.0,
            "regret": float(np.mean(per_seed[name]["regret"])),
            "rmse_per_seed": per_seed[name]["rmse"],
            "regret_per_seed": per_seed[name]["regret"],
        }
    return summary


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mission", default="demo", help="mission file or built-in name (default: demo)")
    parser.add_argument("--seeds", type=int, default=10, help="number of seeded runs (default: 10)")
    parser.add_argument("--first-seed", type=int, default=0, help="the first seed (default: 0)")
    parser.add_argument("--model", choices=("level", "trend", "count"), help="smoothing model (default: the mission's)")
    parser.add_argument("--noise", type=float, help="override the sensors' noise σ (units)")
    parser.add_argument("--dropout", type=float, help="override the readings' dropout probability")
    parser.add_argument("--duration", type=float, help="override the mission duration (s)")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")


def run(args: argparse.Namespace) -> int:
    mission = load_mission(find_mission(args.mission))
    sensing = replace(
        mission.sensing,
        **{k: v for k, v in (("noise_sigma", args.noise), ("dropout", args.dropout)) if v is not None},
    )
    timing = mission.timing if args.duration is None else replace(mission.timing, duration_s=args.duration)
    mission = replace(mission, sensing=sensing, timing=timing)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    summary = compare(mission, seeds, model=args.model)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"sensed demand, {mission.name}: σ = {sensing.noise_sigma:g} units, dropout {sensing.dropout:g}, "
        f"model {summary['model']}, {len(seeds)} seeds × {mission.timing.cycles} cycles"
    )
    for column in ("estimate", "RMSE (units)", "vs raw", "plan regret"):
        table.add_column(column, justify="right" if column != "estimate" else "left")
    labels = {
        "raw": "raw (mean of latest readings)",
        "snapshot": f"{summary['model']}, latest readings per cycle",
        "stream": f"{summary['model']}, every reading",
        "count": "count model, every reading",
    }
    for name in ESTIMATES:
        e = summary["estimates"][name]
        change = "—" if name == "raw" else f"{-100 * e['rmse_reduction']:+.0f} %"
        table.add_row(labels[name], f"{e['rmse']:.3f}", change, f"{100 * e['regret']:.2f} %")
    Console().print(table)
    return 0
