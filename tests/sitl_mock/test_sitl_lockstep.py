"""Lockstep virtual time: the fleet stands still until advanced by MAV_CMD_USER_1, and replays are identical."""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as M

from sitl_mock.fleet import MAV_CMD_ADVANCE, FleetOptions
from sitl_mock.geo import offset
from sitl_mock.scenario import Faults as ScenarioFaults
from sitl_mock.scenario import LinkFaults, Scenario, SensorSpec, WorkUnit, default_vehicles

LOCKSTEP = FleetOptions(lockstep=True)


def advance(client: Any, target: int, seconds: float, request_id: float = 0.0, confirmation: int = 0) -> Any:
    client.send(M.MAVLink_command_long_message(target, 1, MAV_CMD_ADVANCE, confirmation, seconds, request_id,
                                               0, 0, 0, 0, 0))


def until_ack(client: Any, sysid: int, timeout: float = 5.0) -> tuple[list[Any], Any]:
    """Messages from ``sysid`` up to its ACK of the advance, and the ACK."""
    got: list[Any] = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for message in client.poll(0.02):
            if message.get_srcSystem() != sysid:
                continue
            if message.get_type() == "COMMAND_ACK" and message.command == MAV_CMD_ADVANCE:
                return got, message
            got.append(message)
    raise AssertionError("no ACK of the advance")


def test_time_stands_still_until_advanced_then_exactly_the_due_telemetry_comes_before_the_ack(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1, 2], demand=[2, 1], options=LOCKSTEP)
    client = client_factory(running.ports[1])
    client.hello()
    assert [m for m in client.poll(0.4) if m.get_type() != "COMMAND_ACK"] == []
    assert running.fleet.t == 0.0
    advance(client, 1, 2.0)
    got, ack = until_ack(client, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    kinds = Counter(m.get_type() for m in got)
    assert kinds["GLOBAL_POSITION_INT"] == 10  # 5 Hz over (0, 2]
    assert kinds["HEARTBEAT"] == 2
    assert kinds["NAMED_VALUE_FLOAT"] == 2 * 2  # two classes at 1 Hz
    positions = [m.time_boot_ms for m in got if m.get_type() == "GLOBAL_POSITION_INT"]
    assert positions == [200 * i for i in range(1, 11)]
    assert {m.name for m in got if m.get_type() == "NAMED_VALUE_FLOAT"} == {"demand.0", "demand.1"}
    assert running.fleet.t == 2.0
    assert [m for m in client.poll(0.3) if m.get_type() == "GLOBAL_POSITION_INT"] == []  # still again


def test_a_broadcast_reaching_every_socket_advances_once_and_every_vehicle_acks(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1, 2, 3], options=LOCKSTEP)
    clients = {s: client_factory(p) for s, p in running.ports.items()}
    for client in clients.values():
        client.hello()
    clients[1].poll(0.3)  # the vehicles learn their peers' addresses
    sender = clients[1]
    packet = M.MAVLink_command_long_message(0, 0, MAV_CMD_ADVANCE, 0, 1.0, 0, 0, 0, 0, 0, 0).pack(sender.mav)
    for port in running.ports.values():
        sender.sock.sendto(packet, ("127.0.0.1", port))
    acks = set()
    end = time.monotonic() + 5
    while len(acks) < 3 and time.monotonic() < end:
        for client in clients.values():
            acks |= {m.get_srcSystem() for m in client.poll(0.02)
                     if m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_ADVANCE}
    assert acks == {1, 2, 3}
    assert running.fleet.t == 1.0


def test_a_retransmitted_request_is_acknowledged_without_advancing_again(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1], options=LOCKSTEP)
    client = client_factory(running.ports[1])
    client.hello()
    advance(client, 1, 0.5, request_id=1)
    until_ack(client, 1)
    advance(client, 1, 0.5, request_id=1, confirmation=1)  # its ACK was "lost": the station retransmits
    _, ack = until_ack(client, 1)
    assert ack.result_param2 == 1
    assert running.fleet.t == 0.5
    advance(client, 1, 0.5, request_id=2)
    until_ack(client, 1)
    advance(client, 1, 0.25)
    until_ack(client, 1)
    assert running.fleet.t == 1.25


