"""``swarm-alloc bench upload``: mission upload time, our link beside MAVSDK and a plain pymavlink loop.

Each ground station gets its own simulated fleet (``python -m sitl_mock``, the same scenario: N vehicles
sending to the station's UDP port) and runs the same cases: 1 vehicle × 20 items, 1 × 200, and 10 vehicles ×
200 items uploaded concurrently. Times are medians over ``--reps`` runs (after one warm-up upload per
vehicle). Ratios are ours / the peer's (< 1: we are faster). The machine is shared: figures are noisy.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import shlex
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Awaitable, Callable
from typing import Any

DEFAULT_FLEET_CMD = "{python} -m sitl_mock --drones {n} --gcs 127.0.0.1:{port} --flavor {flavor}"
CASES: tuple[tuple[int, int], ...] = ((1, 20), (1, 200), (10, 200))  # (vehicles, items)
CLIENTS = ("link", "mavsdk", "pymavlink")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--reps", type=int, default=7, help="timed runs per case (median reported), default 7")
    parser.add_argument("--vehicles", type=int, default=10, help="vehicles in the concurrent case, default 10")
    parser.add_argument("--flavor", choices=("px4", "ardupilot"), default="px4", help="sitl_mock flavor")
    parser.add_argument("--clients", default=",".join(CLIENTS), help=f"comma-separated subset of {CLIENTS}")
    parser.add_argument("--fleet-cmd", default=DEFAULT_FLEET_CMD,
                        help="command starting the vehicles; {python} {n} {port} {flavor} are filled in")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 free right now (for peers that cannot bind port 0 themselves)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@contextlib.contextmanager
def fleet(command: str, n: int, port: int, flavor: str) -> Any:
    """Run the vehicles' process for the duration of the block."""
    argv = shlex.split(command.format(python=shlex.quote(sys.executable), n=n, port=port, flavor=flavor))
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        yield process
    finally:
        process.terminate()
        try:
            process.wait(5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def waypoint_rows(n: int, sysid: int) -> list[tuple[int, int, int, int, int, float, int, int, float]]:
    """(seq, frame, command, current, autocontinue, hold, x, y, z) of an n-item waypoint mission."""
    return [(i, 6, 16, int(i == 0), 1, 0.0, 473977000 + 100 * i + sysid, 85456000 - 100 * i, 20.0 + i % 5)
            for i in range(n)]


async def _timed(case: Callable[[], Awaitable[None]], reps: int) -> list[float]:
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        await case()
        times.append(time.perf_counter() - start)
    return times


# ---------------------------------------------------------------- our link


async def bench_link(args: argparse.Namespace, cases: tuple[tuple[int, int], ...]) -> dict[str, list[float]]:
    from link import GroundLink, MissionItem

    def mission(n: int, sysid: int) -> list[MissionItem]:
        return [MissionItem(seq=r[0], frame=r[1], command=r[2], current=r[3], autocontinue=r[4], param1=r[5],
                            x=r[6], y=r[7], z=r[8]) for r in waypoint_rows(n, sysid)]

    out: dict[str, list[float]] = {}
    async with GroundLink("udpin:127.0.0.1:0", lost_after_s=30) as gl:
        assert gl.local_port is not None
        with fleet(args.fleet_cmd, args.vehicles, gl.local_port, args.flavor):
            sysids = list(range(1, args.vehicles + 1))
            await asyncio.gather(*(gl.wait_vehicle(s, 30) for s in sysids))
            await asyncio.gather(*(gl.upload_mission(s, mission(5, s)) for s in sysids))  # warm-up
            for vehicles, items in cases:
                targets = sysids[:vehicles]
                missions = {s: mission(items, s) for s in targets}

                async def case(targets: list[int] = targets, missions: dict[int, Any] = missions) -> None:
                    await asyncio.gather(*(gl.upload_mission(s, missions[s], skip_unchanged=False) for s in targets))

                out[f"{vehicles}x{items}"] = await _timed(case, args.reps)
    return out


# ---------------------------------------------------------------- MAVSDK (native binding) as ground station


async def bench_mavsdk(args: argparse.Namespace, cases: tuple[tuple[int, int], ...]) -> dict[str, list[float]]:
    from concurrent.futures import ThreadPoolExecutor

    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    loop = asyncio.get_running_loop()
    loop.set_default_executor(ThreadPoolExecutor(max_workers=max(16, 2 * args.vehicles)))  # its calls block

    def mission(n: int, sysid: int) -> list[Any]:
        return [RawItem(seq=r[0], frame=r[1], command=r[2], current=r[3], autocontinue=r[4], param1=r[5],
                        param2=0.0, param3=0.0, param4=0.0, x=r[6], y=r[7], z=r[8], mission_type=0)
                for r in waypoint_rows(n, sysid)]

    out: dict[str, list[float]] = {}
    port = free_udp_port()
    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await drone.add_any_connection(f"udpin://127.0.0.1:{port}")
        with fleet(args.fleet_cmd, args.vehicles, port, args.flavor):
            deadline = time.monotonic() + 30
            plugins: dict[int, Any] = {}
            while len(plugins) < args.vehicles:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"MAVSDK found {len(plugins)} of {args.vehicles} vehicles")
                for system in await drone.get_systems():
                    sysid = await system.get_system_id()
                    if sysid not in plugins and await system.has_autopilot():
                        plugins[sysid] = MissionRawAsync(system)
                await asyncio.sleep(0.1)
            sysids = sorted(plugins)[: args.vehicles]
            await asyncio.gather(*(plugins[s].upload_mission(mission(5, s)) for s in sysids))  # warm-up
            for vehicles, items in cases:
                targets = sysids[:vehicles]
                missions = {s: mission(items, s) for s in targets}

                async def case(targets: list[int] = targets, missions: dict[int, Any] = missions) -> None:
                    await asyncio.gather(*(plugins[s].upload_mission(missions[s]) for s in targets))

                out[f"{vehicles}x{items}"] = await _timed(case, args.reps)
    finally:
        drone.destroy()
    return out


