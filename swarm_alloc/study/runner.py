"""Running a study on Dask: every task not finished yet is submitted; each result is saved as it arrives.

Layout of ``DIR``::

    study.toml            the study file as run (for the record)
    replays/<task_id>/    per replay: result.json (written last: the task is finished), mission.toml (the mission
                          with the configuration applied), report.json, report.html and — with ``keep = "all"``
                          when the workers share DIR (a LocalCluster), or for a failed replay — session.tlog,
                          station.db, scenario.toml, fleet-summary.json, the drones' missions
    failures.json         the tasks that failed in the last run, with their errors (and tracebacks)
    cycles.csv, replays.csv, timing.csv    the tables (:mod:`swarm_alloc.study.table`)
    summary.html          plots and tables (:mod:`swarm_alloc.study.summary`)

Fault tolerance: a result is written (atomically) the moment it arrives, so a crash of a worker, of the
scheduler or of this process loses only the replays in flight; rerunning skips every task whose
``result.json`` holds the same task key (a digest of the mission text with its overrides, the seed and the
duration). A worker process that dies mid-task is replaced by its nanny and the scheduler runs its tasks again;
a task that raises (or whose workers keep dying) is submitted again up to ``study.retries`` times, then reported
with its error while the others go on.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm_alloc.errors import InputFileError
from swarm_alloc.errors import StudyError as StudyError  # defined in errors; still importable from here
from swarm_alloc.study.spec import Study, TaskSpec

RESULT_FORMAT = "swarm-alloc-study-result/1"
#: the environment of a LocalCluster's worker processes: numerical libraries on one thread each, as Dask's nanny
#: sets by default (said here so that a changed Dask config cannot make 2 workers × 2 BLAS threads fight for
#: 2 cores); the replay's fleet subprocess inherits it
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: the Dask settings of a LocalCluster (its scheduler, nannies and workers):
#: - no statistical profiler — a thread sampling every worker thread's stack every 10 ms for the dashboard, which a
#:   study never reads (a few % of a replay's CPU, and GIL hand-overs on the lockstep's critical path);
#: - no ``MALLOC_TRIM_THRESHOLD_`` in the workers' environment (Dask's nanny sets 65536 so that freed memory goes
#:   back to the system at once): with it glibc's malloc hands the pages of every freed numpy array back and faults
#:   them in again — 4× the page faults of a replay, ≈ 5 % more CPU per replay, measured; a replay's process is
#:   short-lived and small;
#: - the event loops' tick every 1 s, not 20 ms (a callback that only measures how late the loop is): it cost an
#:   idle worker 1.9 % of a core and this process (scheduler, nannies) 3.3 %, 0.8 % and 1.2 % at 1 s, measured.
WORKER_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,  # None: Dask does not set it
    "distributed.admin.tick.interval": "1s",
}


@dataclass
class TaskOutcome:
    """What became of one task in this run: ``"ok"`` (finished now), ``"skipped"`` (finished before) or
    ``"failed"`` (after ``attempts`` tries; ``error`` says why); ``wall_s`` and ``cpu_s`` as the worker measured
    them (:func:`swarm_alloc.study.task.run_task`)."""

    task: TaskSpec
    status: str
    attempts: int = 0
    error: str | None = None
    wall_s: float | None = None
    cpu_s: float | None = None


@dataclass
class StudyResult:
    """A study run: the folder, each task's outcome, the tables and the summary written, the wall time."""

    out_dir: Path
    outcomes: list[TaskOutcome]
    tables: dict[str, Path]
    summary_html: Path
    wall_s: float
    workers: int = 0
    failures: list[TaskOutcome] = field(default_factory=list)

    def count(self, status: str) -> int:
        return sum(o.status == status for o in self.outcomes)


def result_path(out_dir: Path, task: TaskSpec) -> Path:
    """Where the finished result of ``task`` is kept."""
    return out_dir / "replays" / task.folder / "result.json"


def load_finished(out_dir: Path, study: Study) -> dict[str, dict[str, Any]]:
    """The finished results under ``out_dir`` of the study's tasks, by task key (unreadable ones are ignored)."""
    records: dict[str, dict[str, Any]] = {}
    for task in study.tasks:
        path = result_path(out_dir, task)
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and record.get("format") == RESULT_FORMAT and record.get("key") == task.key:
            records[task.key] = record
    return records


