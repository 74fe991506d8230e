"""``swarm-alloc bench study``: how studies scale on this machine, and what a task costs to ship.

The same N replays (one mission, seeds 1…N, the first ``--duration`` s of mission time) are run three ways:
one after another in this process (:func:`swarm_alloc.study.task.run_task` in a loop — no Dask at all), then as
a study on a Dask ``LocalCluster`` with 1 worker and with 2 workers (``--workers``). Reported: replays per
minute from the first task submitted to the last result saved, the speed-up over the loop, the cluster's
start-up (processes and their imports) and the time to write the tables and the summary, apart. Then the
cost of shipping a task: the pickled size of a task (the mission text rides along) and of its result (the
compact report; the full report for a remote worker), and the round trip of a task that does nothing, and of
one that carries a task and returns a result-sized answer, through the scheduler.

On a shared machine the figures are noisy: run it when the machine is quiet, and more than once.
"""

from __future__ import annotations

import argparse
import json
import pickle
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mission", default="demo", help="the mission to replay (default demo)")
    parser.add_argument("--replays", type=int, default=6, metavar="N", help="replays per way of running (6)")
    parser.add_argument("--duration", type=float, default=120.0, metavar="S",
                        help="mission time per replay, s (120)")
    parser.add_argument("--workers", default="1,2", metavar="LIST", help="LocalCluster sizes to try (1,2)")
    parser.add_argument("--round-trips", type=int, default=40, metavar="K", help="no-op tasks timed (40)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _warm() -> None:
    import swarm_alloc.station.replay
    import swarm_alloc.station.report
    import swarm_alloc.study.task  # noqa: F401


def _noop(x: int) -> int:
    return x


def _echo(spec: Any, answer: dict[str, Any]) -> dict[str, Any]:
    return answer


def bench_study(args: argparse.Namespace) -> dict[str, Any]:
    """Run the benchmark; the figures as a dict (see the module docstring)."""
    from swarm_alloc.study import parse_study, run_study
    from swarm_alloc.study.task import run_task

    text = (f'schema = "swarm-alloc/study"\nversion = 1\nname = "bench"\nmissions = [{json.dumps(args.mission)}]\n'
            f"seeds = {{ first = 1, count = {int(args.replays)} }}\nduration_s = {float(args.duration)!r}\n")
    study = parse_study(text, "<bench>", base=Path.cwd())
    figures: dict[str, Any] = {"mission": args.mission, "replays": len(study.tasks), "duration_s": args.duration}
    with tempfile.TemporaryDirectory(prefix="swarm-alloc-bench-study-") as scratch:
        root = Path(scratch)
        _warm()
        started = time.perf_counter()
        outcomes = [run_task(task, str(root / "loop" / task.folder)) for task in study.tasks]
        loop_s = time.perf_counter() - started
        if not all(o["ok"] for o in outcomes):
            bad = next(o for o in outcomes if not o["ok"])
            raise RuntimeError(f"a replay of the benchmark failed: {bad['error']}")
        figures["loop"] = {"wall_s": loop_s, "per_min": 60.0 * len(outcomes) / loop_s,
                           "replay_s_mean": statistics.fmean(o["wall_s"] for o in outcomes)}
        compact = outcomes[0]
        runs = []
        for count in [int(w) for w in str(args.workers).split(",") if w.strip()]:
            cluster_started = time.perf_counter()
            cluster, client = _local_cluster(count)
            # what each worker process imports once (counted in the start-up, not in the replays)
            client.run(_warm)
            startup = time.perf_counter() - cluster_started
            try:
                last: list[float] = []
                started = time.perf_counter()
                result = run_study(study, root / f"workers-{count}", client=client, on_outcome=_stamp(last))
                if result.failures:
                    raise RuntimeError(f"a replay of the benchmark failed: {result.failures[0].error}")
                wall = max(last) - started
                entry = {"workers": count, "startup_s": startup, "wall_s": wall,
                         "tables_and_summary_s": result.wall_s - wall,
                         "per_min": 60.0 * len(study.tasks) / wall, "speedup": loop_s / wall}
                if count == max(int(w) for w in str(args.workers).split(",") if w.strip()):
                    entry.update(_shipping(client, study.tasks[0], compact, args.round_trips))
                runs.append(entry)
            finally:
                client.close()
                cluster.close()
        figures["cluster"] = runs
        task_bytes = len(pickle.dumps(study.tasks[0]))
        full = run_task(study.tasks[0], None)
        figures["ship"] = {
            "task_bytes": task_bytes,
            "result_bytes_shared_dir": len(pickle.dumps(compact)),
            "result_bytes_remote": len(pickle.dumps(full)),
        }
    return figures


def _stamp(stamps: list[float]) -> Any:
    """An ``on_outcome`` callback that records when each task's result was saved."""
    return lambda _outcome: stamps.append(time.perf_counter())


def _local_cluster(workers: int) -> tuple[Any, Any]:
    import importlib
    import logging

    dist: Any = importlib.import_module("distributed")
    cluster = dist.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    return cluster, dist.Client(cluster)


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
    return {"noop_round_trip_ms": 1e3 * statistics.median(noop),
            "task_round_trip_ms": 1e3 * statistics.median(loaded)}


def run(args: argparse.Namespace) -> int:
    if args.replays < 1:
        from swarm_alloc.errors import InputFileError

        raise InputFileError("--replays", "", "an integer >= 1", args.replays)
    figures = bench_study(args)
    if args.json:
        print(json.dumps(figures, indent=1))
        return 0
    from rich.console import Console
    from rich.table import Table

    console = Console()
    table = Table(title=f"{figures['replays']} replays of “{figures['mission']}”, {figures['duration_s']:g} s of "
                        "mission time each")
    for column in ("how", "replays wall s", "replays / min", "speed-up", "cluster start s", "tables + summary s"):
        table.add_column(column, justify="right")
    loop = figures["loop"]
    table.add_row("one process, one after another", f"{loop['wall_s']:.1f}", f"{loop['per_min']:.1f}", "1.00", "–",
                  "–")
    for entry in figures["cluster"]:
        table.add_row(f"Dask LocalCluster, {entry['workers']} worker(s)", f"{entry['wall_s']:.1f}",
                      f"{entry['per_min']:.1f}", f"{entry['speedup']:.2f}", f"{entry['startup_s']:.1f}",
                      f"{entry['tables_and_summary_s']:.1f}")
    console.print(table)
    ship = figures["ship"]
    last = figures["cluster"][-1] if figures["cluster"] else {}
    console.print(f"shipping: a task {ship['task_bytes'] / 1024:.1f} KiB pickled (mission text included); its result "
                  f"{ship['result_bytes_shared_dir'] / 1024:.1f} KiB (shared DIR) or "
                  f"{ship['result_bytes_remote'] / 1024:.1f} KiB (remote worker, full report)")
    if "noop_round_trip_ms" in last:
        console.print(f"round trip through the scheduler: no-op task {last['noop_round_trip_ms']:.1f} ms; a task "
                      f"carrying a task spec and returning a result {last['task_round_trip_ms']:.1f} ms "
                      f"(a replay: {loop['replay_s_mean']:.1f} s)")
    console.print("[dim]2 shared cores: figures are noisy when the machine is busy.[/dim]")
    return 0
