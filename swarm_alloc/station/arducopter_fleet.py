"""A fleet of real ArduCopter SITL vehicles, started by the project: one process per drone of a mission.

``ArduCopterFleet(binary, mission, gcs=("127.0.0.1", port), speedup=10)`` starts, per drone of the mission,
ArduPilot's own SITL binary in a temporary working directory of its own (it writes ``eeprom.bin``, ``logs/``
there; removed on stop) with the drone's system id, its home from the mission (lat, lon, alt, heading 0),
instance ``-I first_instance + j`` (the binary always binds UDP 5501+10·I and TCP 5762+10·I, 5763+10·I on
all interfaces: concurrent fleets need instance ranges apart) and its MAVLink sent to the ground station at
``gcs`` (``--serial0 udpclient:HOST:PORT``: the station binds first, every vehicle sends to its one port).
Parameters: ArduPilot's SITL defaults (``copter.parm`` beside the binary unless ``defaults`` says otherwise),
``--wipe`` each start.

The binary: ``--arducopter PATH``, else the environment variable ``SWARM_ALLOC_ARDUCOPTER``, else
``../shared/autopilots/arducopter-sitl/arducopter`` beside the repository (:func:`find_arducopter`).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from swarm_alloc.errors import InputFileError, StationError

#: the environment variable naming the ArduCopter SITL binary
ENV_VAR = "SWARM_ALLOC_ARDUCOPTER"
#: where the binary is looked for when neither an option nor the environment names it: relative to the
#: repository's folder (the project's shared folder beside it)
REPO_RELATIVE = Path("..") / "shared" / "autopilots" / "arducopter-sitl" / "arducopter"
#: how long stop() waits after SIGTERM before it kills, s
STOP_TIMEOUT_S = 5.0


def repository_root() -> Path:
    """The repository's folder (the one holding ``pyproject.toml``)."""
    return Path(__file__).resolve().parents[2]


def default_arducopter() -> Path:
    """The binary's default path: ``$SWARM_ALLOC_ARDUCOPTER``, else :data:`REPO_RELATIVE` from the repository."""
    named = os.environ.get(ENV_VAR)
    return Path(named) if named else (repository_root() / REPO_RELATIVE).resolve()


def find_arducopter(path: str | os.PathLike[str] | None = None) -> Path:
    """The ArduCopter SITL binary to run: ``path``, else :func:`default_arducopter`; ``InputFileError`` when
    it is not an executable file (the message says how to point at one)."""
    binary = Path(path) if path is not None else default_arducopter()
    if not binary.is_file() or not os.access(binary, os.X_OK):
        raise InputFileError(
            str(binary), "", f"the ArduCopter SITL binary (an executable file; pass --arducopter PATH or set {ENV_VAR})"
        )
    return binary.resolve()


@dataclass
class Vehicle:
    """One started vehicle: its process, working directory, instance and log file."""

    sysid: int
    instance: int
    workdir: Path
    popen: subprocess.Popen[bytes]
    log: IO[bytes]
    killed: bool = False


@dataclass
class ArduCopterFleet:
    """The started vehicles of one mission (module docstring); a context manager that stops them all."""

    binary: Path
    mission: Any
    gcs: tuple[str, int]
    speedup: float = 10.0
    first_instance: int = 0
    defaults: Path | None = None
    vehicles: dict[int, Vehicle] = field(default_factory=dict)

    def __enter__(self) -> ArduCopterFleet:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def command(self, j: int) -> list[str]:
        """The command line of drone ``j`` of the mission."""
        drone = self.mission.drones[j]
        defaults = self.defaults or self.binary.with_name("copter.parm")
        home = drone.home
        return [
            str(self.binary), "--wipe", "--model", "+", "--speedup", f"{self.speedup:g}", "--sysid", str(drone.sysid),
            "--home", f"{home.lat:.7f},{home.lon:.7f},{home.alt:g},0", "--defaults", str(defaults),
            "-I", str(self.first_instance + j), "--serial0", f"udpclient:{self.gcs[0]}:{self.gcs[1]}",
        ]

    def start(self) -> None:
        """Start every drone's vehicle; ``StationError`` if one exits at once."""
        for j, drone in enumerate(self.mission.drones):
            workdir = Path(tempfile.mkdtemp(prefix=f"arducopter-{drone.sysid}-"))
            log = (workdir / "sitl.log").open("wb")
            popen = subprocess.Popen(self.command(j), cwd=workdir, stdin=subprocess.DEVNULL, stdout=log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
            self.vehicles[drone.sysid] = Vehicle(drone.sysid, self.first_instance + j, workdir, popen, log)
        time.sleep(0.2)
        for vehicle in self.vehicles.values():
            if vehicle.popen.poll() is not None:
                tail = (vehicle.workdir / "sitl.log").read_bytes()[-400:].decode("utf-8", "replace")
                self.stop()
                raise StationError(f"ArduCopter SITL of drone {vehicle.sysid} exited at once "
                                   f"(status {vehicle.popen.returncode}): {tail.strip()}")

    def kill(self, sysid: int) -> None:
        """Kill drone ``sysid``'s vehicle at once (SIGKILL): it stops answering, mid-air or not."""
        vehicle = self.vehicles[sysid]
        vehicle.killed = True
        if vehicle.popen.poll() is None:
            vehicle.popen.kill()
            vehicle.popen.wait()

    def stop(self) -> dict[int, int | None]:
        """Stop every vehicle (SIGTERM, then SIGKILL after :data:`STOP_TIMEOUT_S`), remove the working
        directories; returns each vehicle's exit status."""
        for vehicle in self.vehicles.values():
            if vehicle.popen.poll() is None:
                vehicle.popen.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        statuses: dict[int, int | None] = {}
        for sysid, vehicle in self.vehicles.items():
            try:
                vehicle.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                vehicle.popen.kill()
                vehicle.popen.wait()
            statuses[sysid] = vehicle.popen.returncode
            vehicle.log.close()
            shutil.rmtree(vehicle.workdir, ignore_errors=True)
        self.vehicles.clear()
        return statuses


__all__ = ["ENV_VAR", "REPO_RELATIVE", "ArduCopterFleet", "default_arducopter", "find_arducopter"]