def run_study(
    study: Study,
    out_dir: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    client: Any = None,
    shared_folder: bool | None = None,
    progress: bool = False,
    on_outcome: Callable[[TaskOutcome], None] | None = None,
) -> StudyResult:
    """Run every unfinished task of ``study`` into ``out_dir`` and write the tables and the summary.

    The cluster: ``client`` (a ``distributed.Client`` made by the caller), else the scheduler at ``scheduler``
    (``tcp://host:8786``), else a ``LocalCluster`` on this machine with ``workers`` worker processes of one
    thread each (default: one per core). ``shared_folder`` says whether the workers can write into ``out_dir``
    (default: yes for a LocalCluster, no for a scheduler address); if not, each replay runs in the worker's
    scratch space and its report comes back with the result. ``on_outcome`` is called after each task.
    """
    started = time.perf_counter()
    if out_dir.exists() and not out_dir.is_dir():
        raise InputFileError(str(out_dir), "", "a folder for the study's results (it is a file)")
    (out_dir / "replays").mkdir(parents=True, exist_ok=True)
    with _folder_lock(out_dir):
        return _run_locked(study, out_dir, started, scheduler, workers, client, shared_folder, progress, on_outcome)


def _run_locked(
    study: Study,
    out_dir: Path,
    started: float,
    scheduler: str | None,
    workers: int | None,
    client: Any,
    shared_folder: bool | None,
    progress: bool,
    on_outcome: Callable[[TaskOutcome], None] | None,
) -> StudyResult:
    _save_study_file(study, out_dir)
    records = load_finished(out_dir, study)
    outcomes = {t.key: TaskOutcome(t, "skipped") for t in study.tasks if t.key in records}
    todo = [t for t in study.tasks if t.key not in records]
    failures: dict[str, dict[str, Any]] = {}
    worker_count = 0
    try:
        if todo:
            shared = shared_folder if shared_folder is not None else scheduler is None or client is not None
            with _cluster(client, scheduler, workers) as dask_client, _Progress(progress, len(study.tasks)) as bar:
                worker_count = len(dask_client.scheduler_info().get("workers", {}))
                bar.skipped(len(outcomes))
                for outcome in _run_tasks(dask_client, study, todo, out_dir, shared, records, failures, bar):
                    outcomes[outcome.task.key] = outcome
                    if on_outcome is not None:
                        on_outcome(outcome)
    except KeyboardInterrupt:  # what has finished is on disk: leave the tables of it, then stop
        _write_outputs(study, out_dir, records, failures)
        raise
    tables, html = _write_outputs(study, out_dir, records, failures)
    ordered = [outcomes[t.key] for t in study.tasks if t.key in outcomes]
    return StudyResult(
        out_dir,
        ordered,
        tables,
        html,
        time.perf_counter() - started,
        worker_count,
        [o for o in ordered if o.status == "failed"],
    )


def _run_tasks(
    client: Any,
    study: Study,
    todo: list[TaskSpec],
    out_dir: Path,
    shared: bool,
    records: dict[str, dict[str, Any]],
    failures: dict[str, dict[str, Any]],
    bar: _Progress,
) -> Iterator[TaskOutcome]:
    from swarm_alloc.study.task import run_task

    as_completed = _distributed().as_completed

    attempts: dict[str, int] = {}
    task_of: dict[str, TaskSpec] = {}

    def submit(task: TaskSpec) -> Any:
        attempts[task.key] = attempts.get(task.key, 0) + 1
        folder = str((out_dir / "replays" / task.folder).resolve()) if shared else None
        future = client.submit(run_task, task, folder, key=f"replay-{task.task_id}-a{attempts[task.key]}", pure=False)
        task_of[future.key] = task
        return future

    pending = as_completed([submit(t) for t in longest_first(todo)])
    for future in pending:
        task = task_of.pop(future.key)
        try:
            outcome: dict[str, Any] = future.result()
        except Exception as error:  # the scheduler gave up on it: KilledWorker, a lost connection, …
            outcome = {
                "ok": False,
                "key": task.key,
                "error": f"{type(error).__name__}: {error}",
                "worker": None,
                "wall_s": None,
            }
        future.release()
        if outcome.get("ok"):
            record = _save_result(out_dir, task, outcome, attempts[task.key], shared)
            records[task.key] = record
            failures.pop(task.key, None)
            bar.done(task, ok=True)
            yield TaskOutcome(task, "ok", attempts[task.key], None, outcome.get("wall_s"), outcome.get("cpu_s"))
        elif attempts[task.key] <= study.retries:
            failures[task.key] = {**outcome, "attempts": attempts[task.key]}
            bar.retry(task)
            pending.add(submit(task))
        else:
            failures[task.key] = {**outcome, "attempts": attempts[task.key], "task_id": task.task_id}
            bar.done(task, ok=False)
            yield TaskOutcome(
                task,
                "failed",
                attempts[task.key],
                str(outcome.get("error")),
                outcome.get("wall_s"),
                outcome.get("cpu_s"),
            )


