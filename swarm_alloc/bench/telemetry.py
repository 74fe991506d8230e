"""``swarm-alloc bench telemetry``: telemetry messages per second taken into vehicle state.

The datagrams a simulated fleet (``python -m sitl_mock``) sends in ``--record-s`` seconds are recorded once,
then replayed in-process, the same bytes for each contender, until ``--messages`` messages were handled:

* ``raw parse_buffer`` — pymavlink's parser alone (``MAVLink.parse_buffer`` per datagram): the ceiling;
* ``pymavlink + dict`` — the parser plus the least a hand-written station does (latest message per type);
* ``link`` — our ingest path: ``GroundLink.on_datagram`` (codec, dispatch, liveness, events, vehicle state).

Sockets are left out on purpose (every contender would pay the same system calls), so this measures the work
per message. Rates are messages per second of this process's CPU time (``time.process_time``: other processes
on the shared machine do not count against it), the best of ``--reps`` runs taken in turn (raw, dict, link, then
again), all in this one process on the very same datagrams; still noisy. The ratio to the raw parser is printed
beside the goal (``GOAL``).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import time
from typing import Any

#: the goal: our ingest (into vehicle state) at this fraction of pymavlink's raw parser's rate, at least
GOAL = 0.90


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicles", type=int, default=10, help="vehicles in the fleet, default 10")
    parser.add_argument("--record-s", type=float, default=3.0, help="seconds of fleet traffic to record, default 3")
    parser.add_argument("--messages", type=int, default=100_000, help="messages per timed run, default 100000")
    parser.add_argument("--reps", type=int, default=9, help="timed runs per contender (best kept), default 9")
    parser.add_argument("--flavor", choices=("px4", "ardupilot"), default="px4", help="sitl_mock flavor")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")


async def record(args: argparse.Namespace) -> list[tuple[bytes, tuple[str, int]]]:
    """The datagrams the fleet sends to a fresh UDP port in ``args.record_s`` seconds, with their sources."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from sitl_mock.process import start_fleet

    loop = asyncio.get_running_loop()
    datagrams: list[tuple[bytes, tuple[str, int]]] = []
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)

    class Recorder(asyncio.DatagramProtocol):
        def __init__(self) -> None:
            self.transport: Any = None
            self.peers: set[tuple[str, int]] = set()

        def connection_made(self, transport: Any) -> None:
            self.transport = transport

        def datagram_received(self, data: bytes, addr: Any) -> None:
            datagrams.append((data, (str(addr[0]), int(addr[1]))))
            if addr not in self.peers:  # a station's heartbeat, as a ground station would send
                self.peers.add(addr)
                self.transport.sendto(heartbeat.pack(gcs), addr)

    transport, _ = await loop.create_datagram_endpoint(Recorder, local_addr=("127.0.0.1", 0))
    try:
        port = transport.get_extra_info("sockname")[1]
        with start_fleet(["--drones", str(args.vehicles), "--gcs", f"127.0.0.1:{port}", "--flavor", args.flavor,
                          "--status-s", "0"]):
            end = loop.time() + 30
            while not datagrams and loop.time() < end:
                await asyncio.sleep(0.05)
            await asyncio.sleep(args.record_s)  # from the first datagram on: the vehicles' first HEARTBEATs too
    finally:
        transport.close()
    return datagrams


def _count_messages(datagrams: list[tuple[bytes, tuple[str, int]]]) -> int:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return sum(len(parser.parse_buffer(d) or []) for d, _ in datagrams)


def _time_raw(datagrams: list[tuple[bytes, tuple[str, int]]], rounds: int) -> float:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    parse = parser.parse_buffer
    start = time.process_time()
    for _ in range(rounds):
        for data, _address in datagrams:
            parse(data)
    return time.process_time() - start


def _time_dict(datagrams: list[tuple[bytes, tuple[str, int]]], rounds: int) -> float:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    parse = parser.parse_buffer
    latest: dict[tuple[int, str], Any] = {}
    start = time.process_time()
    for _ in range(rounds):
        for data, _address in datagrams:
            for message in parse(data) or ():
                latest[(message.get_srcSystem(), message.get_type())] = message
    return time.process_time() - start


def _time_link(datagrams: list[tuple[bytes, tuple[str, int]]], rounds: int) -> tuple[float, int]:
    from link import GroundLink

    gl = GroundLink("udpin:127.0.0.1:0", lost_after_s=1e9)  # not opened: only its receive path runs
    ingest = gl.on_datagram
    for data, address in datagrams:  # untimed: the vehicles become known, as in a running station
        ingest(data, address)
    start = time.process_time()
    for _ in range(rounds):
        for data, address in datagrams:
            ingest(data, address)
    elapsed = time.process_time() - start
    return elapsed, len(gl.vehicles())


async def _main(args: argparse.Namespace) -> dict[str, Any]:
    datagrams = await record(args)
    per_round = _count_messages(datagrams)
    if per_round == 0:
        from swarm_alloc.errors import InvalidProblemError

        raise InvalidProblemError("the fleet sent no telemetry while recording: is sitl_mock runnable?")
    rounds = max(1, args.messages // per_round)
    total = rounds * per_round
    best = {"raw parse_buffer": float("inf"), "pymavlink + dict": float("inf"), "link": float("inf")}
    vehicles_seen = 0
    for _ in range(args.reps):
        best["raw parse_buffer"] = min(best["raw parse_buffer"], _time_raw(datagrams, rounds))
        best["pymavlink + dict"] = min(best["pymavlink + dict"], _time_dict(datagrams, rounds))
        elapsed, vehicles_seen = _time_link(datagrams, rounds)
        best["link"] = min(best["link"], elapsed)
    rates = {name: total / seconds for name, seconds in best.items()}
    ratio = rates["link"] / rates["raw parse_buffer"]
    return {
        "benchmark": "telemetry",
        "datagrams_recorded": len(datagrams),
        "messages_per_run": total,
        "vehicles_in_state": vehicles_seen,
        "messages_per_s": rates,
        "ratio_link_to_raw": ratio,
        "goal": f"goal: link ≥ {GOAL:.0%} of the raw parser's rate: {ratio:.0%} "
                f"({'met' if ratio >= GOAL else 'NOT met'})",
    }


def run(args: argparse.Namespace) -> int:
    result = asyncio.run(_main(args))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"telemetry ingest, {result['messages_per_run']} messages from {result['vehicles_in_state']} "
                        f"vehicles, best of {args.reps}, per CPU second (shared machine: noisy)")
    table.add_column("contender")
    table.add_column("messages/s", justify="right")
    table.add_column("of raw", justify="right")
    raw = result["messages_per_s"]["raw parse_buffer"]
    for name, rate in result["messages_per_s"].items():
        table.add_row(name, f"{rate:,.0f}", f"{rate / raw:.0%}")
    console = Console()
    console.print(table)
    console.print(result["goal"])
    return 0
