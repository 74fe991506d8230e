"""``swarm-alloc bench tp``: the direct TP solver beside its peers, on the same seeded instances, in one process.

Workloads (all maximizations, C uniform on [0, 10]):

- **cold**: a_i uniform on {1, …, 9} (redrawn until Σa ≥ n), b a uniformly random composition of Σa into n
  positive parts (DESIGN §5); sizes 3×4 … 1000×1000.
- **assignment**: every a_i = b_j = 1, n×n.
- **re-solve**: the adaptive loop's case — a sequence of situations, each moving every a_i and b_j of the one
  before by a uniform ±5 % (rounded, ≥ 1; amounts start uniform on {50, …, 150} so that 5 % is a real change),
  then rebalanced by adding the difference in single units to random entries of the smaller side.

Ours: ``solve_transport`` with ``auto`` and each method, and the warm-started ``TransportSolver``.  Peers: POT
``ot.emd`` called directly (cold, and warm from the previous potentials for the re-solve), OR-Tools
``SimpleMinCostFlow`` (integer costs: values × 10⁶, rounded), HiGHS on the LP (highspy, presolve off, the same
LP build as our ``highs`` method), scipy ``linprog`` (HiGHS with its defaults, sparse constraints) and, for
assignments, scipy ``linear_sum_assignment``.  Each timed call includes building the solver's input from
(C, a, b) and reading its flows back.  A solver is skipped at a size when its projected time for one call (from
the size before, scaled by the growth in cells) exceeds ``--max-seconds``.

- **learner batch**: the learners' inner loop — :data:`BATCH_VALUES` value matrices (posterior draws) on one field
  situation (m classes × n drones, a few drones idle), each solved as the whole decision (the extended problem:
  a dummy row and column worth 0, :mod:`swarm_alloc.tp.extended`). Ours: ``whole_plans`` (the batch),
  ``whole_plan`` one at a time, ``solve_transport`` on the extended problem (with its checks); the peer: POT
  ``ot.emd`` on the extended problem's live rows and columns. Reported per plan.
- **assignment ÷ scipy (the goal)**: issue 14's figure — ``solve_transport`` (``auto``) against scipy
  ``linear_sum_assignment`` on n×n all-ones problems, minimize and maximize, every call on arrays no call has
  seen before (each solver its own copies), batches interleaved; the ratio of the medians beside the goal ≤ 1.1.

Reported: per workload, size and solver the median time of one call over instances × repeats, and its ratio
to the fastest peer; every exact solver's objective is checked against the best found (``WRONG`` otherwise).
Fictitious play reports its relative gap (rigorous bound) and the raw game solution's infeasibility.
The machine is shared: the figures are noisy, compare ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

DEFAULT_SIZES = "3x4,10x10,100x100,300x300,1000x1000"
DEFAULT_ASSIGNMENT_SIZES = "10,100,300,1000"
DEFAULT_RESOLVE_SIZES = "10x10,100x100,300x300,1000x1000"
DEFAULT_GOAL_SIZES = "10,100,1000"
DEFAULT_BATCH_SIZES = "3x5,4x10"
#: value matrices per situation in the learner batch (the planning estimate's posterior draws)
BATCH_VALUES = 32
BATCH_WORKLOAD = f"learner batch ({BATCH_VALUES} values on one situation, whole decision)"
#: issue 14: an assignment by ``solve_transport`` takes at most this many times scipy's ``linear_sum_assignment``
ASSIGNMENT_GOAL = 1.1
GOAL_WORKLOAD = "assignment ÷ scipy (fresh arrays)"
#: OR-Tools needs integer costs
ORTOOLS_SCALE = 1e6


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sizes", default=DEFAULT_SIZES, help=f"cold sizes, m×n (default {DEFAULT_SIZES})")
    parser.add_argument(
        "--assignment-sizes", default=DEFAULT_ASSIGNMENT_SIZES, help="assignment sizes n (''=none; default %(default)s)"
    )
    parser.add_argument(
        "--resolve-sizes", default=DEFAULT_RESOLVE_SIZES, help="re-solve sizes (''=none; default %(default)s)"
    )
    parser.add_argument(
        "--goal-sizes", default=DEFAULT_GOAL_SIZES, help="assignment-goal sizes n (''=none; default %(default)s)"
    )
    parser.add_argument(
        "--batch-sizes", default=DEFAULT_BATCH_SIZES, help="learner-batch sizes (''=none; default %(default)s)"
    )
    parser.add_argument("--instances", type=int, default=0, help="instances per size (default: by size)")
    parser.add_argument("--repeats", type=int, default=0, help="timed repeats per instance (default: by size)")
    parser.add_argument("--resolves", type=int, default=10, help="re-solves per sequence (default %(default)s)")
    parser.add_argument(
        "--max-seconds", type=float, default=60.0, help="skip a solver whose one call would exceed this"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the instances (default %(default)s)")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")


@dataclass
class Result:
    """One solver on one workload and size."""

    workload: str
    size: str
    solver: str
    ours: bool
    median_s: float | None = None
    samples: int = 0
    ratio_to_fastest_peer: float | None = None
    correct: bool | None = None
    note: str = ""
    extra: dict[str, float] = field(default_factory=dict)


def parse_sizes(text: str, square: bool = False) -> list[tuple[int, int]]:
    from swarm_alloc.errors import InvalidProblemError

    sizes = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        try:
            if square:
                sizes.append((int(part), int(part)))
            else:
                m, n = part.lower().replace("×", "x").split("x")
                sizes.append((int(m), int(n)))
        except ValueError:
            raise InvalidProblemError(f"sizes: expected m×n (or n for assignments), got {part!r}") from None
    return sizes


def environment() -> dict[str, Any]:
    """What the figures depend on: versions, cores, and the machine's load (1-minute average)."""
    import os
    import platform
    from importlib.metadata import PackageNotFoundError, version

    versions = {}
    for package in ("numpy", "scipy", "pot", "highspy", "ortools"):
        try:
            versions[package] = version(package)
        except PackageNotFoundError:
            versions[package] = "not installed"
    return {
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "versions": versions,
    }