# ---------------------------------------------------------------- a plain pymavlink loop


class _PlainLoop:
    """What a hand-written pymavlink ground station does: one socket, answer requests, resend COUNT on silence."""

    def __init__(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.mavlink = mavlink
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.addresses: dict[int, Any] = {}

    def send(self, message: Any, sysid: int) -> None:
        self.sock.sendto(message.pack(self.mav), self.addresses[sysid])
        self.mav.seq = (self.mav.seq + 1) % 256

    def receive(self) -> list[tuple[Any, Any]]:
        try:
            data, address = self.sock.recvfrom(65536)
        except TimeoutError:
            return []
        messages = self.mav.parse_buffer(data) or []
        return [(m, address) for m in messages if m.get_type() != "BAD_DATA"]

    def wait_vehicles(self, n: int, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while len(self.addresses) < n:
            if time.monotonic() > deadline:
                raise TimeoutError(f"pymavlink loop heard {len(self.addresses)} of {n} vehicles")
            for message, address in self.receive():
                if message.get_type() == "HEARTBEAT":
                    self.addresses[message.get_srcSystem()] = address
                    heartbeat = self.mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
                    self.send(heartbeat, message.get_srcSystem())

    def upload(self, missions: dict[int, list[Any]]) -> None:
        m = self.mavlink
        pending = set(missions)
        last_sent = dict.fromkeys(missions, time.monotonic())
        for sysid, items in missions.items():
            self.send(m.MAVLink_mission_count_message(sysid, 1, len(items), 0), sysid)
        deadline = time.monotonic() + 60
        while pending:
            if time.monotonic() > deadline:
                raise TimeoutError(f"pymavlink loop: uploads to {sorted(pending)} did not finish")
            for message, _ in self.receive():
                sysid = message.get_srcSystem()
                if sysid not in pending:
                    continue
                kind = message.get_type()
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and message.seq < len(missions[sysid]):
                    r = missions[sysid][message.seq]
                    self.send(m.MAVLink_mission_item_int_message(sysid, 1, r[0], r[1], r[2], r[3], r[4], r[5], 0, 0,
                                                                 0, r[6], r[7], r[8], 0), sysid)
                    last_sent[sysid] = time.monotonic()
                elif kind == "MISSION_ACK" and message.type == 0:
                    pending.discard(sysid)
            now = time.monotonic()
            for sysid in pending:
                if now - last_sent[sysid] > 1.5:
                    self.send(m.MAVLink_mission_count_message(sysid, 1, len(missions[sysid]), 0), sysid)
                    last_sent[sysid] = now


async def bench_pymavlink(args: argparse.Namespace, cases: tuple[tuple[int, int], ...]) -> dict[str, list[float]]:
    plain = _PlainLoop()
    out: dict[str, list[float]] = {}
    try:
        with fleet(args.fleet_cmd, args.vehicles, plain.port, args.flavor):
            plain.wait_vehicles(args.vehicles, 30)
            sysids = sorted(plain.addresses)[: args.vehicles]
            plain.upload({s: waypoint_rows(5, s) for s in sysids})  # warm-up
            for vehicles, items in cases:
                missions = {s: waypoint_rows(items, s) for s in sysids[:vehicles]}
                times = []
                for _ in range(args.reps):
                    start = time.perf_counter()
                    plain.upload(missions)
                    times.append(time.perf_counter() - start)
                out[f"{vehicles}x{items}"] = times
    finally:
        plain.sock.close()
    return out


# ---------------------------------------------------------------- report


def _goal_lines(medians: dict[str, dict[str, float]], vehicles: int) -> list[str]:
    lines = []
    ours, peer = medians.get("link", {}), medians.get("mavsdk", {})
    if "1x200" in ours and "1x200" in peer:
        ratio = ours["1x200"] / peer["1x200"]
        lines.append(f"goal 1×200 ≤ 1.5 × MAVSDK: {ratio:.2f} × ({'met' if ratio <= 1.5 else 'NOT met'})")
    key = f"{vehicles}x200"
    if key in ours and key in peer:
        ratio = ours[key] / peer[key]
        lines.append(f"goal {vehicles}×200 concurrently ≤ 0.8 × MAVSDK: {ratio:.2f} × "
                     f"({'met' if ratio <= 0.8 else 'NOT met'})")
    return lines


async def _main(args: argparse.Namespace) -> dict[str, Any]:
    clients = [c.strip() for c in args.clients.split(",") if c.strip()]
    unknown = set(clients) - set(CLIENTS)
    if unknown:
        from swarm_alloc.errors import InvalidProblemError

        raise InvalidProblemError(f"--clients: expected a subset of {','.join(CLIENTS)}, got {sorted(unknown)}")
    cases = tuple((min(v, args.vehicles), n) for v, n in CASES)
    runners = {"link": bench_link, "mavsdk": bench_mavsdk, "pymavlink": bench_pymavlink}
    raw: dict[str, dict[str, list[float]]] = {}
    for client in clients:
        raw[client] = await runners[client](args, cases)
    medians = {c: {k: statistics.median(v) for k, v in r.items()} for c, r in raw.items()}
    ratios: dict[str, dict[str, float]] = {}
    for peer in ("mavsdk", "pymavlink"):
        if "link" in medians and peer in medians:
            ratios[f"link/{peer}"] = {k: medians["link"][k] / medians[peer][k] for k in medians["link"]}
    return {"benchmark": "upload", "reps": args.reps, "flavor": args.flavor, "cases": [f"{v}x{n}" for v, n in cases],
            "median_s": medians, "times_s": raw, "ratios": ratios, "goals": _goal_lines(medians, args.vehicles)}


def run(args: argparse.Namespace) -> int:
    result = asyncio.run(_main(args))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"mission upload, median of {args.reps} (flavor {args.flavor}; shared machine: noisy)")
    table.add_column("case")
    for client in result["median_s"]:
        table.add_column(f"{client} ms", justify="right")
    for ratio in result["ratios"]:
        table.add_column(ratio, justify="right")
    for case in result["cases"]:
        row = [case] + [f"{m[case] * 1e3:.1f}" for m in result["median_s"].values()]
        row += [f"{r[case]:.2f}" for r in result["ratios"].values()]
        table.add_row(*row)
    console = Console()
    console.print(table)
    for line in result["goals"]:
        console.print(line)
    return 0
