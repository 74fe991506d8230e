"""A live console to test against: ``swarm-alloc gcs --operator web`` flying a ``swarm-alloc sim`` fleet (both
real subprocesses on loopback, ports picked by the OS), and headless Chromium from the system's packages driven
by Playwright (no browser download).
"""

from __future__ import annotations

import os
import shutil
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from ..processes import LineProcess

#: Debian's chromium package (installed by .ci/run); SWARM_ALLOC_CHROMIUM names another
DEBIAN_CHROMIUM = "/usr/bin/chromium"
HOW_TO_RUN = ("the browser tests need a headless Chromium: install Debian's (apt-get install -y chromium) "
              "or set SWARM_ALLOC_CHROMIUM=/path/to/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
]
#: the fleet and the station run this many times faster than real time (a 60 s decision period ≈ 3 s)
SPEEDUP = 20.0
#: the drone the fleet kills (it stops sending anything) at this mission time, s: early, so that the station
#: knows it lost before it has to plan around it (uploads to a dead drone cost the link's timeouts)
KILLED, KILLED_AT_S = 5, 30.0
#: the MAVLink 2 signing key the station and the fleet share (64 hex digits)
SIGN_KEY = "5a" * 32


def _spawn(args: list[str], cwd: Path) -> LineProcess:
    return LineProcess.swarm_alloc(*args, cwd=cwd)


def in_ci() -> bool:
    """Whether the tests run in CI (``CI=true``, as .ci/run and CI services set it)."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def find_chromium() -> str:
    """The browser the tests drive: $SWARM_ALLOC_CHROMIUM if set, else Debian's chromium (or one on the PATH).

    None found: the browser tests skip, saying how to run them; in CI (``CI=true``) they fail instead, so that a
    missing browser cannot pass for a green run."""
    wanted = os.environ.get("SWARM_ALLOC_CHROMIUM")
    found = shutil.which(wanted) if wanted else shutil.which(DEBIAN_CHROMIUM) or shutil.which("chromium")
    if found is not None:
        return found
    missing = f"SWARM_ALLOC_CHROMIUM={wanted} is not an executable" if wanted else f"no {DEBIAN_CHROMIUM}"
    if in_ci():
        pytest.fail(f"{missing}: {HOW_TO_RUN} (CI=true: a missing browser fails the run)", pytrace=False)
    pytest.skip(f"{missing}: {HOW_TO_RUN}")


@dataclass
class LiveConsole:
    """The running station (its console URL, token and store) and the fleet it flies."""

    url: str
    base: str
    token: str
    db: Path
    gcs: LineProcess
    fleet: LineProcess
    folder: Path
    mavlink_port: int

    def query(self, sql: str, *params: Any) -> list[tuple[Any, ...]]:
        """Read the station's store (SQLite in WAL mode: a reader never blocks the station)."""
        with sqlite3.connect(f"file:{self.db}?mode=ro", uri=True, timeout=10) as db:
            return db.execute(sql, params).fetchall()


@pytest.fixture(scope="module")
def live_console(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveConsole]:
    from swarm_alloc.station.scenario_export import write_scenario
    from swarm_alloc.station.session import resolve_mission

    folder = tmp_path_factory.mktemp("console")
    # the demo mission in normal mode: the station plans with its estimate (no experiment search), so the next
    # question comes a few seconds after an answer even on a busy machine
    demo = resolve_mission("demo")
    text = Path(demo.path).read_text()
    assert 'mode = "experiment"' in text
    mission_path = folder / "demo-normal.toml"
    mission_path.write_text(text.replace('mode = "experiment"', 'mode = "normal"'))
    mission = resolve_mission(str(mission_path))
    write_scenario(mission, folder / "scenario.toml", seed=mission.seed)
    db = folder / "station.db"
    gcs = _spawn(["gcs", "--connect", "udpin:127.0.0.1:0", "--mission", str(mission_path), "--operator", "web",
                  "--db", str(db), "--speedup", str(SPEEDUP), "--duration", "36000", "--wait", "60",
                  "--sign-key", SIGN_KEY], folder)
    fleet: LineProcess | None = None
    try:
        port = gcs.wait_for(r"listening on udpin:127\.0\.0\.1:(\d+)").group(1)
        fleet = _spawn(["sim", "--scenario", str(folder / "scenario.toml"), "--gcs", f"127.0.0.1:{port}",
                        "--speedup", str(SPEEDUP), "--kill", f"{KILLED}@{KILLED_AT_S}", "--sign-key", SIGN_KEY],
                       folder)
        found = gcs.wait_for(r"console: (http://127\.0\.0\.1:\d+)/\?token=([\w-]+)")
        yield LiveConsole(found.group(0).split(" ", 1)[1], found.group(1), found.group(2), db, gcs, fleet, folder,
                          int(port))
    finally:
        gcs.stop()
        if fleet is not None:
            fleet.stop()


@pytest.fixture(scope="module")
def browser_context(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """Headless Chromium with a fresh profile (``--user-data-dir``), through Playwright's sync API."""
    from playwright.sync_api import sync_playwright

    chromium = find_chromium()
    profile = tmp_path_factory.mktemp("chromium-profile")
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(profile), executable_path=chromium, headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1600, "height": 1000},
        )
        try:
            yield context
        finally:
            context.close()
