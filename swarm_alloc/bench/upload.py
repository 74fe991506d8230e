"""``swarm-alloc bench upload``: mission upload time, our link beside MAVSDK and a plain pymavlink loop.

The vehicles are ``sitl_mock``'s, the cases the same for every ground station: 1 vehicle × 20 items, 1 × 200,
and 10 vehicles × 200 items uploaded concurrently — the same missions (``waypoint_rows``) to every station.
Times are medians over ``--reps`` runs, after one warm-up upload per vehicle. The stations take turns, run by
run (link, MAVSDK, pymavlink, then the next run in another order), all in this one process, so a load that comes
and goes on the shared machine falls on each of them alike. Before each timed upload every station has had a
moment to read what its vehicles sent meanwhile, has the missions in its own item type, and starts with the
garbage collector's counts at zero (none of this is timed: the clock runs from the call that uploads to its
return; what the upload itself allocates, and the collections that sets off, are). Two topologies (``--topology``):

* ``gcs`` (default, the usual deployment): each station binds one UDP port and gets its own fleet, started at
  the same time with the same options, sending to it — our ``udpin:``, MAVSDK's ``udpin://``, a plain socket;
* ``listen``: one fleet whose vehicles listen on their own ports; every station reaches out to every vehicle
  (MAVSDK with one ``udpout://`` connection each), so all three talk to the very same vehicles.

Ratios are ours / the peer's (< 1: we are faster), printed beside the goals. The machine is shared: noisy; the
CPU time of the loop's thread per upload (ours and the plain loop's, who do all their work there) is reported
beside, as a steadier figure (``cpu_ratios``; the goals are on wall time).
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import socket
import statistics
import time
from typing import Any

CASES: tuple[tuple[int, int], ...] = ((1, 20), (1, 200), (10, 200))  # (vehicles, items)
CLIENTS = ("link", "mavsdk", "pymavlink")
#: an upload that takes longer than this fails the benchmark instead of hanging it, s
UPLOAD_TIMEOUT_S = 120.0
#: tries of one timed upload: a peer's failure (MAVSDK times out now and then on a busy machine) is reported, the
#: upload run again
UPLOAD_TRIES = 3
#: system id of the plain pymavlink station (ours is 255, MAVSDK's ground station 245)
PLAIN_SYSID = 250

Row = tuple[int, int, int, int, int, float, int, int, float]
#: the mission item fields a Row holds, in its order
ROW_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "x", "y", "z")


def row_fields(row: Row) -> dict[str, Any]:
    """A Row as mission item keyword arguments."""
    return dict(zip(ROW_FIELDS, row, strict=True))


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--reps", type=int, default=15, help="timed runs per case and client (median), default 15: "
                        "a 1×200 upload is about 30 ms of round trips, and 7 runs leave its median ±5 %% between runs")
    parser.add_argument("--vehicles", type=int, default=10, help="vehicles in the concurrent case, default 10")
    parser.add_argument("--flavor", choices=("px4", "ardupilot"), default="px4", help="sitl_mock flavor")
    parser.add_argument("--clients", default=",".join(CLIENTS), help=f"comma-separated subset of {CLIENTS}")
    parser.add_argument(
        "--topology",
        choices=("gcs", "listen"),
        default="gcs",
        help="gcs: each station gets the fleet sending to its one UDP port (the usual setup); "
        "listen: one fleet listens and all stations reach out to every vehicle",
    )
    parser.add_argument(
        "--max-s",
        type=float,
        default=900.0,
        help="give up (printing where every thread is) after this long, s; default 900",
    )
    parser.add_argument("--json", action="store_true", help="print the results as JSON")


def waypoint_rows(n: int, sysid: int) -> list[Row]:
    """(seq, frame, command, current, autocontinue, hold, x, y, z) of an n-item waypoint mission."""
    return [
        (i, 6, 16, int(i == 0), 1, 0.0, 473977000 + 100 * i + sysid, 85456000 - 100 * i, 20.0 + i % 5) for i in range(n)
    ]


# ---------------------------------------------------------------- the three ground stations


class LinkStation:
    """Our ``GroundLink`` on one udpin socket."""

    async def open(self, listen: bool) -> int:
        from link import GroundLink

        self.gl = GroundLink("udpin:127.0.0.1:0", lost_after_s=60)
        await self.gl.open()
        port = self.gl.local_port
        if port is None:  # pragma: no cover - a udpin link always has one
            raise RuntimeError("udpin link without a port")
        return port

    async def reach(self, ports: dict[int, int]) -> None:
        for port in ports.values():
            self.gl.add_peer("127.0.0.1", port)

    async def wait(self, sysids: list[int]) -> None:
        await asyncio.gather(*(self.gl.wait_vehicle(s, 30) for s in sysids))

    def prepare(self, missions: dict[int, list[Row]]) -> dict[int, Any]:
        """The missions as this station takes them: ``MissionItem`` lists."""
        from link import MissionItem

        return {s: [MissionItem(**row_fields(r)) for r in rows] for s, rows in missions.items()}

    async def upload(self, items: dict[int, Any]) -> None:
        await asyncio.gather(*(self.gl.upload_mission(s, items[s], skip_unchanged=False) for s in items))

    def settle(self) -> None:
        """Nothing to do: the event loop read what came while another station ran."""

    async def close(self) -> None:
        await self.gl.close()


def quiet_mavsdk() -> None:
    """Keep MAVSDK's own log to warnings and errors: its library writes a debug and an info line to stderr per
    system found, component discovered and mission changed, which would bury the benchmark's table."""
    from mavsdk import LogLevel, log_subscribe

    def keep(level: LogLevel, message: str, file: str | None, line: int) -> bool:
        return bool(level < LogLevel.WARN)  # True: this message is handled (dropped); False: MAVSDK prints it

    log_subscribe(keep)


