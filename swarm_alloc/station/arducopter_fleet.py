"""A fleet of real ArduCopter SITL vehicles, started by the project: one process per drone of a mission.

``ArduCopterFleet(binary, mission, gcs=("127.0.0.1", port), speedup=10)`` starts, per drone of the mission,
ArduPilot's own SITL binary in a temporary working directory of its own (it writes ``eeprom.bin``, ``logs/``
there; removed on stop) with the drone's system id, its home from the mission (lat, lon, alt, heading 0),
instance ``-I first_instance + j`` (the binary always binds UDP 5501+10·I and TCP 5762+10·I, 5763+10·I on
all interfaces: concurrent fleets need instance ranges apart) and its MAVLink sent to the ground station at
``gcs`` (``--serial0 udpclient:HOST:PORT``: the station binds first, every vehicle sends to its one port).
Parameters: ArduPilot's SITL defaults (``copter.parm`` beside the binary unless ``defaults`` says otherwise),
``--wipe`` each start, and the drone's battery from the mission (``battery_wh`` at a 3-cell pack's nominal
11.1 V: ``SIM_BATT_CAP_AH`` and ``BATT_CAPACITY``). The pack has the mission's capacity, but it drains at the
SITL's own draw (its small default copter), not at the mission's ``hover_w``: about 2 % per simulated minute
airborne for the demo's 450 Wh, where ArduPilot's default 3.3 Ah pack is at 25 % after ≈ 6 minutes.

The binary: ``--arducopter PATH``, else the environment variable ``SWARM_ALLOC_ARDUCOPTER``, else
``../shared/autopilots/arducopter-sitl/arducopter`` beside the repository (:func:`find_arducopter`).
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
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
#: a 3-cell lithium pack's nominal voltage, V (the SITL battery's cells)
PACK_NOMINAL_V = 11.1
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

    def command(self, j: int, battery_parm: Path | None = None) -> list[str]:
        """The command line of drone ``j`` of the mission (``battery_parm``: its battery's parameter file)."""
        drone = self.mission.drones[j]
        defaults = str(self.defaults or self.binary.with_name("copter.parm"))
        if battery_parm is not None:
            defaults += f",{battery_parm}"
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
            amp_hours = drone.battery_wh / PACK_NOMINAL_V
            battery = workdir / "battery.parm"
            battery.write_text(f"SIM_BATT_CAP_AH {amp_hours:.3f}\nBATT_CAPACITY {round(amp_hours * 1000)}\n")
            popen = subprocess.Popen(self.command(j, battery), cwd=workdir, stdin=subprocess.DEVNULL, stdout=log,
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


class LossyRelay:
    """A UDP relay between a fleet and its ground station that loses each datagram with probability ``loss``,
    each way (seeded: one generator per direction). The vehicles send to :attr:`port`; what the station sends
    back goes to every vehicle heard (each keeps what is addressed to its system id). ``passed``/``dropped``:
    datagrams per direction (``"up"`` vehicles → station, ``"down"`` back)."""

    def __init__(self, station: tuple[str, int], loss: float, seed: int) -> None:
        if not 0.0 <= loss < 1.0:
            raise InputFileError("faults.loss", "", "a probability in [0, 1)", loss)
        self.station = station
        self.loss = loss
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        for sock in (self.front, self.back):
            sock.settimeout(0.1)
        self.vehicles: set[tuple[str, int]] = set()
        self.passed = {"up": 0, "down": 0}
        self.dropped = {"up": 0, "down": 0}
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._up, args=(random.Random(f"{seed}-up"),), daemon=True),
            threading.Thread(target=self._down, args=(random.Random(f"{seed}-down"),), daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    @property
    def port(self) -> int:
        """The port the vehicles send to."""
        return int(self.front.getsockname()[1])

    def _up(self, rng: random.Random) -> None:
        while not self._stop.is_set():
            try:
                data, address = self.front.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            self.vehicles.add(address)
            if rng.random() < self.loss:
                self.dropped["up"] += 1
                continue
            self.passed["up"] += 1
            self.back.sendto(data, self.station)

    def _down(self, rng: random.Random) -> None:
        while not self._stop.is_set():
            try:
                data, _address = self.back.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            for vehicle in list(self.vehicles):
                if rng.random() < self.loss:
                    self.dropped["down"] += 1
                    continue
                self.passed["down"] += 1
                self.front.sendto(data, vehicle)

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self.front.close()
        self.back.close()


__all__ = ["ENV_VAR", "REPO_RELATIVE", "ArduCopterFleet", "LossyRelay", "default_arducopter", "find_arducopter"]
