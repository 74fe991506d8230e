"""Valid traffic that would grow the station's memory without bound, and the seeded fuzz of the ingest.

The floods (issue 13): NAMED_VALUE_FLOATs with ever new names, MISSION_ITEM_REACHED alternating between two
items, and thousands of source ports each sending one valid packet. Each is valid MAVLink — nothing the codec
can refuse — so the link bounds what it keeps: ``MAX_NAMED_VALUES`` names per vehicle, the newest
``ITEMS_REACHED_KEPT`` reached items (with a running count), at most ``MAX_PEERS`` peers, each forgotten after
``PEER_SILENT_S`` of silence.
"""

from __future__ import annotations

import asyncio
import gc
import socket
import struct
import sys
import tracemalloc
import types
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import DuplicateSystemId, FakeClock, GroundLink
from link.ground_link import MAX_PEERS, PEER_SILENT_S
from link.telemetry import ITEMS_REACHED_KEPT, MAX_NAMED_VALUES

pytestmark = pytest.mark.timeout(120)

MIB = 1 << 20
_NAMED_VALUE_FLOAT = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
_NVF_CRC_EXTRA = mavlink.MAVLink_named_value_float_message.crc_extra


def named_value_floats(sysid: int, count: int, per_datagram: int = 40) -> list[bytes]:
    """``count`` NAMED_VALUE_FLOATs from ``sysid``, each with a name of its own, ``per_datagram`` to a datagram.

    Built with struct and the dialect's CRC (pymavlink's ``pack`` would take seconds for 200k); a test below
    checks that the codec reads them as NAMED_VALUE_FLOATs."""
    packets = []
    for i in range(count):
        header = struct.pack("<BBBBBBBHB", mavlink.PROTOCOL_MARKER_V2, 18, 0, 0, i & 0xFF, sysid, 1,
                             _NAMED_VALUE_FLOAT & 0xFFFF, _NAMED_VALUE_FLOAT >> 16)
        payload = struct.pack("<If10s", i, 1.5, f"n{i:09d}".encode())
        crc = mavlink.x25crc(header[1:] + payload + bytes([_NVF_CRC_EXTRA])).crc
        packets.append(header + payload + struct.pack("<H", crc))
    return [b"".join(packets[i : i + per_datagram]) for i in range(0, count, per_datagram)]