def run(args: argparse.Namespace) -> int:
    from importlib.util import find_spec

    from swarm_alloc.errors import SwarmAllocError

    if find_spec("ortools") is None:
        raise SwarmAllocError("bench tp needs the OR-Tools peer: pip install 'swarm-alloc[bench]'")
    before = environment()
    results = run_benchmarks(
        cold_sizes=parse_sizes(args.sizes),
        assignment_sizes=parse_sizes(args.assignment_sizes, square=True),
        resolve_sizes=parse_sizes(args.resolve_sizes),
        goal_sizes=[n for n, _ in parse_sizes(args.goal_sizes, square=True)],
        batch_sizes=parse_sizes(args.batch_sizes),
        instances=args.instances,
        repeats=args.repeats,
        resolves=args.resolves,
        max_seconds=args.max_seconds,
        seed=args.seed,
    )
    before["load_average_1min_after"] = environment()["load_average_1min"]
    if args.json:
        print(json.dumps({"environment": before, "results": [asdict(r) for r in results]}, indent=2))
    else:
        print_results(results, before)
    return 0


# ---------------------------------------------------------------------------------------------------------- work


def cold_instance(rng: Any, m: int, n: int) -> tuple[Any, Any, Any]:
    """DESIGN §5: C ~ U[0, 10]; a ~ U{1..9} until Σa ≥ n; b a random composition of Σa into n positive parts."""
    import numpy as np

    from swarm_alloc.errors import InvalidProblemError

    if 9 * m < n:
        raise InvalidProblemError(f"sizes: {m}×{n} cannot give every drone work (Σa ≤ 9m < n)")
    value = rng.uniform(0.0, 10.0, (m, n))
    while True:
        supply = rng.integers(1, 10, m).astype(float)
        total = int(supply.sum())
        if total >= n:
            break
    cuts = np.sort(rng.choice(np.arange(1, total), n - 1, replace=False)) if n > 1 else np.zeros(0, dtype=int)
    demand = np.diff(np.concatenate([[0], cuts, [total]])).astype(float)
    return value, supply, demand


