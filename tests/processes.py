"""A real subprocess for the tests that run the project's commands (``python -m swarm_alloc gcs …``): its output
(stdout and stderr, one stream) is read line by line on a thread, so that it never blocks on a full pipe, and a
test waits for the line it needs with :meth:`LineProcess.wait_for`."""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

#: lines of output an error message shows
TAIL = 40


class LineProcess:
    """A subprocess whose output lines are collected by a thread; :attr:`seen` holds the lines read so far."""

    def __init__(self, args: list[str], *, cwd: Path | None = None) -> None:
        self.args = args
        self.popen = subprocess.Popen(args, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, bufsize=1)
        self.seen: list[str] = []
        self._lines: queue.Queue[str] = queue.Queue()
        self._matched: set[int] = set()  # indices in ``seen`` of the lines wait_for returned
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    @classmethod
    def swarm_alloc(cls, *args: str, cwd: Path | None = None) -> LineProcess:
        """``python -m swarm_alloc <args>`` with the interpreter the tests run in."""
        return cls([sys.executable, "-m", "swarm_alloc", *args], cwd=cwd)

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            self._lines.put(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout: float = 60.0) -> re.Match[str]:
        """The first line matching ``pattern`` (a regular expression, searched) that no earlier call returned,
        among the lines already seen or, waiting up to ``timeout`` s, the next ones. Each call consumes the line
        it returns: waiting n times for a pattern is waiting for n such lines. ``match.string`` is the line."""
        regex = re.compile(pattern)
        for index, line in enumerate(self.seen):
            if index not in self._matched and (found := regex.search(line)) is not None:
                self._matched.add(index)
                return found
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._lines.get(timeout=0.2)
            except queue.Empty:
                if not self._reader.is_alive():  # end of its output, all of it read
                    break
                if self.popen.poll() is not None:  # exited: read what is left (a child of its may hold the pipe)
                    self._reader.join(timeout=1.0)
                    if self._reader.is_alive():
                        break
                continue
            self.seen.append(line)
            if (found := regex.search(line)) is not None:
                self._matched.add(len(self.seen) - 1)
                return found
        status = self.popen.poll()
        state = "still running" if status is None else f"exited with status {status}"
        command = " ".join([Path(self.args[0]).name, *self.args[1:4]])
        raise AssertionError(f"{command} …: no line matching {pattern!r} within {timeout} s "
                             f"({state}); its last lines:\n" + "\n".join(self.seen[-TAIL:]))

    def drain(self, quiet_s: float = 0.5) -> None:
        """Move the lines already printed into :attr:`seen` (until none comes for ``quiet_s``)."""
        while True:
            try:
                self.seen.append(self._lines.get(timeout=quiet_s))
            except queue.Empty:
                return

    def kill9(self) -> None:
        """``kill -9``: no clean-up in the process; what it printed before dying is kept in :attr:`seen`."""
        os.kill(self.popen.pid, signal.SIGKILL)
        self.popen.wait(timeout=30)
        self.drain()

    def stop(self) -> None:
        """Terminate it (SIGTERM, then SIGKILL after 10 s) if it still runs."""
        if self.popen.poll() is None:
            self.popen.terminate()
            try:
                self.popen.wait(10)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(10)
