"""Start a fleet as a subprocess and stop it cleanly: what other packages' tests use to fly against it.

    with start_fleet(["--drones", "3", "--listen", "127.0.0.1:0"]) as fleet:
        port = fleet.ports[1]          # sysid → UDP port of that vehicle
        ...
    # leaving the block sends SIGTERM, waits, and checks the exit status

:func:`start_fleet` runs ``python -m sitl_mock ARGS`` and waits for its ready line; it raises
:class:`~sitl_mock.errors.FleetStartError` (with the exit status and the tail of stderr) if the process exits
or stays silent first. Its stdout and stderr are drained by background threads, so a chatty fleet never blocks.

The fleet never outlives the process that started it: its stdin is a pipe whose write end only this process
holds (``--exit-with-stdin``), and the kernel closes that end when this process ends — however it ends, SIGKILL
included — so the fleet sees end of file and stops by itself. (A pipe works on every POSIX system and cannot
fire early; ``prctl(PR_SET_PDEATHSIG)`` is Linux-only and fires when the *thread* that started the child ends,
which in a thread pool — a Dask worker's — is not the process ending.)
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from types import TracebackType
from typing import IO, Any

from sitl_mock.errors import FleetStartError

#: how long start_fleet waits for the ready line, s
READY_TIMEOUT_S = 30.0
#: how long stop() waits after SIGTERM before it kills, s
STOP_TIMEOUT_S = 10.0


class FleetProcess:
    """A running fleet subprocess. ``ready`` is its ready line (vehicles, ports, flavor, lockstep)."""

    def __init__(self, popen: subprocess.Popen[str], args: Sequence[str]) -> None:
        self.popen = popen
        self.args = list(args)
        self.ready: dict[str, Any] = {}
        self.events: list[dict[str, Any]] = []
        self.stderr_tail: deque[str] = deque(maxlen=200)
        self.returncode: int | None = None
        self._ready = threading.Event()
        self._threads = [
            threading.Thread(target=self._drain_stdout, args=(popen.stdout,), daemon=True),
            threading.Thread(target=self._drain_stderr, args=(popen.stderr,), daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    # ------------------------------------------------------------------------------------------------ pipes

    def _drain_stdout(self, stream: IO[str] | None) -> None:
        if stream is None:
            return
        for line in stream:
            try:
                event = json.loads(line)
            except ValueError:
                continue
            if isinstance(event, dict):
                self.events.append(event)
                if event.get("event") == "ready":
                    self.ready = event
                    self._ready.set()
        self._ready.set()  # EOF: wake a waiter, who then sees the exit

    def _drain_stderr(self, stream: IO[str] | None) -> None:
        if stream is None:
            return
        for line in stream:
            self.stderr_tail.append(line.rstrip("\n"))

    # ------------------------------------------------------------------------------------------------ API

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def ports(self) -> dict[int, int]:
        """sysid → the UDP port that vehicle's socket is bound to."""
        return {int(v["sysid"]): int(v["port"]) for v in self.ready.get("vehicles", [])}

    @property
    def sysids(self) -> list[int]:
        return [int(v["sysid"]) for v in self.ready.get("vehicles", [])]

    @property
    def status_lines(self) -> list[str]:
        return [line for line in self.stderr_tail if line.startswith("sitl_mock t=")]

    def running(self) -> bool:
        return self.popen.poll() is None

    def wait_ready(self, timeout: float) -> None:
        if not self._ready.wait(timeout) or not self.ready:
            status = self.popen.poll()
            if status is None:
                self.popen.kill()
                self.popen.wait()
            if self.popen.stdin is not None:
                with contextlib.suppress(OSError):
                    self.popen.stdin.close()
            tail = "\n".join(list(self.stderr_tail)[-20:])
            raise FleetStartError(f"sitl_mock {' '.join(self.args)} was not ready "
                                  f"(exit status {self.popen.returncode}):\n{tail}")

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> int:
        """SIGTERM, wait up to ``timeout`` s (then SIGKILL); the exit status (0 after a clean stop)."""
        if self.returncode is not None:
            return self.returncode
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        for thread in self._threads:
            thread.join(timeout=2.0)
        if self.popen.stdin is not None:
            with contextlib.suppress(OSError):
                self.popen.stdin.close()  # the lifeline (the fleet has ended: nobody reads it)
        self.returncode = self.popen.returncode
        return self.returncode

    def __enter__(self) -> FleetProcess:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.stop()


def start_fleet(args: Sequence[str], *, timeout: float = READY_TIMEOUT_S, command: Sequence[str] | None = None,
                env: dict[str, str] | None = None, cwd: str | None = None, lifeline: bool = True) -> FleetProcess:
    """Run ``python -m sitl_mock *args`` and return once it is ready (its sockets are bound).

    ``command`` replaces ``[sys.executable, "-m", "sitl_mock"]``, e.g. ``["swarm-alloc", "sim"]``. ``lifeline``:
    the fleet ends when this process does (module docstring); False for a fleet meant to outlive it.
    """
    command = [*(command or [sys.executable, "-m", "sitl_mock"]), *(["--exit-with-stdin"] if lifeline else []), *args]
    popen = subprocess.Popen(command, stdin=subprocess.PIPE if lifeline else subprocess.DEVNULL,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1,
                             env={**os.environ, **(env or {})}, cwd=cwd)
    fleet = FleetProcess(popen, args)
    started = time.monotonic()
    fleet.wait_ready(max(0.0, timeout - (time.monotonic() - started)))
    return fleet
