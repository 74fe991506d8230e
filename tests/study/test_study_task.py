"""The task's watchdog: past its timeout it stops the replay's fleet (its own children naming the folder)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from swarm_alloc.study.task import _Watchdog


def test_the_watchdog_stops_only_the_fleet_of_its_own_folder_after_the_timeout(tmp_path: Path) -> None:
    mine, other = tmp_path / "mine", tmp_path / "other"
    sleeper = "import sys, time; time.sleep(60)"
    fleet = subprocess.Popen([sys.executable, "-c", sleeper, "--summary", str(mine / "fleet-summary.json")])
    bystander = subprocess.Popen([sys.executable, "-c", sleeper, "--summary", str(other / "fleet-summary.json")])
    try:
        with _Watchdog(0.5, mine) as watchdog:
            assert fleet.wait(timeout=30) != 0
        assert watchdog.fired
        assert bystander.poll() is None
    finally:
        for process in (fleet, bystander):
            process.kill()
            process.wait()


def test_a_watchdog_that_is_left_in_time_does_nothing(tmp_path: Path) -> None:
    with _Watchdog(30.0, tmp_path) as watchdog:
        time.sleep(0.05)
    assert not watchdog.fired
    with _Watchdog(None, tmp_path) as idle:
        pass
    assert not idle.fired