def resolve_sequence(rng: Any, m: int, n: int, count: int) -> tuple[Any, list[tuple[Any, Any]]]:
    """A value matrix and ``count + 1`` balanced situations, each moved by ±5 % from the one before."""
    import numpy as np

    value = rng.uniform(0.0, 10.0, (m, n))
    supply = rng.integers(50, 151, m).astype(float)
    total = int(supply.sum())
    weights = rng.random(n) + 0.5
    demand = np.maximum(1.0, np.floor(total * weights / weights.sum()))
    situations = [rebalance(rng, supply, demand)]
    for _ in range(count):
        a, b = situations[-1]
        a = np.maximum(1.0, np.rint(a * (1.0 + rng.uniform(-0.05, 0.05, m))))
        b = np.maximum(1.0, np.rint(b * (1.0 + rng.uniform(-0.05, 0.05, n))))
        situations.append(rebalance(rng, a, b))
    return value, situations


def rebalance(rng: Any, supply: Any, demand: Any) -> tuple[Any, Any]:
    """Add the difference of the totals, one unit at a time, to random entries of the smaller side."""
    import numpy as np

    diff = int(supply.sum() - demand.sum())
    supply, demand = supply.copy(), demand.copy()
    if diff > 0:
        demand += np.bincount(rng.integers(0, demand.size, diff), minlength=demand.size)
    elif diff < 0:
        supply += np.bincount(rng.integers(0, supply.size, -diff), minlength=supply.size)
    return supply, demand


# ------------------------------------------------------------------------------------------------------- solvers

Solver = Callable[[Any, Any, Any], tuple[Any, float]]  # (value, a, b) -> (flows, objective in value units)


def ours(method: str, potentials: bool = False) -> Solver:
    from swarm_alloc.tp import solve_transport

    def solve(value: Any, supply: Any, demand: Any) -> tuple[Any, float]:
        plan = solve_transport(value, supply, demand, method=method)
        if potentials:
            _ = plan.row_potentials  # computed on first access for assignments
        return plan.flows, plan.objective

    return solve


# Each peer is made by a factory that imports its library once, as a caller of it would at the top of a module:
# an import statement in the timed call costs ≈ 1 µs (``from package import name`` runs importlib's Python
# fromlist code), which was 10 % of scipy's 10×10 assignment.


def pot_emd_solver() -> Solver:
    import ot

    def pot_emd(value: Any, supply: Any, demand: Any) -> tuple[Any, float]:
        # costs shifted to be non-negative: with −value POT reports some small problems infeasible (and junk)
        flows = ot.emd(supply, demand, value.max() - value, numItermax=10**9)
        return flows, float((flows * value).sum())

    return pot_emd


def ortools_solver() -> Solver:
    import numpy as np
    from ortools.graph.python import min_cost_flow

    def ortools_flow(value: Any, supply: Any, demand: Any) -> tuple[Any, float]:
        m, n = value.shape
        smcf = min_cost_flow.SimpleMinCostFlow()
        tails = np.repeat(np.arange(m, dtype=np.int32), n)
        heads = np.tile(np.arange(m, m + n, dtype=np.int32), m)
        costs = np.rint((value.max() - value) * ORTOOLS_SCALE).astype(np.int64).ravel()
        capacity = np.full(m * n, int(max(supply.max(), demand.max())), dtype=np.int64)
        arcs = smcf.add_arcs_with_capacity_and_unit_cost(tails, heads, capacity, costs)
        smcf.set_nodes_supplies(np.arange(m + n, dtype=np.int32), np.concatenate([supply, -demand]).astype(np.int64))
        status = smcf.solve()
        if status != smcf.OPTIMAL:
            raise RuntimeError(f"OR-Tools: status {status}")
        flows = np.asarray(smcf.flows(arcs)).reshape(m, n)
        return flows, float((flows * value).sum())

    return ortools_flow


def highs_solver() -> Solver:
    import numpy as np

    from swarm_alloc.tp.highs import solve_lp

    def highs_lp(value: Any, supply: Any, demand: Any) -> tuple[Any, float]:
        flows, _, _, _ = solve_lp(np.ascontiguousarray(-value), supply, demand)
        return flows, float((flows * value).sum())

    return highs_lp