def alternating_items_reached(sysid: int, count: int) -> list[bytes]:
    """``count`` MISSION_ITEM_REACHED datagrams, seq 1, 2, 1, 2, … (an unsigned link has no replay check)."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    one, two = (mavlink.MAVLink_mission_item_reached_message(seq).pack(mav) for seq in (1, 2))
    return [one if i % 2 == 0 else two for i in range(count)]


def port_flood_datagrams(count: int, rival_sysid: int) -> list[bytes]:
    """One valid HEARTBEAT per source port: every third claims ``rival_sysid`` as an autopilot, the others are
    ground stations of assorted system ids."""
    datagrams = []
    for i in range(count):
        if i % 3 == 0:
            mav = mavlink.MAVLink(None, srcSystem=rival_sysid, srcComponent=1)
            message = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)
        else:
            mav = mavlink.MAVLink(None, srcSystem=100 + i % 100, srcComponent=190)
            message = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        datagrams.append(message.pack(mav))
    return datagrams


def position(lat_deg: float) -> Any:
    return mavlink.MAVLink_global_position_int_message(1000, int(lat_deg * 1e7), 85_000_000, 500_000, 20_000,
                                                       0, 0, 0, 0xFFFF)


_SHARED = (type, types.ModuleType, types.FunctionType, types.BuiltinFunctionType, types.CodeType,
           types.MethodDescriptorType, types.WrapperDescriptorType, asyncio.AbstractEventLoop)


def link_bytes(root: object) -> int:
    """Bytes of every object reachable from ``root``: the link's own memory (codec and parser, vehicle states,
    peers, sources, subscriptions, timers, transport), leaving out what it shares with the whole process
    (modules, classes, functions, the event loop)."""
    seen: set[int] = set()
    stack = [root]
    total = 0
    while stack:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, _SHARED):
            continue
        seen.add(id(obj))
        total += sys.getsizeof(obj)
        stack.extend(gc.get_referents(obj))
    return total


def address_of(peer: Any) -> tuple[str, int]:
    host, port = peer.transport.get_extra_info("sockname")[:2]
    return (str(host), int(port))


async def flood(gl: GroundLink, vehicle: Any, wait_until: Any, *, names: int, reached: int, ports: int) -> None:
    """The three floods, all valid: the first two from the vehicle's own address, the last from ``ports``
    sockets of their own (opened a batch at a time, each sends one HEARTBEAT and closes)."""
    source = address_of(vehicle)
    port = gl.local_port
    assert port
    name_datagrams = named_value_floats(5, names)
    reached_datagrams = alternating_items_reached(5, reached)
    heartbeats = port_flood_datagrams(ports, rival_sysid=5)
    for data in name_datagrams:  # through the transport's callback: the same path as a datagram off the socket
        gl.on_datagram(data, source)
    for data in reached_datagrams:
        gl.on_datagram(data, source)
    before = gl.stats().packets_in
    for start in range(0, ports, 200):
        batch = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in heartbeats[start : start + 200]]
        for sock, data in zip(batch, heartbeats[start : start + 200], strict=True):
            sock.bind(("127.0.0.1", 0))
            sock.sendto(data, ("127.0.0.1", port))
        await wait_until(lambda: gl.stats().packets_in == before + start + len(batch))  # noqa: B023 - awaited here
        for sock in batch:
            sock.close()


async def test_hostile_valid_traffic_grows_the_link_memory_by_at_most_8_mib_and_the_vehicle_stays_connected(
    udp_peer: Any, wait_until: Any
) -> None:
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 5) as vehicle:
        events = gl.events()
        vehicle.heartbeat()
        await gl.wait_vehicle(5, 5)
        gc.collect()
        base = link_bytes(gl)
        await flood(gl, vehicle, wait_until, names=200_000, reached=50_000, ports=3_000)
        gc.collect()
        grown = link_bytes(gl) - base
        print(f"the link grew by {grown / MIB:.2f} MiB")
        assert grown <= 8 * MIB, f"the link grew by {grown / MIB:.1f} MiB"
        telemetry = gl.telemetry(5)
        assert len(telemetry.named_values) == MAX_NAMED_VALUES
        assert telemetry.named_values_dropped == 200_000 - MAX_NAMED_VALUES
        assert "n000199999" in telemetry.named_values and "n000000000" not in telemetry.named_values
        assert len(telemetry.items_reached) == ITEMS_REACHED_KEPT and telemetry.items_reached_count == 50_000
        assert telemetry.items_reached[-2:] == (1, 2)
        assert len(gl.peers()) == MAX_PEERS and gl.peers_refused >= 3_000 - 2 * MAX_PEERS  # (ports get reused)
        # the vehicle is still the vehicle: connected, its own next frames taken, commands to it
        assert telemetry.connected and telemetry.address == address_of(vehicle)
        for second in range(1, int(PEER_SILENT_S) + 2):
            clock.advance(1.0)
            vehicle.heartbeat()
            vehicle.send(position(47.0 + second * 1e-4))
            await wait_until(lambda: gl.telemetry(5).last_heartbeat == clock.now())
            assert gl.telemetry(5).connected
        await wait_until(lambda: gl.telemetry(5).lat_deg == pytest.approx(47.0 + (PEER_SILENT_S + 1) * 1e-4))
        assert gl.peers() == (address_of(vehicle),)  # the flood's ports forgotten, the vehicle kept
        # the ports that claimed the vehicle's system id were noticed once its own address was heard again
        reported = [e for e in events.pending() if isinstance(e, DuplicateSystemId)]
        assert reported and all(e.sysid == 5 for e in reported)


async def test_the_floods_leave_no_memory_behind_anywhere_in_the_process(udp_peer: Any, wait_until: Any) -> None:
    """The same floods, smaller, measured by tracemalloc over the whole process (the test above measures what the
    link holds; this one would also see memory held elsewhere). tracemalloc slows pymavlink's decoding about
    tenfold, hence the sizes: still 80 times the names, 4 times the reached items and peers the link keeps."""
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 5) as vehicle:
        vehicle.heartbeat()
        await gl.wait_vehicle(5, 5)
        gc.collect()
        tracemalloc.start()
        try:
            base = tracemalloc.get_traced_memory()[0]
            await flood(gl, vehicle, wait_until, names=5_000, reached=4_000, ports=1_000)
            gc.collect()
            grown = tracemalloc.get_traced_memory()[0] - base
        finally:
            tracemalloc.stop()
        # kept at the end: 64 names, 1024 reached items, 256 peers, 8 rival sources, the events (≈ 150 KiB);
        # the old unbounded link kept ≈ 1.5 MiB more for 5,000 names alone
        print(f"the process grew by {grown / 1024:.0f} KiB")
        assert grown <= 512 * 1024, f"the process grew by {grown / 1024:.0f} KiB"
        assert gl.telemetry(5).connected and gl.telemetry(5).named_values_dropped == 5_000 - MAX_NAMED_VALUES


def test_the_hand_built_named_value_floats_are_what_the_codec_reads() -> None:
    from link.codec import MavCodec

    codec = MavCodec()
    messages = codec.decode_datagram(named_value_floats(5, 3)[0])
    assert [(m.get_type(), m.get_srcSystem(), m.name, m.time_boot_ms) for m in messages] == [
        ("NAMED_VALUE_FLOAT", 5, f"n{i:09d}", i) for i in range(3)
    ]
    assert codec.stats().bad_bytes == 0


# ---------------------------------------------------------------------------------------------------- fuzz

FUZZ_DATAGRAMS = 100_000


def fuzz_datagrams(seed: int, count: int) -> list[bytes]:
    """A seeded mix: random bytes; random bytes after a MAVLink 2 magic byte; genuine packets cut short; genuine
    packets with one bit flipped; junk around a genuine packet; oversized datagrams (280 B to 2 KiB, longer than
    any MAVLink packet)."""
    rng = np.random.default_rng(seed)
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    genuine = [m.pack(mav) for m in (
        mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3),
        position(47.0),
        mavlink.MAVLink_named_value_float_message(5, b"demand.1", 3.5),
        mavlink.MAVLink_mission_item_reached_message(3),
        mavlink.MAVLink_mission_request_int_message(255, 190, 2, 0),
        mavlink.MAVLink_command_ack_message(400, 0),
        mavlink.MAVLink_statustext_message(4, b"PreArm: Need Position Estimate"),
    )]
    kinds = rng.choice(6, size=count, p=[0.25, 0.20, 0.20, 0.20, 0.13, 0.02]).tolist()
    which = rng.integers(0, len(genuine), count).tolist()
    unit = rng.random(count).tolist()  # where to cut, which bit to flip
    short = rng.integers(1, 64, count).tolist()
    pads = rng.integers(0, 20, (count, 2)).tolist()
    long = rng.integers(280, 2048, count).tolist()
    noise = rng.bytes(64 * count + 2048)
    datagrams = []
    for i, kind in enumerate(kinds):
        packet = genuine[which[i]]
        at = (i * 61) % (64 * count)  # a window of the random bytes
        if kind == 0:
            data = noise[at : at + short[i]]
        elif kind == 1:
            data = bytes([mavlink.PROTOCOL_MARKER_V2]) + noise[at : at + short[i]]
        elif kind == 2:
            data = packet[: 1 + int(unit[i] * (len(packet) - 1))]
        elif kind == 3:
            flipped = bytearray(packet)
            bit = int(unit[i] * len(flipped) * 8)
            flipped[bit // 8] ^= 1 << (bit % 8)
            data = bytes(flipped)
        elif kind == 4:
            data = noise[at : at + pads[i][0]] + packet + noise[at + 20 : at + 20 + pads[i][1]]
        else:
            data = noise[at : at + long[i]]
        datagrams.append(data)
    return datagrams


async def test_fuzzed_datagrams_are_counted_byte_for_byte_raise_nothing_and_a_real_heartbeat_is_seen_after(
    udp_peer: Any, wait_until: Any
) -> None:
    datagrams = fuzz_datagrams(seed=13, count=FUZZ_DATAGRAMS)
    async with GroundLink("udpin:127.0.0.1:0") as gl, udp_peer(gl.local_port, 9) as vehicle:
        source = address_of(vehicle)
        before = gl.stats()

        def accounted() -> int:
            now = gl.stats()
            return now.bytes_in + now.bad_bytes - before.bytes_in - before.bad_bytes

        for data in datagrams:  # the transport's callback, as for a datagram off the socket
            gl.on_datagram(data, source)
        total = sum(len(d) for d in datagrams)
        assert accounted() == total
        for start in range(0, 2_000, 100):  # and some through the socket itself, a batch at a time
            for data in datagrams[start : start + 100]:
                vehicle.send_bytes(data)
            total += sum(len(d) for d in datagrams[start : start + 100])
            await wait_until(lambda: accounted() == total)  # noqa: B023 - awaited here
        stats = gl.stats()
        assert stats.bad_bytes - before.bad_bytes > total // 2  # most of it is junk, and every junk byte counted
        assert stats.bad_packets > FUZZ_DATAGRAMS // 2
        assert gl.handler_errors == 0
        vehicle.heartbeat()
        found = await gl.wait_vehicle(9, 5)
        assert found.connected and found.address == source
