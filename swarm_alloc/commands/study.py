"""``swarm-alloc study STUDY.toml --out DIR [--scheduler ADDRESS]``: many replays as tasks on Dask.

The study file names missions, seeds and a parameter grid (see :mod:`swarm_alloc.study.spec`); each replay is
one task. By default the tasks run on a Dask ``LocalCluster`` here (one worker process per core); with
``--scheduler tcp://HOST:8786`` the same study runs on an existing cluster. Results land in DIR as they
arrive — ``cycles.csv`` (one row per replay and cycle), ``replays.csv``, ``timing.csv``, ``summary.html`` —
and rerunning the same command skips the replays already finished. Exit status 1 if some replay failed
(after its retry), 0 otherwise.
"""

from __future__ import annotations

import argparse
from typing import Any


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", metavar="STUDY.toml", help="the study file (missions, seeds, parameter grid)")
    parser.add_argument("--out", required=True, metavar="DIR", help="the folder for the results (resumable)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="an existing Dask scheduler (tcp://HOST:8786); default: a LocalCluster here")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="worker processes of the LocalCluster (default: one per core)")
    parser.add_argument("--shared-dir", action="store_true",
                        help="with --scheduler: the workers can write into DIR (keep their tlogs and databases)")
    parser.add_argument("--seeds", default=None, metavar="LIST",
                        help="replace the study's seeds, e.g. 1-3 or 1,4,9 (a quick look at a big study)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="replace the study's duration: replay only the first S s of each mission")
    parser.add_argument("--dry-run", action="store_true", help="validate and list the tasks, run nothing")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def parse_seeds(text: str) -> list[int]:
    """``"1-3,7"`` → [1, 2, 3, 7]; InputFileError (field ``--seeds``) if malformed."""
    from swarm_alloc.errors import InputFileError

    seeds: list[int] = []
    try:
        for piece in text.split(","):
            if "-" in piece.strip()[1:]:
                low, high = piece.split("-", 1)
                seeds += range(int(low), int(high) + 1)
            else:
                seeds.append(int(piece))
    except ValueError:
        raise InputFileError("--seeds", "", "a list of seeds like 1-3,7", text) from None
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise InputFileError("--seeds", "", "distinct seeds >= 0 like 1-3,7", text)
    return seeds


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from rich.console import Console

    from swarm_alloc.errors import InputFileError
    from swarm_alloc.study import load_finished, load_study, run_study

    if args.workers is not None and args.workers < 1:
        raise InputFileError("--workers", "", "an integer >= 1", args.workers)
    if args.duration is not None and not args.duration > 0:
        raise InputFileError("--duration", "", "a number > 0 (s of mission time)", args.duration)
    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    study = load_study(args.study, seeds=seeds, duration_s=args.duration)
    out = Path(args.out)
    console = Console(stderr=True)
    finished = load_finished(out, study) if out.is_dir() else {}
    console.print(f"study “{study.name}”: {len(study.missions)} mission(s) × {len(study.configurations)} "
                  f"configuration(s) × {len(study.seeds)} seed(s) = {len(study.tasks)} replays, "
                  f"{len(finished)} finished before")
    if args.dry_run:
        for task in study.tasks:
            state = "finished" if task.key in finished else "to run"
            print(f"{task.task_id}\t{task.mission}\t{task.config}\tseed {task.seed}\t{state}")
        return 0
    result = run_study(study, out, scheduler=args.scheduler, workers=args.workers,
                       shared_folder=True if args.shared_dir else None, progress=not args.no_progress)
    ran = result.count("ok")
    console.print(f"{ran} replay(s) run, {result.count('skipped')} skipped (finished before), "
                  f"{len(result.failures)} failed; {result.wall_s:.1f} s"
                  + (f" on {result.workers} worker(s)" if result.workers else ""))
    for failure in result.failures:
        console.print(f"[red]failed[/red] {failure.task.task_id} after {failure.attempts} attempt(s): {failure.error}")
    from swarm_alloc.study.summary import code_versions

    finished_now = load_finished(out, study)
    _print_table(console, study, finished_now, {f.task.key: {"error": f.error} for f in result.failures})
    codes = code_versions(finished_now)
    if len(codes) > 1:
        console.print(f"[yellow]warning[/yellow]: the finished replays come from {len(codes)} versions of the code "
                      f"({', '.join(f'{c}: {n}' for c, n in codes.items())}; timing.csv says which): delete the "
                      "folders of the stale ones under DIR/replays to recompute them")
    console.print(f"table: {result.tables['cycles']}  ·  summary: {result.summary_html}")
    return 1 if result.failures else 0


def _print_table(console: Any, study: Any, records: dict[str, Any], failures: dict[str, Any]) -> None:
    """Per mission and configuration: finished / seeds, final coincidence, cycles to 95 %, upload retries."""
    from rich.table import Table

    from swarm_alloc.study.summary import config_rows

    def ms(value: tuple[float, float] | None, spec: str) -> str:
        return "–" if value is None else f"{value[0]:{spec}} ± {value[1]:{spec}}"

    several = len(study.missions) > 1
    table = Table(title=f"study “{study.name}”")
    for column in (*(("mission",) if several else ()), "configuration", "finished", "failed", "final coincidence",
                   "cycles to 95 %", "upload retries"):
        table.add_column(column, justify="left" if column in ("mission", "configuration") else "right")
    for row in config_rows(study, records, failures):
        table.add_row(*((row["mission"],) if several else ()), row["config"], f"{row['finished']}/{row['seeds']}",
                      str(row["failed"]),
                      ms(row["final_coincidence"], ".3f"),
                      "not reached" if row["cycles_to_95"] is None else str(row["cycles_to_95"]),
                      ms(row["upload_retries"], ".1f"))
    console.print(table)
