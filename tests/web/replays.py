"""A lockstep replay (the real ``sitl_mock`` fleet as a subprocess, the station, the store) with the ``web``
operator, run in a thread of this process so that a test can reach into the estimator, and the console's HTTP API
for the test to talk to (as the page does: token header, JSON body)."""

from __future__ import annotations

import json
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

from swarm_alloc.mission import find_mission, load_mission
from swarm_alloc.station.replay import run_replay
from swarm_alloc.web import WebOperator, serving

CAPABLE = [set(d.capabilities) for d in load_mission(find_mission("demo")).drones]


def an_edit(flows: list[list[int]], demand: list[int]) -> list[list[int]]:
    """A plan the fleet can fly instead of ``flows``: one unit moved to another capable drone with room, else two
    drones trading units, else one unit less (the station learns the whole decision: work may be left undone)."""
    x = [row[:] for row in flows]
    m, n = len(x), len(x[0])
    load = [sum(x[i][j] for i in range(m)) for j in range(n)]
    for i in range(m):
        for j in range(n):
            for k in range(n):
                if x[i][j] and k != j and load[k] < demand[k] and i in CAPABLE[k]:
                    x[i][j] -= 1
                    x[i][k] += 1
                    return x
    for i in range(m):
        for i2 in range(m):
            for j in range(n):
                for k in range(n):
                    if i != i2 and j != k and x[i][j] and x[i2][k] and i in CAPABLE[k] and i2 in CAPABLE[j]:
                        x[i][j] -= 1
                        x[i2][k] -= 1
                        x[i][k] += 1
                        x[i2][j] += 1
                        return x
    i, j = next((i, j) for i in range(m) for j in range(n) if x[i][j])
    x[i][j] -= 1
    return x


def mission_with(folder: Path, learning: str, **lines: str) -> Path:
    """The demo mission with its ``[learning]`` table replaced by ``learning``, and each line that sets a key of
    ``lines`` set to its value instead (e.g. ``decision_period_s="600.0"``)."""
    text = Path(find_mission("demo")).read_text()
    for key, value in lines.items():
        text = "\n".join(f"{key} = {value}" if line.split("=")[0].strip() == key else line
                         for line in text.splitlines()) + "\n"
    head, _, _ = text.partition("[learning]")
    path = folder / "demo-console.toml"
    path.write_text(head + "[learning]\n" + learning)
    return path


class ConsoleReplay:
    """``run_replay(mission, …, operator=web)`` in a thread; :meth:`get` / :meth:`post` talk to its console."""

    def __init__(self, mission: Path, out: Path, *, seed: int, duration: float) -> None:
        self.out = out
        self.operator = WebOperator(push_interval_s=0.1)
        self.error: BaseException | None = None
        self.result: Any = None

        def run() -> None:
            try:
                self.result = run_replay(str(mission), seed=seed, out_dir=out, duration=duration, progress=False,
                                         operator=self.operator, console=lambda s: serving(self.operator, s))
            except BaseException as error:  # re-raised in the test by join()
                self.error = error

        self.thread = threading.Thread(target=run, name="console replay", daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 120
        while self.operator.server is None or self.operator.server.guard is None:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                self.join()
                raise AssertionError("the replay's console never started")
            time.sleep(0.05)
        self.base = self.operator.server.guard.origin()
        self.token = self.operator.token

    @property
    def url(self) -> str:
        return f"{self.base}/?token={self.token}"

    @property
    def running(self) -> bool:
        return self.thread.is_alive()

    def get(self) -> dict[str, Any] | None:
        """The console's state, or None once it has closed (the replay ended)."""
        try:
            with urllib.request.urlopen(f"{self.base}/api/state?token={self.token}", timeout=30) as response:
                state: dict[str, Any] = json.loads(response.read())
                return state
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            return None

    def post(self, path: str, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        request = urllib.request.Request(self.base + path, data=json.dumps(body).encode(), method="POST",
                                         headers={"Content-Type": "application/json", "X-Console-Token": self.token})
        try:
            with urllib.request.urlopen(request, timeout=30) as response:
                return response.status, json.loads(response.read())
        except urllib.error.HTTPError as error:
            return error.code, json.loads(error.read())

    def answer_all(self, state: dict[str, Any]) -> None:
        """Rate a pending review good and skip a pending question (409: answered or timed out meanwhile)."""
        if state["review"] is not None:
            self.post("/api/rate", {"cycle": state["review"]["cycle"], "answer": "good"})
        if state["question"] is not None:
            self.post("/api/answer", {"question": state["question"]["id"], "answer": "skip"})

    def until(self, check: Callable[[dict[str, Any]], Any], what: str, timeout: float = 180.0) -> Any:
        """Poll the state until ``check`` returns something true (answering nothing meanwhile)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            state = self.get()
            if state is None:
                self.join()
                raise AssertionError(f"the replay ended before {what}")
            found = check(state)
            if found:
                return found
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}")

    def finish(self, timeout: float = 240.0) -> dict[str, Any]:
        """Answer everything until the replay ends; its report."""
        deadline = time.monotonic() + timeout
        while self.running and time.monotonic() < deadline:
            state = self.get()
            if state is not None:
                self.answer_all(state)
            time.sleep(0.05)
        self.join()
        report: dict[str, Any] = json.loads((self.out / "report.json").read_text())
        return report

    def join(self) -> None:
        self.thread.join(timeout=60)
        if self.error is not None:
            raise self.error
        assert not self.thread.is_alive(), "the replay did not end"
