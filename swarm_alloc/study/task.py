"""One study task, as a Dask worker runs it: a headless replay of one (mission, configuration, seed).

The task carries the mission's text (with the configuration applied), so a worker on another machine needs
nothing but this package installed. The replay starts its own ``sitl_mock`` subprocess on its own loopback
ports and runs in the fleet's virtual time (:func:`swarm_alloc.station.replay.run_replay`), so tasks in one worker
process or in many never share a port, a clock or a random stream.
"""

from __future__ import annotations

import os
import resource
import socket
import tempfile
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from swarm_alloc.study.spec import TaskSpec

#: the report sections a task sends back in every case (the demand series and the map stay in report.json)
COMPACT_SECTIONS = ("mission", "summary", "cycles", "events", "timing")
#: the files of a replay a remote worker sends back (as text)
SHIPPED_FILES = ("report.json", "report.html")
#: what stays of a finished replay's folder unless the study keeps everything (``keep = "all"``)
KEPT_FILES = ("mission.toml", *SHIPPED_FILES, "result.json")


def run_task(spec: TaskSpec, folder: str | None) -> dict[str, Any]:
    """Replay ``spec`` and return its outcome (a plain dict, cheap to ship).

    With ``folder`` (a path the worker shares with the client) the replay writes its files there — ``mission.toml``,
    ``report.json``/``.html`` and, with ``spec.keep == "all"`` (or when it fails), ``session.tlog``, ``station.db``,
    the fleet's scenario and summary, the drones' missions — and the outcome carries the compact report. Without,
    the replay runs in a scratch folder that is removed, and the outcome also carries the texts of
    ``report.json`` and ``report.html`` (``"files"``) for the client to write.

    Never raises for a failed replay: the outcome is ``{"ok": False, "error": "Type: message", "traceback": …}``
    so that the client decides about retries; ``ok``, ``key``, ``worker``, ``wall_s`` and ``cpu_s`` (see
    :func:`cpu_seconds`: the replay's station and fleet CPU when the worker runs one task at a time) are always
    there.
    """
    started = time.perf_counter()
    cpu_started = cpu_seconds()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    files: dict[str, str] | None = None
    try:
        if folder is not None:
            report = _replay(spec, Path(folder))
            if spec.keep != "all":
                _prune(Path(folder))
        else:
            with tempfile.TemporaryDirectory(prefix="swarm-alloc-task-") as scratch:
                report = _replay(spec, Path(scratch))
                files = {name: (Path(scratch) / name).read_text(encoding="utf-8") for name in SHIPPED_FILES}
    except Exception as error:
        return {
            "ok": False, "key": spec.key, "worker": worker, "wall_s": time.perf_counter() - started,
            "cpu_s": cpu_seconds() - cpu_started, "error": f"{type(error).__name__}: {error}",
            "traceback": traceback.format_exc(),
        }
    outcome: dict[str, Any] = {
        "ok": True, "key": spec.key, "worker": worker, "wall_s": time.perf_counter() - started,
        "cpu_s": cpu_seconds() - cpu_started, "report": {k: report[k] for k in COMPACT_SECTIONS if k in report},
        "code": code_digest(),
    }
    if files is not None:
        outcome["files"] = files
    return outcome


def cpu_seconds() -> float:
    """CPU seconds (user + system) of this process, all its threads, and its children waited for — the replay's
    fleet subprocess once it has exited; a difference of two readings is one task's with one task at a time."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def code_digest() -> str:
    """A digest (12 hex digits) of the source files of ``swarm_alloc``, ``link`` and ``sitl_mock`` where this
    process found them, read when the task runs (the fleet subprocess loads them then; the worker's own modules
    were loaded when it started), so that finished results of other code show (``timing.csv``, summary)."""
    import hashlib
    import importlib

    digest = hashlib.sha256()
    for name in ("swarm_alloc", "link", "sitl_mock"):
        root = Path(str(importlib.import_module(name).__file__)).parent
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root.parent)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def _prune(folder: Path) -> None:
    """Remove what a finished replay wrote beyond its reports (tlog, database, fleet files, drone missions)."""
    import shutil

    for path in folder.iterdir():
        if path.name in KEPT_FILES:
            continue
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


class _Watchdog:
    """After ``timeout_s`` wall seconds, stop the fleet subprocesses of the replay writing into ``folder`` (this
    worker's children whose command line names it), so that a stuck replay fails instead of hanging its worker."""

    def __init__(self, timeout_s: float | None, folder: Path) -> None:
        self.timeout_s = timeout_s
        self.folder = str(folder)
        self.fired = False
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> _Watchdog:
        if self.timeout_s is not None:
            self._thread = threading.Thread(target=self._watch, name="replay-watchdog", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()

    def _watch(self) -> None:
        if self._done.wait(self.timeout_s):
            return
        import psutil  # type: ignore[import-untyped]

        self.fired = True
        for child in psutil.Process().children(recursive=True):
            try:
                if self.folder in " ".join(child.cmdline()):
                    child.kill()
            except psutil.Error:
                continue


def _replay(spec: TaskSpec, folder: Path) -> dict[str, Any]:
    from swarm_alloc.station.jsonable import jsonable
    from swarm_alloc.station.replay import run_replay

    if folder.exists() and not folder.is_dir():
        from swarm_alloc.errors import InputFileError

        raise InputFileError(str(folder), "", "a folder to write the replay into (it is a file)")
    folder.mkdir(parents=True, exist_ok=True)
    mission_path = folder / "mission.toml"
    mission_path.write_text(spec.mission_text, encoding="utf-8")
    with _Watchdog(spec.timeout_s, folder) as watchdog:
        try:
            result = run_replay(str(mission_path), seed=spec.seed, out_dir=folder, duration=spec.duration_s,
                                progress=False)
        except Exception as error:
            if watchdog.fired:
                raise TimeoutError(f"the replay was still running after {spec.timeout_s:g} s (timeout_s): its fleet "
                                   f"was stopped ({type(error).__name__}: {error})") from error
            raise
    report: dict[str, Any] = jsonable(result.report, finite=True)
    return report