def linprog_solver() -> Solver:
    import numpy as np
    from scipy.optimize import linprog
    from scipy.sparse import coo_array

    def scipy_linprog(value: Any, supply: Any, demand: Any) -> tuple[Any, float]:
        m, n = value.shape
        cells = np.arange(m * n)
        rows = np.concatenate([cells // n, m + cells % n])
        a_eq = coo_array((np.ones(2 * m * n), (rows, np.concatenate([cells, cells]))), shape=(m + n, m * n)).tocsr()
        result = linprog(-value.ravel(), A_eq=a_eq, b_eq=np.concatenate([supply, demand]), bounds=(0, None))
        if result.status != 0:
            raise RuntimeError(f"linprog: {result.message}")
        flows = np.asarray(result.x).reshape(m, n)
        return flows, float((flows * value).sum())

    return scipy_linprog


def scipy_assignment_solver() -> Callable[..., tuple[Any, float]]:
    """scipy's ``linear_sum_assignment``, its flows (float (m, n)) and objective: ``solve(value, a, b, maximize)``."""
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    def scipy_assignment(value: Any, supply: Any, demand: Any, maximize: bool = True) -> tuple[Any, float]:
        r, c = linear_sum_assignment(value, maximize=maximize)
        flows = np.zeros(value.shape)
        flows[r, c] = 1.0
        return flows, float(value[r, c].sum())

    return scipy_assignment


COLD_SOLVERS: list[tuple[str, bool, Callable[[], Solver]]] = [
    ("ours: auto", True, lambda: ours("auto")),
    ("ours: network-simplex", True, lambda: ours("network-simplex")),
    ("ours: highs", True, lambda: ours("highs")),
    ("POT ot.emd", False, pot_emd_solver),
    ("OR-Tools min-cost flow", False, ortools_solver),
    ("HiGHS (presolve off)", False, highs_solver),
    ("scipy linprog", False, linprog_solver),
]
ASSIGNMENT_SOLVERS: list[tuple[str, bool, Callable[[], Solver]]] = [
    ("ours: auto", True, lambda: ours("auto")),
    ("ours: auto + potentials", True, lambda: ours("auto", potentials=True)),
    ("ours: network-simplex", True, lambda: ours("network-simplex")),
    ("scipy linear_sum_assignment", False, scipy_assignment_solver),
    ("POT ot.emd", False, pot_emd_solver),
    ("OR-Tools min-cost flow", False, ortools_solver),
]


# ------------------------------------------------------------------------------------------------------- timing


def time_call(solve: Solver, *args: Any, budget_s: float = 0.002) -> tuple[float, tuple[Any, float]]:
    """Seconds per call of ``solve(*args)`` and its result: one call, or, when that is shorter than
    ``budget_s``, a batch lasting about ``budget_s`` (the first call then only warms caches)."""
    start = time.perf_counter()
    result = solve(*args)
    once = time.perf_counter() - start
    if once >= budget_s:
        return once, result
    number = max(1, min(1000, int(budget_s / max(once, 1e-7))))
    start = time.perf_counter()
    for _ in range(number):
        result = solve(*args)
    return (time.perf_counter() - start) / number, result


def default_counts(cells: int, instances: int, repeats: int) -> tuple[int, int]:
    if cells <= 100:
        return instances or 20, repeats or 5
    if cells <= 10_000:
        return instances or 5, repeats or 5
    if cells <= 100_000:
        return instances or 3, repeats or 3
    return instances or 3, repeats or 3


#: a solver stops collecting samples at a size once it has spent this long there (it keeps at least one)
SAMPLE_BUDGET_S = 30.0


def projected(previous: dict[str, tuple[int, float]], name: str, cells: int) -> float:
    """One call's projected time at ``cells`` from the last size's median (growth as cells^1.5 assumed)."""
    if name not in previous:
        return 0.0
    prev_cells, prev_time = previous[name]
    return float(prev_time * (cells / prev_cells) ** 1.5)


def bench_workload(
    workload: str,
    sizes: list[tuple[int, int]],
    solvers: list[tuple[str, bool, Callable[[], Solver]]],
    make: Callable[[Any, int, int], tuple[Any, Any, Any]],
    *,
    instances: int,
    repeats: int,
    max_seconds: float,
    seed: int,
    fictitious_play: bool = False,
) -> list[Result]:
    import numpy as np

    results: list[Result] = []
    previous: dict[str, tuple[int, float]] = {}
    for m, n in sizes:
        cells = m * n
        count, reps = default_counts(cells, instances, repeats)
        rng = np.random.default_rng([seed, m, n, len(workload)])
        problems = [make(rng, m, n) for _ in range(count)]
        size = f"{m}×{n}"
        rows: dict[str, Result] = {}
        times: dict[str, list[float]] = {}
        objectives: dict[str, list[float]] = {}
        active = []
        for name, is_ours, factory in solvers:
            rows[name] = Result(workload, size, name, is_ours)
            guess = projected(previous, name, cells)
            if guess > max_seconds:
                rows[name].note = f"skipped: projected {guess:.0f} s per call > {max_seconds:.0f} s"
                continue
            active.append((name, factory()))
            times[name], objectives[name] = [], []
        spent = dict.fromkeys(times, 0.0)
        for value, supply, demand in problems:
            for rep in range(reps):
                for name, solve in active:  # interleaved, so that noise spreads over every solver alike
                    if rep and spent[name] > SAMPLE_BUDGET_S:
                        continue
                    seconds, (_, objective) = time_call(solve, value, supply, demand)
                    spent[name] += seconds
                    times[name].append(seconds)
                    if rep == 0:
                        objectives[name].append(objective)
        for name, _ in active:
            median = statistics.median(times[name])
            rows[name].median_s = median
            rows[name].samples = len(times[name])
            previous[name] = (cells, median)
        check_objectives(rows, objectives)
        if fictitious_play and cells <= 100:
            rows["ours: fictitious-play"] = fictitious_play_row(workload, size, problems)
        fastest_peer = min((r.median_s for r in rows.values() if not r.ours and r.median_s), default=None)
        for r in rows.values():
            if fastest_peer and r.median_s:
                r.ratio_to_fastest_peer = r.median_s / fastest_peer
        results.extend(rows.values())
    return results


def check_objectives(rows: dict[str, Result], objectives: dict[str, list[float]]) -> None:
    """Mark each exact solver correct iff it reaches the best objective on every instance (OR-Tools: 1e-6)."""
    import numpy as np

    if not objectives:
        return
    stacked = {name: np.asarray(v) for name, v in objectives.items()}
    best = np.max(np.vstack(list(stacked.values())), axis=0)
    for name, values in stacked.items():
        tolerance = 1e-6 if name.startswith("OR-Tools") else 1e-9
        rows[name].correct = bool(np.all(values >= best - tolerance * (1.0 + np.abs(best))))
        if not rows[name].correct:
            rows[name].note = (rows[name].note + " WRONG objective").strip()


def fictitious_play_row(workload: str, size: str, problems: list[tuple[Any, Any, Any]]) -> Result:
    import numpy as np

    from swarm_alloc.tp import solve_transport
    from swarm_alloc.tp.fictitious_play import play_reduced_lpp
    from swarm_alloc.tp.reduced_lpp import reduce_problem

    seconds, gaps, shortfalls, infeasible, iterations = [], [], [], [], []
    for value, supply, demand in problems[:5]:
        start = time.perf_counter()
        plan = solve_transport(value, supply, demand, method="fictitious-play")
        seconds.append(time.perf_counter() - start)
        exact = solve_transport(value, supply, demand).objective
        gaps.append(plan.duality_gap / abs(exact))
        shortfalls.append((exact - plan.objective) / abs(exact))
        iterations.append(plan.iterations)
        reduced = reduce_problem(value, supply, demand)
        infeasible.append(play_reduced_lpp(reduced.c_tilde, reduced.b_ub).infeasibility)
    return Result(
        workload,
        size,
        "ours: fictitious-play",
        True,
        statistics.median(seconds),
        len(seconds),
        correct=None,
        note="approximate (gap_bound, shortfall: relative to the optimum; infeasibility: work units)",
        extra={
            "gap_bound": float(np.median(gaps)),
            "shortfall": float(np.median(shortfalls)),
            "infeasibility": float(np.median(infeasible)),
            "iterations": float(np.median(iterations)),
        },
    )


class Stepper:
    """One re-solve contestant: ``step(a, b)`` solves the next situation (warm ones keep their state)."""

    def __init__(self, step: Callable[[Any, Any], object]) -> None:
        self.step = step


def resolve_steppers(value: Any, first: tuple[Any, Any]) -> dict[str, tuple[bool, Stepper]]:
    """The re-solve contestants, warm ones already started on the ``first`` situation."""
    import ot

    from swarm_alloc.tp import TransportSolver

    solver = TransportSolver(value)
    solver.solve(*first)
    cost = value.max() - value
    _, first_log = ot.emd(*first, cost, numItermax=10**9, log=True)
    state = {"u": first_log["u"], "v": first_log["v"]}

    def pot_warm(a: Any, b: Any) -> object:
        flows, log = ot.emd(a, b, cost, numItermax=10**9, log=True, potentials_init=(state["u"], state["v"]))
        state["u"], state["v"] = log["u"], log["v"]
        return flows

    cold_ours, pot_emd, ortools_flow = ours("auto"), pot_emd_solver(), ortools_solver()
    steppers = {
        "ours: TransportSolver (warm)": (True, Stepper(solver.solve)),
        "ours: solve_transport (cold)": (True, Stepper(lambda a, b: cold_ours(value, a, b))),
        "POT ot.emd (cold)": (False, Stepper(lambda a, b: pot_emd(value, a, b))),
        "POT ot.emd (warm potentials_init)": (False, Stepper(pot_warm)),
    }
    if value.size <= 100_000:
        steppers["OR-Tools min-cost flow (cold)"] = (False, Stepper(lambda a, b: ortools_flow(value, a, b)))
    return steppers


def bench_resolve(
    sizes: list[tuple[int, int]], *, resolves: int, repeats: int, max_seconds: float, seed: int
) -> list[Result]:
    """Warm re-solves (ours, and POT from the previous potentials) against cold solves on the same sequence,
    interleaved situation by situation so that the machine's noise falls on every contestant alike."""
    import numpy as np

    from swarm_alloc.tp import TransportSolver, solve_transport

    results: list[Result] = []
    for m, n in sizes:
        rng = np.random.default_rng([seed, m, n, 99])
        value, situations = resolve_sequence(rng, m, n, resolves)
        size = f"{m}×{n}"
        reps = repeats or (3 if m * n <= 100_000 else 2)
        samples: dict[str, list[float]] = {}
        kinds: dict[str, bool] = {}
        for _ in range(reps):
            steppers = resolve_steppers(value, situations[0])
            for a, b in situations[1:]:
                for name, (is_ours, stepper) in steppers.items():
                    start = time.perf_counter()
                    stepper.step(a, b)
                    samples.setdefault(name, []).append(time.perf_counter() - start)
                    kinds[name] = is_ours
        # the warm solver ends where a cold exact solve of the last situation does
        solver = TransportSolver(value)
        for a, b in situations:
            plan = solver.solve(a, b)
        cold_plan = solve_transport(value, *situations[-1], method="highs" if m * n <= 10_000 else "auto")
        correct = abs(plan.objective - cold_plan.objective) <= 1e-9 * abs(cold_plan.objective)
        rows = [
            Result("re-solve ±5 %", size, name, kinds[name], statistics.median(times), len(times))
            for name, times in samples.items()
        ]
        rows[0].correct = correct
        cold_pot = rows[2].median_s
        fastest_peer = min(r.median_s for r in rows if not r.ours and r.median_s)
        for r in rows:
            if r.median_s:
                r.ratio_to_fastest_peer = r.median_s / fastest_peer
                if cold_pot:
                    r.extra["ratio_to_cold_pot"] = r.median_s / cold_pot
        results.extend(rows)
    return results


def bench_assignment_goal(sizes: list[int], *, seed: int, budget_s: float = 0.6) -> list[Result]:
    """Ours (``auto``) and scipy on n×n all-ones problems, each call on arrays no call has touched, for both senses.

    Per size and sense: fresh instances (C ~ U[0, 10], a = b = ones) in batches of ``k`` calls (a batch lasts
    ≈ 2 ms, at least one call), each solver its own copies made before the timing; batches alternate which
    solver goes first, for about ``budget_s`` of timed calls per solver.  Reported per solver: the median wall
    time of one call over the batches; ours carries ``ratio_to_fastest_peer`` = ours ÷ scipy, judged against the
    goal, and the same ratio of CPU times (this process, all threads: steadier when the machine is shared)."""
    import numpy as np

    from swarm_alloc.tp import solve_transport

    def ours_solve(value: Any, supply: Any, demand: Any, maximize: bool) -> tuple[Any, float]:
        plan = solve_transport(value, supply, demand, maximize=maximize)
        return plan.flows, plan.objective

    scipy_assignment = scipy_assignment_solver()
    results: list[Result] = []
    for n in sizes:
        rng = np.random.default_rng([seed, n, 1414])
        probe = rng.uniform(0.0, 10.0, (n, n))
        start = time.perf_counter()
        scipy_assignment(probe, np.ones(n), np.ones(n))
        once = time.perf_counter() - start
        batch = max(1, min(200, int(0.002 / max(once, 1e-7))))
        batches = max(7, min(60, int(budget_s / max(once * batch, 1e-9))))
        for maximize in (True, False):
            sense = "max" if maximize else "min"
            times: dict[str, list[float]] = {"ours": [], "scipy": []}
            cpu: dict[str, list[float]] = {"ours": [], "scipy": []}
            correct = True
            for k in range(batches):
                values = [rng.uniform(0.0, 10.0, (n, n)) for _ in range(batch)]
                inputs = {name: [(v.copy(), np.ones(n), np.ones(n)) for v in values] for name in times}
                order = ("ours", "scipy") if k % 2 == 0 else ("scipy", "ours")
                objectives: dict[str, list[float]] = {}
                for name in order:
                    solve = ours_solve if name == "ours" else scipy_assignment
                    began, began_cpu = time.perf_counter(), time.process_time()
                    objectives[name] = [solve(v, a, b, maximize)[1] for v, a, b in inputs[name]]
                    cpu[name].append((time.process_time() - began_cpu) / batch)
                    times[name].append((time.perf_counter() - began) / batch)
                best = np.asarray(objectives["scipy"])
                correct = correct and bool(np.allclose(objectives["ours"], best, rtol=1e-12, atol=1e-9))
            ours_s, peer_s = statistics.median(times["ours"]), statistics.median(times["scipy"])
            ratio = ours_s / peer_s
            cpu_ratio = statistics.median(cpu["ours"]) / max(statistics.median(cpu["scipy"]), 1e-12)
            verdict = "meets" if ratio <= ASSIGNMENT_GOAL else "misses"
            size = f"{n}×{n} {sense}"
            results.append(
                Result(
                    GOAL_WORKLOAD,
                    size,
                    "ours: solve_transport (auto)",
                    True,
                    ours_s,
                    batches * batch,
                    ratio,
                    correct,
                    f"goal ≤ {ASSIGNMENT_GOAL:g}: {verdict}",
                    {"cpu_time_ratio": cpu_ratio},
                )
            )
            results.append(
                Result(GOAL_WORKLOAD, size, "scipy linear_sum_assignment", False, peer_s, batches * batch, 1.0, True)
            )
    return results


def bench_learner_batch(sizes: list[tuple[int, int]], *, seed: int, situations: int = 20) -> list[Result]:
    """The learner batch (module docstring): per size, ``situations`` field situations with :data:`BATCH_VALUES`
    values each; every solver takes them in turn (the order alternating), several times; the median seconds per
    plan, ratios to POT, objectives checked against POT's."""
    import numpy as np
    import ot

    from swarm_alloc.learning.protocol import situation
    from swarm_alloc.tp import solve_transport
    from swarm_alloc.tp.extended import extend_matrix, extend_situation, whole_plan, whole_plans

    def batch(values: Any, a: Any, b: Any) -> list[float]:
        return [float((v * x).sum()) for v, x in zip(values, whole_plans(values, a, b), strict=True)]

    def each(values: Any, a: Any, b: Any) -> list[float]:
        return [float((v * whole_plan(v, a, b)).sum()) for v in values]

    def checked(values: Any, a: Any, b: Any) -> list[float]:
        a_ext, b_ext = extend_situation(a, b)
        return [solve_transport(extend_matrix(v), a_ext, b_ext).objective for v in values]

    def pot(values: Any, a: Any, b: Any) -> list[float]:
        a_ext, b_ext = extend_situation(a, b)
        rows, cols = np.flatnonzero(a_ext), np.flatnonzero(b_ext)
        out = []
        for v in values:
            live = extend_matrix(v)[np.ix_(rows, cols)]
            flows = ot.emd(a_ext[rows].astype(float), b_ext[cols].astype(float), live.max() - live)
            out.append(float((flows * live).sum()))
        return out

    solvers = {"ours: whole_plans (batch)": batch, "ours: whole_plan (one at a time)": each,
               "ours: solve_transport (checked)": checked, "POT ot.emd": pot}
    results: list[Result] = []
    for m, n in sizes:
        rng = np.random.default_rng([seed, m, n, 32])
        problems = []
        for _ in range(situations):
            a, b = situation(rng, m, n)
            b = b * (rng.uniform(size=n) > 0.2)  # a few drones idle: zero weights, as in the field
            problems.append((rng.normal(size=(BATCH_VALUES, m, n)), a, b))
        times: dict[str, list[float]] = {name: [] for name in solvers}
        objectives: dict[str, list[float]] = {}
        for k in range(5):
            for name in (list(solvers) if k % 2 == 0 else list(solvers)[::-1]):
                started = time.perf_counter()
                objectives[name] = [o for values, a, b in problems for o in solvers[name](values, a, b)]
                times[name].append((time.perf_counter() - started) / (situations * BATCH_VALUES))
        peer = statistics.median(times["POT ot.emd"])
        best = np.asarray(objectives["POT ot.emd"])
        for name, spent in times.items():
            median = statistics.median(spent)
            correct = bool(np.allclose(objectives[name], best, rtol=1e-9, atol=1e-9))
            results.append(Result(BATCH_WORKLOAD, f"{m}×{n}", name, name.startswith("ours"), median,
                                  situations * BATCH_VALUES * len(spent), median / peer, correct))
    return results


def run_benchmarks(
    *,
    cold_sizes: list[tuple[int, int]],
    assignment_sizes: list[tuple[int, int]],
    resolve_sizes: list[tuple[int, int]],
    goal_sizes: list[int] | None = None,
    batch_sizes: list[tuple[int, int]] | None = None,
    instances: int = 0,
    repeats: int = 0,
    resolves: int = 10,
    max_seconds: float = 60.0,
    seed: int = 0,
) -> list[Result]:
    """Every workload; see the module docstring."""
    import numpy as np

    def ones(rng: Any, m: int, n: int) -> tuple[Any, Any, Any]:
        return rng.uniform(0.0, 10.0, (m, n)), np.ones(m), np.ones(n)

    results = bench_workload(
        "cold",
        cold_sizes,
        COLD_SOLVERS,
        cold_instance,
        instances=instances,
        repeats=repeats,
        max_seconds=max_seconds,
        seed=seed,
        fictitious_play=True,
    )
    results += bench_workload(
        "assignment",
        assignment_sizes,
        ASSIGNMENT_SOLVERS,
        ones,
        instances=instances,
        repeats=repeats,
        max_seconds=max_seconds,
        seed=seed,
    )
    results += bench_resolve(resolve_sizes, resolves=resolves, repeats=repeats, max_seconds=max_seconds, seed=seed)
    results += bench_assignment_goal(goal_sizes or [], seed=seed)
    results += bench_learner_batch(batch_sizes or [], seed=seed)
    return results


# ------------------------------------------------------------------------------------------------------ report


def format_seconds(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.1f} µs"
    if seconds < 1.0:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


def print_results(results: list[Result], env: dict[str, Any] | None = None) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(highlight=False, markup=False, width=max(150, Console().width))
    for workload in dict.fromkeys(r.workload for r in results):
        table = Table(title=f"bench tp — {workload}")
        for header, justify in (("size", "left"), ("solver", "left"), ("median", "right"), ("× fastest peer", "right")):
            table.add_column(header, justify=justify)  # type: ignore[arg-type]
        table.add_column("notes")
        last_size = None
        for r in (r for r in results if r.workload == workload):
            notes = [r.note] if r.note else []
            notes += [f"{k} {v:.3g}" for k, v in r.extra.items()]
            if r.correct:
                notes.insert(0, "optimal")
            if r.correct is False:
                notes.append("WRONG")
            ratio = "–" if r.ratio_to_fastest_peer is None else f"{r.ratio_to_fastest_peer:.2f}"
            table.add_row(
                r.size if r.size != last_size else "",
                r.solver,
                format_seconds(r.median_s),
                ratio,
                "; ".join(notes),
                end_section=False,
            )
            last_size = r.size
        console.print(table)
    console.print("Medians over instances × repeats on a shared machine: noisy; compare ratios within one run.")
    if env:
        versions = ", ".join(f"{k} {v}" for k, v in env["versions"].items())
        console.print(
            f"Python {env['python']}, {env['cpus']} CPUs, load average {env['load_average_1min']:.1f} before and "
            f"{env['load_average_1min_after']:.1f} after; {versions}"
        )