class MavsdkStation:
    """The MAVSDK native binding as ground station: ``udpin://`` for a fleet that sends to it, one
    ``udpout://`` per vehicle for a fleet that listens."""

    async def open(self, listen: bool) -> int:
        from concurrent.futures import ThreadPoolExecutor

        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

        quiet_mavsdk()
        loop = asyncio.get_running_loop()
        loop.set_default_executor(ThreadPoolExecutor(max_workers=32))  # its calls block in executor threads
        self.drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self.plugins: dict[int, Any] = {}
        if listen:
            return 0
        port = free_udp_port()
        await self.drone.add_any_connection(f"udpin://127.0.0.1:{port}")
        return port

    async def reach(self, ports: dict[int, int]) -> None:
        for port in ports.values():
            await self.drone.add_any_connection(f"udpout://127.0.0.1:{port}")

    async def wait(self, sysids: list[int]) -> None:
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

        deadline = time.monotonic() + 30
        while len(self.plugins) < len(sysids):
            if time.monotonic() > deadline:
                raise TimeoutError(f"MAVSDK found {len(self.plugins)} of {len(sysids)} vehicles")
            for system in await self.drone.get_systems():
                sysid = await system.get_system_id()
                if sysid in sysids and sysid not in self.plugins and await system.has_autopilot():
                    self.plugins[sysid] = MissionRawAsync(system)
            await asyncio.sleep(0.1)

    def prepare(self, missions: dict[int, list[Row]]) -> dict[int, Any]:
        """The missions as this station takes them: ``mission_raw.MissionItem`` lists."""
        from mavsdk.plugins.mission_raw import MissionItem as RawItem

        return {
            s: [RawItem(**row_fields(r), param2=0.0, param3=0.0, param4=0.0, mission_type=0) for r in rows]
            for s, rows in missions.items()
        }

    async def upload(self, items: dict[int, Any]) -> None:
        await asyncio.gather(*(self.plugins[s].upload_mission(items[s]) for s in items))

    def settle(self) -> None:
        """Nothing to do: MAVSDK's own threads read what comes."""

    async def close(self) -> None:
        self.drone.destroy()


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 free right now (MAVSDK cannot bind port 0 and tell which it got)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