def expected_cost(task: TaskSpec) -> float:
    """A task's expected work, drone-seconds: the mission time it replays (its ``duration_s``, else the mission's
    ``[timing] duration_s``, default 1800 s) × its drones — each step looks at every drone and each cycle plans
    for all of them."""
    import tomllib

    try:
        mission = tomllib.loads(task.mission_text)
    except tomllib.TOMLDecodeError:
        return 0.0
    fleet = mission.get("fleet", {})
    drones = len(fleet.get("drones", [])) if isinstance(fleet, dict) else 0
    timing = mission.get("timing", {})
    default = timing.get("duration_s", 1800.0) if isinstance(timing, dict) else 1800.0
    seconds = task.duration_s if task.duration_s is not None else default
    return float(seconds) * max(1, drones)


def longest_first(tasks: list[TaskSpec]) -> list[TaskSpec]:
    """The order to submit ``tasks`` in: by :func:`expected_cost`, largest first (ties in the study's order).

    Dask starts the tasks of a study in the order they were submitted, so that the long replays do not come last
    and leave the other workers idle while one finishes: with tasks of unequal length (a grid over missions and
    durations) the study ends sooner; with equal ones nothing changes."""
    costs = {task.key: expected_cost(task) for task in tasks}
    return sorted(tasks, key=lambda task: -costs[task.key])


