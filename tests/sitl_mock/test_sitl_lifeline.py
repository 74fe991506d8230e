"""A fleet never outlives the process that started it: its stdin lifeline reaching end of file stops it, however
its launcher ended (SIGKILL included); bytes on the lifeline and a fleet started by hand are left alone."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from sitl_mock.process import start_fleet
from sitl_mock.runner import RunConfig, start_in_process
from sitl_mock.scenario import scenario_from_options

#: what the issue asks: no fleet process left this long after its owner died
GONE_WITHIN_S = 6.0


def test_end_of_file_on_the_lifeline_stops_the_loop() -> None:
    read_end, write_end = os.pipe()
    running = start_in_process(scenario_from_options(sysids=[1]), config=RunConfig(
        gcs=None, listen=("127.0.0.1", 0), status_s=0, lifeline=read_end))
    try:
        os.write(write_end, b"anything\n")  # bytes are no reason to stop
        time.sleep(0.5)
        assert not running.runner.stopping and running.runner.orphaned is None
        os.close(write_end)
        deadline = time.monotonic() + GONE_WITHIN_S
        while not running.runner.stopping and time.monotonic() < deadline:
            time.sleep(0.05)
        assert running.runner.stopping
        assert "end of file" in (running.runner.orphaned or "")
    finally:
        running.stop()
        os.close(read_end)


def _running(process: psutil.Process) -> bool:
    """Still running: an exited process not yet reaped (a zombie, its parent gone) counts as gone."""
    try:
        return process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


LAUNCHER = textwrap.dedent("""
    import sys, time
    from sitl_mock.process import start_fleet
    fleet = start_fleet(["--drones", "2", "--listen", "127.0.0.1:0", "--status-s", "0",
                         "--summary", sys.argv[1], *sys.argv[2:]])
    print(fleet.pid, flush=True)
    time.sleep(600)
""")


@pytest.mark.parametrize("mode", ["paced", "lockstep"])
def test_a_fleet_whose_launcher_is_killed_9_ends_by_itself(tmp_path: Path, mode: str) -> None:
    summary = tmp_path / "summary.json"
    launcher = subprocess.Popen([sys.executable, "-c", LAUNCHER, str(summary), *(["--lockstep"] if mode == "lockstep"
                                                                                 else [])],
                                stdout=subprocess.PIPE, text=True)
    fleet: psutil.Process | None = None
    try:
        assert launcher.stdout is not None
        fleet = psutil.Process(int(launcher.stdout.readline()))
        assert fleet.is_running() and fleet.ppid() == launcher.pid
        os.kill(launcher.pid, signal.SIGKILL)
        launcher.wait(30)
        deadline = time.monotonic() + GONE_WITHIN_S
        while _running(fleet) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _running(fleet), f"the fleet outlived its launcher by {GONE_WITHIN_S} s"
        assert json.loads(summary.read_text())["link"]  # it stopped as it does on SIGTERM: the summary is written
    finally:
        if launcher.poll() is None:
            launcher.kill()
        if fleet is not None and _running(fleet):
            fleet.kill()


def test_a_fleet_started_without_a_lifeline_keeps_running_when_stdin_closes(tmp_path: Path) -> None:
    fleet = start_fleet(["--drones", "1", "--listen", "127.0.0.1:0", "--status-s", "0"], lifeline=False)
    try:
        time.sleep(1.0)
        assert fleet.running()
        assert "--exit-with-stdin" not in fleet.popen.args
    finally:
        assert fleet.stop() == 0


def test_the_launcher_gives_every_fleet_a_lifeline_and_stops_it_cleanly() -> None:
    with start_fleet(["--drones", "1", "--listen", "127.0.0.1:0", "--status-s", "0"]) as fleet:
        assert "--exit-with-stdin" in fleet.popen.args and fleet.popen.stdin is not None
    assert fleet.returncode == 0
    stopped = [e for e in fleet.events if e.get("event") == "stopped"]
    assert stopped and stopped[0]["orphaned"] is None  # stopped by SIGTERM, not orphaned