def test_advance_is_denied_without_lockstep(fleet_factory: Callable[..., Any],
                                            client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1], options=FleetOptions(lockstep=False))
    client = client_factory(running.ports[1])
    client.hello()
    advance(client, 1, 1.0)
    _, ack = until_ack(client, 1)
    assert ack.result == M.MAV_RESULT_DENIED


def test_mission_protocol_is_answered_at_once_while_time_stands_still(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1], options=LOCKSTEP)
    client = client_factory(running.ports[1])
    client.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    for seq in range(2):
        request = client.wait_for("MISSION_REQUEST_INT")
        assert request.seq == seq
        client.send(M.MAVLink_mission_item_int_message(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0, 473977420, 85455940,
                                                       10.0, 0))
    assert client.wait_for("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert client.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert running.fleet.t == 0.0


# ---------------------------------------------------------------------------------------------- replays


def replay_scenario(seed: int) -> Scenario:
    vehicles = default_vehicles([1, 2])
    lat, lon = offset(vehicles[0].home_lat, vehicles[0].home_lon, 0.5, 0.0)
    units = (WorkUnit(0, lat, lon, appear_s=0.0, hold_s=2.0), WorkUnit(1, lat, lon, appear_s=3.0, hold_s=1.0),
             WorkUnit(1, lat + 0.01, lon, appear_s=0.0))
    lossy = LinkFaults(loss=0.15, dup=0.1, reorder=0.1)
    return Scenario(vehicles=vehicles, units=units, classes=2, seed=seed,
                    sensors=SensorSpec(noise_sigma=0.5, dropout=0.2, rate_hz=2.0),
                    faults=ScenarioFaults(uplink=dataclasses.replace(lossy, dup=0.0, reorder=0.0), downlink=lossy))


def command_with_retries(client: Any, target: int, command: int, *params: float) -> None:
    echo = round(params[1]) if command == MAV_CMD_ADVANCE else 0  # the advance ACK echoes the request id
    for confirmation in range(20):
        p = [*params, *([0.0] * (7 - len(params)))]
        client.send(M.MAVLink_command_long_message(target, 1, command, confirmation, *p))
        try:
            client.wait_for("COMMAND_ACK", lambda m: m.command == command and m.get_srcSystem() == target
                            and m.result_param2 == echo, 0.5)
            return
        except AssertionError:
            continue
    raise AssertionError("command never acknowledged")


def one_replay(fleet_factory: Callable[..., Any], client_factory: Callable[..., Any], seed: int) -> dict[str, Any]:
    running = fleet_factory(replay_scenario(seed), options=LOCKSTEP)
    client = client_factory(running.ports[1])
    command_with_retries(client, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command_with_retries(client, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 488.0 + 5)
    for request in range(1, 7):
        command_with_retries(client, 1, MAV_CMD_ADVANCE, 1.0, request)
    summary: dict[str, Any] = running.stop()
    summary.pop("wall")
    return summary


def test_same_seed_and_requests_give_the_same_summary_and_another_seed_does_not(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    first = one_replay(fleet_factory, client_factory, 7)
    second = one_replay(fleet_factory, client_factory, 7)
    assert first == second
    assert first["virtual_time_s"] == 6.0
    assert first["units"][0]["done_by"] == 1 and first["units"][1]["done_by"] == 1
    assert [t["demand"] for t in first["truth"]][:2] == [[1, 1], [0, 1]]
    assert first["link"]["1"]["downlink"]["lost"] > 0 and first["counters"]["demand_dropouts"] > 0
    other = one_replay(fleet_factory, client_factory, 8)
    assert other["link"] != first["link"] or other["counters"] != first["counters"]