class PlainStation:
    """What a hand-written pymavlink ground station does: one socket, answer requests, on silence resend the last
    item (COUNT before the first request), done at the ACK after the last item. (Taking any ACK let a late repeat
    of the previous upload's end this one early, its transfer left running on the vehicle, which then refused the
    next station's upload — DENIED — in the listen topology; resending COUNT mid-transfer restarted it.)"""

    def __init__(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.mavlink = mavlink
        # its own identity: the vehicles stream to every station, and replies are told apart by target
        self.mav = mavlink.MAVLink(None, srcSystem=PLAIN_SYSID, srcComponent=190)
        self.mav.robust_parsing = True
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.addresses: dict[int, Any] = {}

    def send(self, message: Any, address: Any) -> None:
        self.sock.sendto(message.pack(self.mav), address)
        self.mav.seq = (self.mav.seq + 1) % 256

    def receive(self) -> list[Any]:
        try:
            data, address = self.sock.recvfrom(65536)
        except TimeoutError:
            return []
        messages = [m for m in self.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
        for message in messages:
            if message.get_type() == "HEARTBEAT" and message.get_srcSystem() not in self.addresses:
                self.addresses[message.get_srcSystem()] = address
        return messages

    def drain(self) -> None:
        """Drop what queued up while another client ran (a real loop would have read it)."""
        self.sock.setblocking(False)
        try:
            while True:
                self.sock.recvfrom(65536)
        except BlockingIOError:
            pass
        finally:
            self.sock.settimeout(0.05)

    async def open(self, listen: bool) -> int:
        port: int = self.sock.getsockname()[1]
        return port

    def settle(self) -> None:
        self.drain()

    async def reach(self, ports: dict[int, int]) -> None:
        heartbeat = self.mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        for port in ports.values():
            self.send(heartbeat, ("127.0.0.1", port))

    async def wait(self, sysids: list[int]) -> None:
        heartbeat = self.mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        deadline = time.monotonic() + 30
        while set(self.addresses) < set(sysids):
            if time.monotonic() > deadline:
                raise TimeoutError(f"pymavlink loop heard {len(self.addresses)} of {len(sysids)} vehicles")
            self.receive()
            for address in self.addresses.values():
                self.send(heartbeat, address)

    async def close(self) -> None:
        self.sock.close()

    def prepare(self, missions: dict[int, list[Row]]) -> dict[int, list[Row]]:
        """The missions as this loop takes them: the rows themselves."""
        return missions

    async def upload(self, missions: dict[int, list[Row]]) -> None:
        """Blocking on purpose: that is what a plain loop is."""
        m = self.mavlink
        pending = set(missions)
        last_sent = dict.fromkeys(missions, time.monotonic())
        last_item: dict[int, Any] = {}
        for sysid, rows in missions.items():
            self.send(m.MAVLink_mission_count_message(sysid, 1, len(rows), 0), self.addresses[sysid])
        deadline = time.monotonic() + 60
        while pending:
            if time.monotonic() > deadline:
                raise TimeoutError(f"pymavlink loop: uploads to {sorted(pending)} did not finish")
            for message in self.receive():
                sysid = message.get_srcSystem()
                if sysid not in pending:
                    continue
                kind = message.get_type()
                if getattr(message, "target_system", PLAIN_SYSID) not in (0, PLAIN_SYSID):
                    continue  # a reply to another station
                rows = missions[sysid]
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and message.seq < len(rows):
                    r = rows[message.seq]
                    item = m.MAVLink_mission_item_int_message(
                        sysid, 1, r[0], r[1], r[2], r[3], r[4], r[5], 0, 0, 0, r[6], r[7], r[8], 0
                    )
                    self.send(item, self.addresses[sysid])
                    last_item[sysid] = item
                    last_sent[sysid] = time.monotonic()
                elif (
                    kind == "MISSION_ACK"
                    and message.type == 0
                    and last_item.get(sysid) is not None
                    and last_item[sysid].seq == len(rows) - 1
                ):  # not a late repeat of the last upload's ACK
                    pending.discard(sysid)
            now = time.monotonic()
            for sysid in pending:  # silent for the protocol's timeout: the last item again, or COUNT if none
                if now - last_sent[sysid] > 1.5:
                    again = last_item.get(sysid) or m.MAVLink_mission_count_message(sysid, 1, len(missions[sysid]), 0)
                    self.send(again, self.addresses[sysid])
                    last_sent[sysid] = now


# ---------------------------------------------------------------- the run


#: the goals: (case, peer, at most this ratio ours / the peer's); the case "Nx200" is the concurrent one
GOALS: tuple[tuple[str, str, float], ...] = (
    ("1x200", "pymavlink", 1.0),
    ("Nx200", "pymavlink", 1.0),
    ("1x200", "mavsdk", 1.5),
    ("Nx200", "mavsdk", 0.8),
)
PEER_NAMES = {"pymavlink": "a plain pymavlink loop", "mavsdk": "MAVSDK"}


def _goal_lines(medians: dict[str, dict[str, float]], vehicles: int) -> list[str]:
    lines = []
    ours = medians.get("link", {})
    for case, peer, most in GOALS:
        key = case.replace("N", str(vehicles))
        theirs = medians.get(peer, {})
        if key in ours and key in theirs:
            ratio = ours[key] / theirs[key]
            what = f"{key.replace('x', '×')}{' concurrently' if case.startswith('N') else ''}"
            lines.append(
                f"goal {what} ≤ {most:g} × {PEER_NAMES[peer]}: {ratio:.2f} × ({'met' if ratio <= most else 'NOT met'})"
            )
    return lines


Station = LinkStation | MavsdkStation | PlainStation
STATIONS: dict[str, type[Station]] = {"link": LinkStation, "mavsdk": MavsdkStation, "pymavlink": PlainStation}
#: a pause before each timed upload for the stations to read what their vehicles sent meanwhile, s
SETTLE_S = 0.02


async def _cases(
    stations: dict[str, Station],
    sysids: dict[str, list[int]],
    cases: tuple[tuple[int, int], ...],
    reps: int,
    raw: dict[str, dict[str, list[float]]],
    cpu: dict[str, dict[str, list[float]]],
    failures: dict[str, list[str]],
) -> None:
    """Every case ``reps`` times per station, the stations taking turns run by run (the order rotating); ``raw``
    gets each upload's wall time, ``cpu`` the CPU time of this (the event loop's) thread during it. An upload
    that fails is noted in ``failures`` (case: error) and run again, up to ``UPLOAD_TRIES`` times."""
    names = list(stations)
    for vehicles, items in cases:
        key = f"{vehicles}x{items}"
        missions = {c: stations[c].prepare({s: waypoint_rows(items, s) for s in sysids[c][:vehicles]}) for c in names}
        for rep in range(reps):
            for client in names[rep % len(names) :] + names[: rep % len(names)]:
                station = stations[client]
                for tries in range(1, UPLOAD_TRIES + 1):
                    await asyncio.sleep(SETTLE_S)
                    station.settle()
                    gc.collect()  # no station pays for the garbage another one (or its own preparation) left
                    start, start_cpu = time.perf_counter(), time.thread_time()
                    try:
                        await asyncio.wait_for(station.upload(missions[client]), UPLOAD_TIMEOUT_S)
                    except Exception as error:  # a peer's own error type (MAVSDK's MissionRawError): any
                        failures[client].append(f"{key}: {_short(error)}")
                        if tries == UPLOAD_TRIES:
                            raise
                        continue
                    raw[client].setdefault(key, []).append(time.perf_counter() - start)
                    cpu[client].setdefault(key, []).append(time.thread_time() - start_cpu)
                    break


def _short(error: BaseException) -> str:
    """An error's type and first line, at most 120 characters (MAVSDK's repeats every item of the mission)."""
    text = str(error).splitlines()[0] if str(error) else ""
    return f"{type(error).__name__}: {text[:120]}"


async def _main(args: argparse.Namespace) -> dict[str, Any]:
    from contextlib import ExitStack

    from sitl_mock.process import start_fleet
    from swarm_alloc.errors import InvalidProblemError

    clients = [c.strip() for c in args.clients.split(",") if c.strip()]
    if not clients or set(clients) - set(CLIENTS):
        raise InvalidProblemError(f"--clients: expected a subset of {','.join(CLIENTS)}, got {args.clients!r}")
    if args.reps < 1 or args.vehicles < 1:
        raise InvalidProblemError(f"--reps and --vehicles: expected ≥ 1, got {args.reps} and {args.vehicles}")
    cases = tuple((min(v, args.vehicles), n) for v, n in CASES)
    common = ["--drones", str(args.vehicles), "--flavor", args.flavor, "--status-s", "0", "--ardupilot-ready-s", "0"]
    raw: dict[str, dict[str, list[float]]] = {c: {} for c in clients}
    cpu: dict[str, dict[str, list[float]]] = {c: {} for c in clients}
    failures: dict[str, list[str]] = {c: [] for c in clients}
    stations = {c: STATIONS[c]() for c in clients}
    try:
        with ExitStack() as fleets:
            sysids: dict[str, list[int]] = {}
            if args.topology == "gcs":  # the usual deployment: a fleet sends to each station's one port
                ports = {c: await station.open(listen=False) for c, station in stations.items()}
                for client, port in ports.items():
                    fleet = fleets.enter_context(start_fleet([*common, "--gcs", f"127.0.0.1:{port}"]))
                    sysids[client] = fleet.sysids
            else:  # one fleet that listens; every station reaches out to every vehicle
                fleet = fleets.enter_context(start_fleet([*common, "--listen", "127.0.0.1:0"]))
                for client, station in stations.items():
                    await station.open(listen=True)
                    await station.reach(fleet.ports)
                    sysids[client] = fleet.sysids
            for client, station in stations.items():
                await station.wait(sysids[client])
                station.settle()
                await station.upload(station.prepare({s: waypoint_rows(5, s) for s in sysids[client]}))  # warm-up
            await _cases(stations, sysids, cases, args.reps, raw, cpu, failures)
    finally:
        for station in stations.values():
            await station.close()
    medians = {c: {k: statistics.median(v) for k, v in r.items()} for c, r in raw.items()}
    ratios: dict[str, dict[str, float]] = {}
    for peer in ("mavsdk", "pymavlink"):
        if "link" in medians and peer in medians:
            ratios[f"link/{peer}"] = {k: medians["link"][k] / medians[peer][k] for k in medians["link"]}
    # CPU of the loop's thread: all of the work of our link and of the plain loop (MAVSDK works in threads of its
    # own: not comparable), steadier than wall time when other processes come and go on the machine
    cpu_medians = {c: {k: statistics.median(v) for k, v in r.items()} for c, r in cpu.items()}
    cpu_ratios = {}
    if "link" in cpu_medians and "pymavlink" in cpu_medians:
        cpu_ratios["link/pymavlink"] = {
            k: cpu_medians["link"][k] / max(cpu_medians["pymavlink"][k], 1e-9) for k in cpu_medians["link"]
        }
    return {
        "benchmark": "upload",
        "topology": args.topology,
        "reps": args.reps,
        "flavor": args.flavor,
        "cases": [f"{v}x{n}" for v, n in cases],
        "median_s": medians,
        "times_s": raw,
        "ratios": ratios,
        "goals": _goal_lines(medians, args.vehicles),
        "thread_cpu_median_s": cpu_medians,
        "cpu_ratios": cpu_ratios,
        "failures": failures,
    }


def run(args: argparse.Namespace) -> int:
    import faulthandler

    # a peer stuck in a blocking call cannot be cancelled: past --max-s, print every thread's stack and exit
    faulthandler.dump_traceback_later(args.max_s, exit=True)
    try:
        result = asyncio.run(_main(args))
    finally:
        faulthandler.cancel_dump_traceback_later()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"mission upload, median of {args.reps} runs taken in turns, same missions, {args.flavor} "
        f"fleet, topology {args.topology} (shared machine: noisy)"
    )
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
    for ratio, by_case in result["cpu_ratios"].items():
        figures = ", ".join(f"{case} {value:.2f}" for case, value in by_case.items())
        console.print(f"CPU time of the loop's thread per upload, {ratio} (steadier than wall time): {figures}")
    for client, errors in result["failures"].items():
        if errors:
            console.print(f"{client}: {len(errors)} failed upload(s), each run again: {'; '.join(errors)}")
    return 0
