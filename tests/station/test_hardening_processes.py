"""Processes never outlive their owner: SIGTERM and SIGKILL of ``swarm-alloc replay`` leave no ``sitl_mock`` fleet
process after 6 s (SIGTERM unwinds the run as Ctrl-C does; after SIGKILL the fleet sees its lifeline close), and
SIGTERM ends ``swarm-alloc gcs`` cleanly."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from ..processes import LineProcess

pytestmark = pytest.mark.timeout(180)

#: what the issue asks: no fleet process left this long after the replay was told to end
GONE_WITHIN_S = 6.0


def _replay_with_its_fleet(out: Path) -> tuple[subprocess.Popen[str], list[psutil.Process]]:
    """A replay running in lockstep, and its fleet subprocess (found before any kill)."""
    replay = subprocess.Popen([sys.executable, "-m", "swarm_alloc", "replay", "demo", "--out", str(out),
                               "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 90
    fleets: list[psutil.Process] = []
    while not fleets and time.monotonic() < deadline and replay.poll() is None:
        fleets = [p for p in psutil.Process(replay.pid).children(recursive=True) if "sitl_mock" in _cmdline(p)]
        time.sleep(0.05)
    assert fleets, f"the replay started no fleet (exit status {replay.poll()})"
    while not (out / "station.db").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # flying: the station is stepping the fleet's virtual time
    assert replay.poll() is None and all(f.is_running() for f in fleets)
    return replay, fleets


def _cmdline(process: psutil.Process) -> str:
    try:
        return " ".join(process.cmdline())
    except psutil.Error:
        return ""


def _running(process: psutil.Process) -> bool:
    """Still running: an exited process not yet reaped (a zombie: no code, no sockets) counts as gone."""
    try:
        return process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _assert_gone(fleets: list[psutil.Process]) -> None:
    deadline = time.monotonic() + GONE_WITHIN_S
    while any(_running(p) for p in fleets) and time.monotonic() < deadline:
        time.sleep(0.05)
    alive = [p for p in fleets if _running(p)]
    for process in alive:  # a failed test leaves nothing running
        process.kill()
    assert not alive, f"fleet processes still running {GONE_WITHIN_S} s after their replay ended: {alive}"


def test_sigterm_of_a_replay_stops_its_fleet_and_ends_the_replay_as_interrupted(tmp_path: Path) -> None:
    replay, fleets = _replay_with_its_fleet(tmp_path / "replay")
    replay.send_signal(signal.SIGTERM)
    output, _ = replay.communicate(timeout=60)
    _assert_gone(fleets)
    assert replay.returncode == 130, output  # unwound as Ctrl-C does, not killed by the signal (−15)
    assert "Traceback" not in output
    assert (tmp_path / "replay" / "fleet-summary.json").exists()  # the fleet stopped as on a clean stop


def test_sigkill_of_a_replay_leaves_no_fleet_process_after_6_s(tmp_path: Path) -> None:
    replay, fleets = _replay_with_its_fleet(tmp_path / "replay")
    replay.kill()
    replay.communicate(timeout=60)
    assert replay.returncode == -signal.SIGKILL
    _assert_gone(fleets)


def test_sigterm_of_the_gcs_ends_it_cleanly(tmp_path: Path) -> None:
    gcs = LineProcess.swarm_alloc("gcs", "--connect", "udpin:127.0.0.1:0", "--mission", "demo", "--operator", "sim",
                                  "--db", str(tmp_path / "gcs.db"), "--wait", "120")
    try:
        gcs.wait_for(r"listening on \S+:\d+")
        gcs.popen.send_signal(signal.SIGTERM)
        assert gcs.popen.wait(30) == 130
        gcs.drain()
        assert not any("Traceback" in line for line in gcs.seen), gcs.seen
    finally:
        gcs.stop()