def _save_result(out_dir: Path, task: TaskSpec, outcome: dict[str, Any], attempts: int, shared: bool) -> dict[str, Any]:
    """Write the task's ``result.json`` (last, atomically) and, for a remote worker, its report files."""
    folder = out_dir / "replays" / task.folder
    folder.mkdir(parents=True, exist_ok=True)
    if not shared:
        (folder / "mission.toml").write_text(task.mission_text, encoding="utf-8")
        for name, text in (outcome.get("files") or {}).items():
            (folder / Path(name).name).write_text(text, encoding="utf-8")
    record = {
        "format": RESULT_FORMAT,
        "key": task.key,
        "task": {
            "task_id": task.task_id,
            "mission": task.mission,
            "config": task.config,
            "config_index": task.config_index,
            "params": dict(task.params),
            "seed": task.seed,
            "duration_s": task.duration_s,
        },
        "attempts": attempts,
        "code": outcome.get("code"),
        "worker": outcome.get("worker"),
        "wall_s": outcome.get("wall_s"),
        "cpu_s": outcome.get("cpu_s"),
        "report": outcome["report"],
    }
    path = folder / "result.json"
    partial = folder / "result.json.partial"
    partial.write_text(json.dumps(record, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(partial, path)
    return record


def _write_outputs(
    study: Study, out_dir: Path, records: dict[str, dict[str, Any]], failures: dict[str, dict[str, Any]]
) -> tuple[dict[str, Path], Path]:
    from swarm_alloc.study.summary import write_summary
    from swarm_alloc.study.table import write_tables

    _write_failures(out_dir, failures)
    return write_tables(study, out_dir, records, failures), write_summary(study, out_dir, records, failures)


def _write_failures(out_dir: Path, failures: dict[str, dict[str, Any]]) -> None:
    path = out_dir / "failures.json"
    entries = sorted(failures.values(), key=lambda f: str(f.get("task_id", "")))
    path.write_text(json.dumps(entries, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def _save_study_file(study: Study, out_dir: Path) -> None:
    source = Path(study.path)
    if source.is_file():
        (out_dir / "study.toml").write_text(source.read_text(encoding="utf-8"), encoding="utf-8")


@contextmanager
def _folder_lock(out_dir: Path) -> Iterator[None]:
    """One study run per folder at a time: an exclusive ``flock`` on ``DIR/.lock``, held for the whole run.

    The kernel releases the lock when its holder exits, however it exits, so a crashed run never leaves a stale
    lock behind and a reused process id cannot pass for a live holder. The file stays (removing it would let
    a run that opened it just before lock a file no later run sees); it names the holder's process id, for
    the message a refused run prints.
    """
    import fcntl

    lock = out_dir / ".lock"
    try:
        descriptor = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as error:
        raise StudyError(str(out_dir), f"cannot open the folder's lock file ({error.strerror})") from None
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(descriptor, 32, 0).decode("ascii", "replace").strip() or "?"
            raise StudyError(str(out_dir), f"another study run (process {holder}) writes into this folder") from None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"{os.getpid()}\n".encode("ascii"), 0)
        yield
    finally:
        os.close(descriptor)  # releases the lock


@contextmanager
def _cluster(client: Any, scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """The Dask client to use: the caller's, one connected to ``scheduler``, or a fresh LocalCluster's."""
    if client is not None:
        yield client
        return
    Client = _distributed().Client
    if scheduler is not None:
        try:
            remote = Client(scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError) as error:
            raise StudyError(f"--scheduler {scheduler}", f"no Dask scheduler answered ({error})") from None
        with remote:
            yield remote
        return
    cluster = local_cluster(workers or os.cpu_count() or 1)
    try:
        with Client(cluster) as local:
            yield local
    finally:
        cluster.close()


def local_cluster(workers: int) -> Any:
    """A ``distributed.LocalCluster`` of ``workers`` processes of one thread each on the loopback, its workers
    started with :data:`WORKER_ENV` and :data:`WORKER_CONFIG` (a nanny hands its config to its worker)."""
    import importlib

    dist = _distributed()  # first: importing it adds its defaults to dask's config, which the ``with`` restores
    dask: Any = importlib.import_module("dask")
    with dask.config.set(WORKER_CONFIG):
        return dist.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.ERROR,
            env=WORKER_ENV,
        )


def _distributed() -> Any:
    """The ``distributed`` module (imported on use: the CLI starts fast; typed as Any, it is partly untyped)."""
    import importlib

    return importlib.import_module("distributed")


class _Progress:
    """A rich progress bar over the study's tasks (or nothing)."""

    def __init__(self, enabled: bool, total: int) -> None:
        self.enabled = enabled
        self.total = total
        self.ok = 0
        self.failed = 0
        self.skipped_count = 0
        self.retries = 0
        self._bar: Any = None
        self._task: Any = None

    def __enter__(self) -> _Progress:
        if self.enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(
                TextColumn("replays"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[tail]}"),
                TimeElapsedColumn(),
                TextColumn("eta"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
            )
            self._bar.start()
            self._task = self._bar.add_task("study", total=self.total, tail="")
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()

    def _update(self, advance: int = 0, note: str | None = None) -> None:
        if self._bar is None:
            return
        tail = f"ok {self.ok} · failed {self.failed} · skipped {self.skipped_count} · retried {self.retries}"
        if note:
            self._bar.console.print(note)
        self._bar.update(self._task, advance=advance, tail=tail)

    def skipped(self, count: int) -> None:
        self.skipped_count += count
        self._update(count)

    def retry(self, task: TaskSpec) -> None:
        self.retries += 1
        self._update(0, f"retrying {task.task_id}")

    def done(self, task: TaskSpec, *, ok: bool) -> None:
        if ok:
            self.ok += 1
            self._update(1)
        else:
            self.failed += 1
            self._update(1, f"[red]failed[/red] {task.task_id}")
