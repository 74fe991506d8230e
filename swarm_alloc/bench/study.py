"""``swarm-alloc bench study``: how studies scale on this machine, and what a task costs to ship.

The same N replays (one mission, seeds 1…N, the first ``--duration`` s of mission time) are run four ways:
one after another in one process (:func:`swarm_alloc.study.task.run_task` in a loop — no Dask at all), as a
study on a Dask ``LocalCluster`` with 1 worker and with 2 workers (``--workers``), one thread and one replay at a
time per worker, numerical libraries on one thread, no Dask profiler — the cluster a study makes
(:func:`swarm_alloc.study.runner.local_cluster`) — and, the control that tells Dask from the machine, on a pool of
2 plain processes (``--processes``: the same tasks, one at a time per process, longest first, no Dask). The
loop's process and the plain ones are fresh, started as a worker is (spawned, with
:data:`~swarm_alloc.study.runner.WORKER_ENV`; their replays' fleets inherit it): the same code in the same
settings, and no Dask scheduler's threads beside them (this process hosts the clusters' schedulers).

What is timed, so that the speed-up is the replays' alone:

- the clusters are started, and this process and every worker run one short warm-up replay (imports, first
  calls), before any timing: start-up is reported apart, never inside a way's wall time;
- the ways run in ``--rounds`` rounds, each round every way once, in an order rotated from round to round,
  so that a change of the machine's load falls on every way alike; a way's wall time runs from the first task
  submitted to the last result saved (the tables and the summary, written after, are reported apart);
- the speed-up of a way is, per round, the loop's wall time over the way's; reported: the median over the
  rounds (and each round's).

Whether a shortfall is the machine's or the runner's: a way's speed-up is exactly the product of two factors,

    speed-up = (replay cores of the way ÷ the loop's)  ×  (replay CPU s of the loop ÷ the way's)
               ``cpu_share``                               ``cpu_efficiency``

the CPU the way's replays got (what the load leaves, and what the way can use) and how much CPU its replays
needed (a runner that adds work to each replay shows there, below 1). ``workers_busy`` is the share of the
workers' time (wall × workers) spent inside replays (per-task overhead, shipping and a tail where a worker waits
show there, below 1); ``saturated``: the machine's cores were all busy during the way (ours and the others'
≥ :data:`SATURATED` of them), so that the ways competed with other processes for CPU and the speed-up says
how the machine was shared rather than how the runner scales.

Beside the times, what makes them trustworthy or not: the replays' CPU seconds (station and fleet, as each
worker measured them), the cores they kept busy, and the cores busy *outside* them on the machine during the
way (other processes, plus the client and scheduler) — a shared machine shows there.  Then the cost of
shipping a task: the pickled size of a task (the mission text rides along) and of its result (the compact
report; the full report for a remote worker), and the round trip of a task that does nothing, and of one that
carries a task and returns a result-sized answer, through the scheduler.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import pickle
import statistics
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, wait
from contextlib import contextmanager
from pathlib import Path
from typing import Any

#: issue 14: two local workers run the replays at least this many times as fast as one process
SPEEDUP_GOAL = 1.8
#: mission time (s) of the warm-up replay each process runs before the timing
WARM_UP_S = 10.0
#: cores busy outside the replays above which a way's figure is flagged as taken on a busy machine
BUSY_CORES = 0.3
#: share of the machine's cores busy (ours and the others') from which a way ran on a saturated machine
SATURATED = 0.9


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mission", default="demo", help="the mission to replay (default demo)")
    parser.add_argument("--replays", type=int, default=6, metavar="N", help="replays per way and round (6)")
    parser.add_argument("--duration", type=float, default=120.0, metavar="S", help="mission time per replay, s (120)")
    parser.add_argument("--workers", default="1,2", metavar="LIST", help="LocalCluster sizes to try (1,2)")
    parser.add_argument(
        "--processes",
        default="2",
        metavar="LIST",
        help="plain process pools to try, no Dask: the control of the workers' figure (2; '' none)",
    )
    parser.add_argument("--rounds", type=int, default=3, metavar="R", help="rounds of every way, interleaved (3)")
    parser.add_argument("--round-trips", type=int, default=40, metavar="K", help="no-op tasks timed (40)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _warm() -> None:
    import swarm_alloc.station.replay
    import swarm_alloc.station.report
    import swarm_alloc.study.task  # noqa: F401


def _warm_replay(task: Any, folder: str) -> bool:
    """Run one (short) replay in this process, into ``folder``/<pid>: its imports and first calls then happen
    outside the timing."""
    import os

    from swarm_alloc.study.task import run_task

    _warm()
    outcome = run_task(task, str(Path(folder) / str(os.getpid())))
    if not outcome["ok"]:
        raise RuntimeError(f"the warm-up replay of the benchmark failed: {outcome['error']}")
    return True


def _noop(x: int) -> int:
    return x


def _echo(spec: Any, answer: dict[str, Any]) -> dict[str, Any]:
    return answer


class _Machine:
    """Busy CPU seconds of the whole machine (all cores) and of this process, between ``start`` and ``stop``."""

    def __init__(self) -> None:
        self.busy_s = 0.0
        self.own_s = 0.0

    @staticmethod
    def _read() -> tuple[float, float]:
        import psutil  # type: ignore[import-untyped]

        times = psutil.cpu_times()  # guest time is counted in user time already
        idle = times.idle + getattr(times, "iowait", 0.0) + getattr(times, "guest", 0.0)
        own = psutil.Process().cpu_times()
        return sum(times) - idle - getattr(times, "guest_nice", 0.0), own.user + own.system

    def start(self) -> None:
        self._busy0, self._own0 = self._read()

    def stop(self) -> None:
        busy, own = self._read()
        self.busy_s, self.own_s = busy - self._busy0, own - self._own0


def _figures(
    way: str, wall: float, outcomes: list[tuple[float | None, float | None]], machine: _Machine, workers: int
) -> dict[str, Any]:
    """One way's figures in one round from its replays' (CPU s, wall s): wall time, replays per minute, CPU and
    cores (ours and the others'), the workers' busy share and whether the machine was saturated."""
    replay_cpu = sum(c for c, _ in outcomes if c is not None)
    inside = sum(w for _, w in outcomes if w is not None)
    cores = os.cpu_count() or 1
    return {
        "way": way,
        "wall_s": wall,
        "per_min": 60.0 * len(outcomes) / wall,
        "replay_cpu_s_mean": replay_cpu / max(1, len(outcomes)),
        "replay_cores": replay_cpu / wall,
        "other_cores": max(0.0, machine.busy_s - replay_cpu - machine.own_s) / wall,
        "machine_cores": machine.busy_s / wall,
        "workers_busy": inside / (wall * workers),
        "saturated": machine.busy_s / wall >= SATURATED * cores,
    }


def _loop(tasks: list[Any], root: str) -> list[dict[str, Any]]:
    """The loop way, in the loop's process: every task with :func:`~swarm_alloc.study.task.run_task`, in order."""
    from swarm_alloc.study.task import run_task

    return [run_task(task, str(Path(root) / task.folder)) for task in tasks]


def _process_settings() -> tuple[int, str | None]:
    """(process id, OPENBLAS_NUM_THREADS) of the process this runs in."""
    return os.getpid(), os.environ.get("OPENBLAS_NUM_THREADS")


@contextmanager
def _environ(values: dict[str, str]) -> Iterator[None]:
    """This process's environment with ``values`` set, for a child started meanwhile; restored after."""
    saved = {name: os.environ.get(name) for name in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def loop_process(processes: int = 1) -> ProcessPoolExecutor:
    """The loop's process (or a pool of ``processes`` plain processes): spawned as a LocalCluster's worker is (a
    fresh interpreter, numerical libraries on one thread: :data:`~swarm_alloc.study.runner.WORKER_ENV`, which
    their replays' fleets inherit), started before it returns."""
    from swarm_alloc.study.runner import WORKER_ENV

    with _environ(WORKER_ENV):
        pool = ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn"))
        try:
            pool.submit(_warm).result()  # the processes start now, while the environment holds
        except BaseException:
            pool.shutdown(cancel_futures=True)
            raise
    return pool


def _run_processes(study: Any, root: Path, pool: ProcessPoolExecutor, count: int) -> dict[str, Any]:
    """The control way: the tasks on ``count`` plain processes (one task each at a time, longest first), no Dask."""
    from swarm_alloc.study.runner import longest_first

    machine = _Machine()
    machine.start()
    started = time.perf_counter()
    futures = [pool.submit(_loop, [task], str(root)) for task in longest_first(list(study.tasks))]
    outcomes = [o for future in futures for o in future.result()]
    wall = time.perf_counter() - started
    machine.stop()
    if not all(o["ok"] for o in outcomes):
        bad = next(o for o in outcomes if not o["ok"])
        raise RuntimeError(f"a replay of the benchmark failed: {bad['error']}")
    return _figures(f"processes-{count}", wall, [(o["cpu_s"], o["wall_s"]) for o in outcomes], machine, count)


def _run_loop(study: Any, root: Path, pool: ProcessPoolExecutor) -> dict[str, Any]:
    machine = _Machine()
    machine.start()
    started = time.perf_counter()
    outcomes = pool.submit(_loop, list(study.tasks), str(root)).result()
    wall = time.perf_counter() - started
    machine.stop()
    if not all(o["ok"] for o in outcomes):
        bad = next(o for o in outcomes if not o["ok"])
        raise RuntimeError(f"a replay of the benchmark failed: {bad['error']}")
    figures = _figures("loop", wall, [(o["cpu_s"], o["wall_s"]) for o in outcomes], machine, 1)
    figures["replay_s_mean"] = statistics.fmean(o["wall_s"] for o in outcomes)
    figures["compact"] = outcomes[0]
    return figures


def _run_cluster(study: Any, root: Path, client: Any, count: int) -> dict[str, Any]:
    from swarm_alloc.study import run_study

    outcomes: list[Any] = []
    stamps: list[float] = []

    def saved(outcome: Any) -> None:
        stamps.append(time.perf_counter())
        outcomes.append(outcome)

    machine = _Machine()
    machine.start()
    started = time.perf_counter()
    result = run_study(study, root, client=client, on_outcome=saved)
    machine.stop()
    if result.failures:
        raise RuntimeError(f"a replay of the benchmark failed: {result.failures[0].error}")
    wall = max(stamps) - started
    figures = _figures(f"workers-{count}", wall, [(o.cpu_s, o.wall_s) for o in outcomes], machine, count)
    figures["tables_and_summary_s"] = result.wall_s - wall
    return figures


def bench_study(args: argparse.Namespace) -> dict[str, Any]:
    """Run the benchmark; the figures as a dict (see the module docstring)."""
    from swarm_alloc.study import parse_study
    from swarm_alloc.study.task import run_task

    def study_of(count: int, duration: float) -> Any:
        text = (
            f'schema = "swarm-alloc/study"\nversion = 1\nname = "bench"\nmissions = [{json.dumps(args.mission)}]'
            f"\nseeds = {{ first = 1, count = {count} }}\nduration_s = {duration!r}\n"
        )
        return parse_study(text, "<bench>", base=Path.cwd())

    study = study_of(int(args.replays), float(args.duration))
    warm_task = study_of(1, min(WARM_UP_S, float(args.duration))).tasks[0]
    counts = [int(w) for w in str(args.workers).split(",") if w.strip()]
    plain = [int(w) for w in str(getattr(args, "processes", "")).split(",") if w.strip()]
    rounds = max(1, int(args.rounds))
    figures: dict[str, Any] = {
        "mission": args.mission,
        "replays": len(study.tasks),
        "duration_s": args.duration,
        "rounds": rounds,
        "goal_speedup_2_workers": SPEEDUP_GOAL,
    }
    clusters: dict[int, tuple[Any, Any, float]] = {}
    pools: dict[int, ProcessPoolExecutor] = {}
    with tempfile.TemporaryDirectory(prefix="swarm-alloc-bench-study-") as scratch, loop_process() as pool:
        root = Path(scratch)
        try:
            pool.submit(_warm_replay, warm_task, str(root / "warm-loop")).result()
            for count in plain:
                pools[count] = loop_process(count)
                # a warm-up replay in every process: as many at once as there are processes
                wait([pools[count].submit(_warm_replay, warm_task, str(root / f"warm-p{count}")) for _ in range(count)])
            for count in counts:
                cluster_started = time.perf_counter()
                cluster, client = _local_cluster(count)
                client.wait_for_workers(count)
                client.run(_warm)  # what each worker process imports once
                startup = time.perf_counter() - cluster_started
                warming = [
                    client.submit(
                        _warm_replay,
                        warm_task,
                        str(root / f"warm-{count}"),
                        workers=[address],
                        allow_other_workers=False,
                        pure=False,
                    )
                    for address in client.scheduler_info()["workers"]
                ]  # a task on every worker, at once
                client.gather(warming)
                clusters[count] = (cluster, client, startup)
            ways = ["loop", *(f"workers-{c}" for c in counts), *(f"processes-{c}" for c in plain)]
            per_round: list[dict[str, dict[str, Any]]] = []
            for r in range(rounds):
                entry: dict[str, dict[str, Any]] = {}
                for name in ways[r % len(ways) :] + ways[: r % len(ways)]:
                    kind, _, size = name.partition("-")
                    folder = root / f"round-{r}" / name
                    if kind == "workers":
                        entry[name] = _run_cluster(study, folder, clusters[int(size)][1], int(size))
                    elif kind == "processes":
                        entry[name] = _run_processes(study, folder, pools[int(size)], int(size))
                    else:
                        entry[name] = _run_loop(study, folder, pool)
                per_round.append(entry)
            compact = per_round[0]["loop"].pop("compact")
            for entry in per_round[1:]:
                entry["loop"].pop("compact")
            figures["loop"] = _summary(per_round, "loop")
            figures["processes"] = []
            for count in plain:
                summary = _summary(per_round, f"processes-{count}")
                summary["processes"] = count
                figures["processes"].append(summary)
            figures["cluster"] = []
            for count in counts:
                summary = _summary(per_round, f"workers-{count}")
                summary["workers"] = count
                summary["startup_s"] = clusters[count][2]
                control = next((c for c in figures["processes"] if c["processes"] == count), None)
                summary["diagnosis"] = diagnosis(summary, rounds, control=control)
                if count == max(counts):
                    summary.update(_shipping(clusters[count][1], study.tasks[0], compact, args.round_trips))
                figures["cluster"].append(summary)
            figures["rounds_detail"] = per_round
        finally:
            # last in, first out: each cluster restores the logging level the one before it had set
            for cluster, client, _ in reversed(clusters.values()):
                client.close()
                cluster.close()
            for processes in pools.values():
                processes.shutdown()
        task_bytes = len(pickle.dumps(study.tasks[0]))
        full = run_task(study.tasks[0], None)
        figures["ship"] = {
            "task_bytes": task_bytes,
            "result_bytes_shared_dir": len(pickle.dumps(compact)),
            "result_bytes_remote": len(pickle.dumps(full)),
        }
    return figures


def _summary(per_round: list[dict[str, dict[str, Any]]], way: str) -> dict[str, Any]:
    """A way's figures over the rounds: medians, and its speed-up over the loop per round and their median."""
    runs = [entry[way] for entry in per_round]
    summary: dict[str, Any] = {
        key: statistics.median(run[key] for run in runs) for key in runs[0] if isinstance(runs[0][key], float)
    }
    loops = [entry["loop"] for entry in per_round]
    speedups = [loop["wall_s"] / run["wall_s"] for loop, run in zip(loops, runs, strict=True)]
    # speed-up = cpu_share × cpu_efficiency, round by round (module docstring)
    shares = [run["replay_cores"] / loop["replay_cores"] for loop, run in zip(loops, runs, strict=True)]
    efficiency = [loop["replay_cpu_s_mean"] / run["replay_cpu_s_mean"] for loop, run in zip(loops, runs, strict=True)]
    summary["speedup"] = statistics.median(speedups)
    summary["speedup_per_round"] = speedups
    summary["cpu_share"] = statistics.median(shares)
    summary["cpu_share_per_round"] = shares
    summary["cpu_efficiency"] = statistics.median(efficiency)
    summary["cpu_efficiency_per_round"] = efficiency
    summary["saturated_rounds"] = (
        sum(bool(run["saturated"]) or bool(loop["saturated"]) for loop, run in zip(loops, runs, strict=True))
        if way != "loop"
        else sum(bool(run["saturated"]) for run in runs)
    )
    summary["busy_machine"] = max(run["other_cores"] for run in runs) > BUSY_CORES
    return summary


def diagnosis(
    entry: dict[str, Any], rounds: int, goal: float = SPEEDUP_GOAL, control: dict[str, Any] | None = None
) -> str:
    """What a cluster way's speed-up (its :func:`_summary`) says, in one line: the goal met, or which of the
    machine's load, the runner's CPU, idle workers or slower replays explains the shortfall; with ``control``
    (the summary of as many plain processes, no Dask), whether Dask is what falls short."""
    workers = int(entry["workers"])
    if entry["speedup"] >= goal:
        return f"meets the goal: {entry['speedup']:.2f}× ≥ {goal:g}×"
    if control is not None:
        return (
            f"{_shortfall(entry, rounds, workers)}; {workers} plain processes (no Dask): {control['speedup']:.2f}×"
            + (", so Dask is what falls short" if control["speedup"] >= goal else ", so Dask is not what falls short")
        )
    return _shortfall(entry, rounds, workers)


def _shortfall(entry: dict[str, Any], rounds: int, workers: int) -> str:
    """Which factor explains a speed-up below the goal (:func:`diagnosis`)."""
    if entry["saturated_rounds"]:
        return (
            f"the machine's load: its cores were all busy in {entry['saturated_rounds']} of {rounds} round(s) "
            f"(the loop's or this way's), so the replays got only {entry['cpu_share']:.2f}× the loop's CPU; "
            f"per replay they needed {1 / entry['cpu_efficiency']:.2f}× its CPU"
        )
    if entry["cpu_efficiency"] < 0.9:
        return f"the runner: a replay in a worker needs {1 / entry['cpu_efficiency']:.2f}× the CPU of one in the loop"
    if entry["workers_busy"] < 0.9:
        return (
            f"the runner: the workers spent only {entry['workers_busy']:.0%} of their time in replays "
            "(per-task overhead, shipping, scheduling or the last tasks' tail)"
        )
    return (
        f"the replays: at the loop's CPU per replay and busy workers, {workers} replays at once kept only "
        f"{entry['cpu_share']:.2f}× the loop's cores busy (they wait for each other's CPU or for I/O)"
    )


def _local_cluster(workers: int) -> tuple[Any, Any]:
    """The cluster a study makes on this machine (:func:`swarm_alloc.study.runner.local_cluster`), and a client."""
    import importlib

    from swarm_alloc.study.runner import local_cluster

    cluster = local_cluster(workers)
    return cluster, importlib.import_module("distributed").Client(cluster)


def _shipping(client: Any, task: Any, answer: dict[str, Any], round_trips: int) -> dict[str, Any]:
    """Median round trip (ms) of a no-op task, and of a task carrying ``task`` and returning ``answer``."""
    client.submit(_noop, -1, pure=False).result()  # warm: the function reaches the worker
    noop = []
    for k in range(round_trips):
        started = time.perf_counter()
        client.submit(_noop, k, pure=False).result()
        noop.append(time.perf_counter() - started)
    answer_future = client.scatter(answer)
    loaded = []
    for _ in range(max(5, round_trips // 4)):
        started = time.perf_counter()
        client.submit(_echo, task, answer_future, pure=False).result()
        loaded.append(time.perf_counter() - started)
    return {"noop_round_trip_ms": 1e3 * statistics.median(noop), "task_round_trip_ms": 1e3 * statistics.median(loaded)}


def run(args: argparse.Namespace) -> int:
    if args.replays < 1 or args.rounds < 1:
        from swarm_alloc.errors import InputFileError

        name, given = ("--replays", args.replays) if args.replays < 1 else ("--rounds", args.rounds)
        raise InputFileError(name, "", "an integer >= 1", given)
    figures = bench_study(args)
    if args.json:
        print(json.dumps(figures, indent=1))
        return 0
    print_figures(figures)
    return 0


def print_figures(figures: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(highlight=False, width=max(140, Console().width))
    table = Table(
        title=f"{figures['replays']} replays of “{figures['mission']}”, {figures['duration_s']:g} s of "
        f"mission time each; medians over {figures['rounds']} interleaved round(s)"
    )
    for column in (
        "how",
        "wall s",
        "replays / min",
        "speed-up (each round)",
        "CPU s / replay",
        "cores: replays / others",
        "cluster start s",
        "tables + summary s",
    ):
        table.add_column(column, justify="right", no_wrap=column == "how")
    loop = figures["loop"]
    table.add_row(
        "one process, one after another",
        f"{loop['wall_s']:.1f}",
        f"{loop['per_min']:.1f}",
        "1.00",
        f"{loop['replay_cpu_s_mean']:.2f}",
        f"{loop['replay_cores']:.2f} / {loop['other_cores']:.2f}",
        "–",
        "–",
    )
    for entry in figures.get("processes", []):
        rounds = ", ".join(f"{x:.2f}" for x in entry["speedup_per_round"])
        table.add_row(
            f"plain processes, {entry['processes']} (no Dask)",
            f"{entry['wall_s']:.1f}",
            f"{entry['per_min']:.1f}",
            f"{entry['speedup']:.2f} ({rounds})",
            f"{entry['replay_cpu_s_mean']:.2f}",
            f"{entry['replay_cores']:.2f} / {entry['other_cores']:.2f}",
            "–",
            "–",
        )
    for entry in figures["cluster"]:
        rounds = ", ".join(f"{s:.2f}" for s in entry["speedup_per_round"])
        table.add_row(
            f"Dask LocalCluster, {entry['workers']} worker(s)",
            f"{entry['wall_s']:.1f}",
            f"{entry['per_min']:.1f}",
            f"{entry['speedup']:.2f} ({rounds})",
            f"{entry['replay_cpu_s_mean']:.2f}",
            f"{entry['replay_cores']:.2f} / {entry['other_cores']:.2f}",
            f"{entry['startup_s']:.1f}",
            f"{entry['tables_and_summary_s']:.1f}",
        )
    console.print(table)
    two = next((e for e in figures["cluster"] if e["workers"] == 2), None)
    if two is not None:
        verdict = "meets" if two["speedup"] >= SPEEDUP_GOAL else "misses"
        console.print(f"2 workers ÷ one process: {two['speedup']:.2f}× — {verdict} the goal ≥ {SPEEDUP_GOAL:g}×")
    for entry in figures["cluster"]:
        if "cpu_share" in entry:
            console.print(
                f"{entry['workers']} worker(s): speed-up {entry['speedup']:.2f}× = CPU share "
                f"{entry['cpu_share']:.2f} × CPU efficiency {entry['cpu_efficiency']:.2f}; workers busy "
                f"{entry['workers_busy']:.0%} of their time — {entry['diagnosis']}"
            )
    if loop["busy_machine"] or any(e["busy_machine"] for e in figures["cluster"]):
        console.print(
            f"[yellow]the machine was busy: other processes kept more than {BUSY_CORES:g} cores busy "
            "during some way (column 'others'); the speed-ups are not this code's alone[/yellow]"
        )
    ship = figures["ship"]
    last = figures["cluster"][-1] if figures["cluster"] else {}
    console.print(
        f"shipping: a task {ship['task_bytes'] / 1024:.1f} KiB pickled (mission text included); its result "
        f"{ship['result_bytes_shared_dir'] / 1024:.1f} KiB (shared DIR) or "
        f"{ship['result_bytes_remote'] / 1024:.1f} KiB (remote worker, full report)"
    )
    if "noop_round_trip_ms" in last:
        console.print(
            f"round trip through the scheduler: no-op task {last['noop_round_trip_ms']:.1f} ms; a task "
            f"carrying a task spec and returning a result {last['task_round_trip_ms']:.1f} ms "
            f"(a replay: {loop['replay_s_mean']:.1f} s)"
        )
    console.print(
        "[dim]start-up and warm-up replays are outside the timing; 2 shared cores: compare within a run.[/dim]"
    )
