"""Lockstep barriers and virtual timers: with ``virtual_timers`` nothing the fleet does waits on the wall clock
(held packets, mission-protocol re-requests), and the barrier (MAV_CMD_USER_2) comes after every answer."""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as M

from sitl_mock.fleet import MAV_CMD_ADVANCE, MAV_CMD_SYNC, FleetOptions
from sitl_mock.scenario import Faults, LinkFaults

VIRTUAL = FleetOptions(lockstep=True, virtual_timers=True)
DELAYED = Faults(uplink=LinkFaults(delay_ms=20.0), downlink=LinkFaults(delay_ms=20.0))


def control(client: Any, target: int, command: int, *params: float) -> tuple[list[Any], Any]:
    """Send an advance or a barrier; the messages from ``target`` received before its ACK, and the ACK."""
    p = [*params, *([0.0] * (7 - len(params)))]
    client.inbox.clear()
    client.send(M.MAVLink_command_long_message(target, 1, command, 0, *p))
    ack = client.wait_for("COMMAND_ACK", lambda m: m.command == command and m.get_srcSystem() == target)
    before = [m for m in client.received if m.get_srcSystem() == target]
    return before[: before.index(ack)], ack


def item(seq: int) -> Any:
    return M.MAVLink_mission_item_int_message(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 10.0, 0)


def test_the_barrier_comes_after_the_answers_to_what_was_sent_before_it_and_no_time_passes(
    fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]
) -> None:
    running = fleet_factory(sysids=[1, 2], faults=DELAYED, options=FleetOptions(lockstep=True))
    first, second = client_factory(running.ports[1]), client_factory(running.ports[2])
    second.hello()
    first.send(M.MAVLink_mission_count_message(1, 1, 1, 0))  # to vehicle 1 …
    second.send(M.MAVLink_mission_request_list_message(2, 1, 0))  # … and 2, each answer held by the delay
    _, ack = control(first, 1, MAV_CMD_SYNC)  # … and the barrier through vehicle 1
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert [m.get_type() for m in first.received[: first.received.index(ack)]].count("MISSION_REQUEST_INT") == 1
    second.poll(0.2)
    assert any(m.get_type() == "MISSION_COUNT" for m in second.received)
    assert running.fleet.t == 0.0


def test_the_barrier_is_denied_without_lockstep(
    fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]
) -> None:
    running = fleet_factory(sysids=[1], options=FleetOptions(lockstep=False))
    client = client_factory(running.ports[1])
    _, ack = control(client, 1, MAV_CMD_SYNC)
    assert ack.result == M.MAV_RESULT_DENIED


def test_with_virtual_timers_a_delayed_answer_waits_for_the_next_barrier_not_the_wall_clock(
    fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]
) -> None:
    running = fleet_factory(sysids=[1], faults=DELAYED, options=VIRTUAL)
    client = client_factory(running.ports[1])
    client.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    client.poll(0.3)  # 15 delays of wall time
    assert not [m for m in client.received if m.get_type() == "MISSION_REQUEST_INT"]
    got, _ = control(client, 1, MAV_CMD_SYNC)
    assert [(m.get_type(), m.seq) for m in got if m.get_type() == "MISSION_REQUEST_INT"] == [("MISSION_REQUEST_INT", 0)]
    assert running.fleet.t == 0.0


def test_with_virtual_timers_a_vehicle_re_requests_a_lost_item_when_virtual_time_reaches_it(
    fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]
) -> None:
    running = fleet_factory(sysids=[1], options=VIRTUAL)
    client = client_factory(running.ports[1])
    client.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    assert client.wait_for("MISSION_REQUEST_INT").seq == 0
    client.poll(0.6)  # three re-request periods of wall time: the vehicle says nothing
    assert [m.get_type() for m in client.received].count("MISSION_REQUEST_INT") == 1
    got, _ = control(client, 1, MAV_CMD_ADVANCE, 0.5, 1)  # 0.5 virtual s: two re-requests (at 0.2 and 0.4)
    assert [m.seq for m in got if m.get_type() == "MISSION_REQUEST_INT"] == [0, 0, 0]
    client.inbox.clear()
    client.send(item(0))
    assert client.wait_for("MISSION_REQUEST_INT").seq == 1
    client.send(item(1))
    assert client.wait_for("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert running.fleet.t == 0.5


def lossy_upload(fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> tuple[list[str], Any]:
    """Upload 6 items over a lossy, delayed, reordering link, answering what came before each barrier, or
    advancing 0.1 s when nothing did; the mission messages received (type:seq) and the fleet's summary."""
    lossy = LinkFaults(loss=0.3, dup=0.1, reorder=0.2, delay_ms=20.0)
    faults = Faults(uplink=dataclasses.replace(lossy, dup=0.0), downlink=lossy)
    running = fleet_factory(sysids=[1], faults=faults, seed=3, options=VIRTUAL)
    client = client_factory(running.ports[1])
    seen: list[str] = []
    client.send(M.MAVLink_mission_count_message(1, 1, 6, 0))
    request = 1
    for _ in range(300):
        got, _ = control(client, 1, MAV_CMD_SYNC)
        if not [m for m in got if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")]:
            got, _ = control(client, 1, MAV_CMD_ADVANCE, 0.1, request)  # what fell due in it comes before its ACK
            request += 1
        client.received.clear()
        mission = [m for m in got if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")]
        seen += [f"{m.get_type()}:{getattr(m, 'seq', '')}" for m in mission]
        if any(m.get_type() == "MISSION_ACK" for m in mission):
            break
        for message in mission:
            client.send(item(message.seq))
    summary = running.stop()
    summary.pop("wall")
    return seen, summary


def test_with_virtual_timers_the_same_exchange_gives_the_same_packets_whatever_the_wall_clock(
    fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]
) -> None:
    first = lossy_upload(fleet_factory, client_factory)
    second = lossy_upload(fleet_factory, client_factory)
    assert first == second
    assert first[0][-1] == "MISSION_ACK:"
    assert first[1]["link"]["1"]["downlink"]["lost"] > 0 and first[1]["link"]["1"]["uplink"]["lost"] > 0


def test_with_virtual_timers_what_a_vehicle_says_in_an_advance_leaves_in_one_datagram(
    fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]
) -> None:
    lossy = LinkFaults(loss=0.4, dup=0.1, reorder=0.2, delay_ms=20.0)
    running = fleet_factory(sysids=[1, 2], faults=Faults(downlink=lossy), seed=5, options=VIRTUAL)
    client, master = client_factory(running.ports[1]), client_factory(running.ports[2])
    client.hello()
    control(master, 2, MAV_CMD_SYNC)  # the fleet knows both peers
    client.send(M.MAVLink_mission_count_message(1, 1, 3, 0))  # answered as the advance starts, then held
    master.send(M.MAVLink_command_long_message(2, 1, MAV_CMD_ADVANCE, 0, 5.0, 1, 0, 0, 0, 0, 0))
    master.wait_for("COMMAND_ACK", lambda m: m.command == MAV_CMD_ADVANCE)
    client.sock.settimeout(0.5)
    datagrams: list[list[str]] = []
    with contextlib.suppress(TimeoutError):
        while True:
            data = client.sock.recv(65535)
            datagrams.append([m.get_type() for m in client.parser.parse_buffer(data) or []])
    # a packet lost on the way releases nothing early: vehicle 1's answer and 5 s of its telemetry, one datagram
    assert len(datagrams) == 1 and len(datagrams[0]) > 10, datagrams
    assert "MISSION_REQUEST_INT" in datagrams[0]
    assert running.runner.counters()["downlink_lost"] > 0
