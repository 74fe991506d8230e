"""The fleet over real UDP (in-process, port 0): telemetry, commands, sensed demand, work units, faults, signing."""

from __future__ import annotations

import math
import os
import socket
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as M

from sitl_mock.fleet import MAV_CMD_ADVANCE, Fleet, FleetOptions
from sitl_mock.geo import offset
from sitl_mock.link_faults import FaultyLink
from sitl_mock.mavext import extension_u32
from sitl_mock.runner import MAX_DATAGRAM_BYTES, RunConfig
from sitl_mock.scenario import (
    Blackout,
    Faults,
    LinkFaults,
    Scenario,
    SensorFailure,
    SensorSpec,
    VehicleDeath,
    WorkUnit,
    default_vehicles,
)

LOCKSTEP = FleetOptions(lockstep=True)
KEY = bytes(range(32))


def advance(client: Any, seconds: float, target: int = 1) -> list[Any]:
    """Advance the fleet; the messages that came before the ACK."""
    client.send(M.MAVLink_command_long_message(target, 1, MAV_CMD_ADVANCE, 0, seconds, 0, 0, 0, 0, 0, 0))
    got: list[Any] = []
    end = time.monotonic() + 5
    while time.monotonic() < end:
        for message in client.poll(0.02):
            if message.get_type() == "COMMAND_ACK" and message.command == MAV_CMD_ADVANCE:
                return got
            got.append(message)
    raise AssertionError("no ACK of the advance")


def count(messages: list[Any], kind: str, sysid: int | None = None) -> int:
    return sum(m.get_type() == kind and (sysid is None or m.get_srcSystem() == sysid) for m in messages)


def scenario(**kwargs: Any) -> Scenario:
    base: dict[str, Any] = {"vehicles": default_vehicles([1, 2]), "classes": 2, "seed": 1,
                            "sensors": SensorSpec(noise_sigma=0.0, dropout=0.0, rate_hz=1.0)}
    base.update(kwargs)
    return Scenario(**base)


def test_set_message_interval_changes_a_stream_and_get_reports_it(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1], options=LOCKSTEP)
    client = client_factory(running.ports[1])
    position = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    ack = client.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, position, 50_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert count(advance(client, 1.0), "GLOBAL_POSITION_INT") == 20
    client.command(1, M.MAV_CMD_GET_MESSAGE_INTERVAL, position)
    assert client.wait_for("MESSAGE_INTERVAL").interval_us == 50_000
    client.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, position, -1)
    assert count(advance(client, 1.0), "GLOBAL_POSITION_INT") == 0
    client.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, position, 0)  # back to the default 5 Hz
    assert count(advance(client, 1.0), "GLOBAL_POSITION_INT") == 5
    assert client.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000).result == M.MAV_RESULT_UNSUPPORTED


def test_autopilot_version_on_request_advertises_mission_int_and_unknown_commands_are_unsupported(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[3], options=LOCKSTEP)
    client = client_factory(running.ports[3])
    ack = client.command(3, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    version = client.wait_for("AUTOPILOT_VERSION")
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    client.command(3, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert client.wait_for("HOME_POSITION").latitude == round(47.397742 * 1e7)
    assert client.command(3, M.MAV_CMD_DO_WINCH).result == M.MAV_RESULT_UNSUPPORTED


def test_heartbeat_shows_px4_modes_arming_and_mission_current_reports_state_and_id(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1], options=LOCKSTEP)
    client = client_factory(running.ports[1])
    client.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    for seq in range(3):
        client.wait_for("MISSION_REQUEST_INT", lambda m, s=seq: m.seq == s)
        client.send(M.MAVLink_mission_item_int_message(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0, 473977420 + 100 * seq,
                                                       85455940, 5.0, 0))
    ack = client.wait_for("MISSION_ACK")
    current = client.wait_for("MISSION_CURRENT")
    assert (current.total, current.mission_state) == (3, M.MISSION_STATE_NOT_STARTED)
    assert extension_u32(current, 0) == extension_u32(ack, 0) != 0
    assert client.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    ack = client.command(1, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)  # AUTO.MISSION
    assert ack.result == M.MAV_RESULT_ACCEPTED
    messages = advance(client, 1.0)
    heartbeat = [m for m in messages if m.get_type() == "HEARTBEAT"][-1]
    assert heartbeat.autopilot == M.MAV_AUTOPILOT_PX4 and heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert heartbeat.custom_mode == (4 << 16) | (4 << 24) and heartbeat.system_status == M.MAV_STATE_ACTIVE
    current = [m for m in messages if m.get_type() == "MISSION_CURRENT"][-1]
    assert current.mission_state == M.MISSION_STATE_ACTIVE and current.mission_mode == 1
    ack = client.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 2, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert client.wait_for("MISSION_CURRENT", lambda m: m.seq == 2).total == 3
    assert client.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 7, 0).result == M.MAV_RESULT_DENIED
    client.send(M.MAVLink_mission_set_current_message(1, 1, 1))
    assert client.wait_for("MISSION_CURRENT", lambda m: m.seq == 1).seq == 1
    assert client.command(1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED


def test_sensed_demand_is_truth_plus_noise_and_work_units_reduce_it(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    vehicles = default_vehicles([1, 2])
    lat, lon = offset(vehicles[0].home_lat, vehicles[0].home_lon, 0.5, 0.0)
    units = (WorkUnit(0, lat, lon, hold_s=2.0), WorkUnit(0, lat + 0.01, lon), WorkUnit(1, lat + 0.01, lon))
    running = fleet_factory(scenario(vehicles=vehicles, units=units), options=LOCKSTEP)
    client = client_factory(running.ports[1])
    client.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    client.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 488.0 + 3)
    messages = advance(client, 4.0)
    demand = [(m.time_boot_ms, m.name, m.value) for m in messages if m.get_type() == "NAMED_VALUE_FLOAT"]
    assert (1000, "demand.0", 2.0) in demand and (1000, "demand.1", 1.0) in demand
    assert (2000, "demand.0", 1.0) in demand  # the unit at home was held for 2 s while airborne
    assert (4000, "demand.0", 1.0) in demand
    texts = [m.text for m in messages if m.get_type() == "STATUSTEXT"]
    assert "unit 0 class 0 done" in texts
    summary = running.stop()
    assert summary["units"][0]["done_by"] == 1 and summary["units"][1]["done_by"] is None
    assert summary["truth"][0] == {"t": 0.0, "demand": [2, 1]} and summary["truth"][-1]["demand"] == [1, 1]


def test_noise_and_dropout_follow_the_sensor_spec(fleet_factory: Callable[..., Any],
                                                  client_factory: Callable[..., Any]) -> None:
    units = tuple(WorkUnit(0, 47.3, 8.5) for _ in range(5))
    spec = SensorSpec(noise_sigma=0.5, dropout=0.25, rate_hz=10.0)
    running = fleet_factory(scenario(vehicles=default_vehicles([1]), units=units, classes=1, sensors=spec),
                            options=LOCKSTEP)
    client = client_factory(running.ports[1])
    client.hello()
    client.poll(0.1)
    values = []
    for _ in range(12):  # spans of 5 s: a 60 s burst would overflow the receiving socket's buffer
        values += [m.value for m in advance(client, 5.0) if m.get_type() == "NAMED_VALUE_FLOAT"]
    assert 600 * 0.7 < len(values) < 600 * 0.8
    mean = sum(values) / len(values)
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))
    assert mean == pytest.approx(5.0, abs=0.1) and std == pytest.approx(0.5, rel=0.15)


def test_dead_vehicle_falls_silent_blackout_cuts_the_link_and_failed_sensor_stops_reporting(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    faults = Faults(deaths=(VehicleDeath(2, 1.0),), blackouts=(Blackout(2.0, 3.0, (1,)),),
                    sensor_failures=(SensorFailure(1, 1.0, 1),))
    running = fleet_factory(scenario(faults=faults, units=(WorkUnit(0, 47.3, 8.5), WorkUnit(1, 47.3, 8.5))),
                            options=LOCKSTEP)
    client = client_factory(running.ports[1])
    watcher = client_factory(running.ports[2])
    watcher.hello()
    client.hello()
    client.poll(0.2)
    messages = advance(client, 4.0)
    watched = watcher.poll(0.3)
    times = sorted({m.time_boot_ms for m in messages if m.get_type() == "GLOBAL_POSITION_INT"})
    assert times == [t for t in range(200, 4001, 200) if not 2000 <= t < 3000]
    names = Counter(m.name for m in messages if m.get_type() == "NAMED_VALUE_FLOAT")
    assert names == Counter({"demand.0": 3})  # t = 1, 3, 4 (2: blackout); class 1 failed from t = 1
    assert max(m.time_boot_ms for m in watched if m.get_type() == "GLOBAL_POSITION_INT") < 1000
    summary = running.stop()
    assert [v["dead"] for v in summary["vehicles"]] == [False, True]
    assert summary["vehicles"][0]["blackout_dropped"] > 0


def test_seeded_link_faults_have_the_asked_rates_and_repeat_with_the_seed() -> None:
    faults = LinkFaults(loss=0.2, dup=0.1, reorder=0.1)

    def fates(seed: int) -> list[int]:
        link = FaultyLink(faults, seed, 1, 2)
        out: list[int] = []
        for i in range(5000):
            out.extend(link.submit(i, now=i * 0.001))
        out.extend(link.due(1e9))
        return out

    first = fates(4)
    assert fates(4) == first and fates(5) != first
    delivered = set(first)
    assert 0.17 < 1 - len(delivered) / 5000 < 0.23
    assert 0.07 < (len(first) - len(delivered)) / len(delivered) < 0.13
    assert first != sorted(first)  # some were overtaken


def test_signed_fleet_drops_unsigned_and_wrongly_signed_packets_and_signs_its_own(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    config = RunConfig(gcs=None, listen=("127.0.0.1", 0), sign_key=KEY, status_s=0)
    running = fleet_factory(scenario(vehicles=default_vehicles([1])), config=config)
    plain = client_factory(running.ports[1])
    wrong = client_factory(running.ports[1], sign_key=bytes(32))
    good = client_factory(running.ports[1], sign_key=KEY)
    for client in (plain, wrong):
        client.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    plain.poll(0.3)
    assert running.fleet.autopilots[1].vehicle.armed is False
    ack = good.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_signed()
    assert running.fleet.autopilots[1].vehicle.armed is True
    assert all(m.get_signed() for m in good.poll(1.2))
    counters = running.runner.counters()
    assert (counters["unsigned"], counters["bad_signature"]) == (1, 1)
    assert "unsigned 1 badsig 1" in running.runner.status_line()


def test_garbage_bytes_are_counted_and_dropped_and_the_vehicle_still_answers(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1], options=LOCKSTEP)
    client = client_factory(running.ports[1])
    rng_bytes = os.urandom(4096)
    for i in range(0, 4096, 97):
        client.send_raw(b"\xfd" + rng_bytes[i:i + 96])
    client.send_raw(b"\xfd\x09\x00\x00\x00\x01\x01\x00\x00\x00" + b"\x00" * 11)  # header + bad CRC
    assert client.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert running.runner.counters()["malformed"] >= 1


def test_shared_socket_routes_by_target_system(fleet_factory: Callable[..., Any],
                                                client_factory: Callable[..., Any]) -> None:
    config = RunConfig(gcs=None, listen=None, shared_socket=True, status_s=0)
    running = fleet_factory(scenario(vehicles=default_vehicles([4, 9])), config=config, options=LOCKSTEP)
    (port,) = set(running.ports.values())
    client = client_factory(port)
    assert client.command(9, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).get_srcSystem() == 9
    assert running.fleet.autopilots[9].vehicle.armed and not running.fleet.autopilots[4].vehicle.armed
    sources = {m.get_srcSystem() for m in advance(client, 1.0, target=0) if m.get_type() == "HEARTBEAT"}
    assert sources == {4, 9}


def test_delay_holds_every_packet_for_the_asked_time() -> None:
    link = FaultyLink(LinkFaults(delay_ms=50.0), 0, 1, 3)
    assert link.submit("a", now=1.0) == [] and link.deadline() == pytest.approx(1.05)
    assert link.due(1.049) == [] and link.due(1.05) == ["a"]


def test_lockstep_keepalive_heartbeats_come_on_the_wall_clock_while_time_stands_still(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    config = RunConfig(gcs=None, listen=("127.0.0.1", 0), status_s=0, keepalive_s=0.1)
    running = fleet_factory(sysids=[1], options=LOCKSTEP, config=config)
    client = client_factory(running.ports[1])
    client.hello()
    got = client.poll(0.8)
    assert count(got, "HEARTBEAT") >= 3 and count(got, "GLOBAL_POSITION_INT") == 0
    assert running.fleet.t == 0.0


def test_mission_start_flies_from_the_asked_item(fleet_factory: Callable[..., Any],
                                                 client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1], options=LOCKSTEP)
    client = client_factory(running.ports[1])
    client.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    for seq in range(3):
        client.wait_for("MISSION_REQUEST_INT", lambda m, s=seq: m.seq == s)
        client.send(M.MAVLink_mission_item_int_message(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0, 473977420 + 300 * seq,
                                                       85455940, 5.0, 0))
    client.wait_for("MISSION_ACK")
    assert client.command(1, M.MAV_CMD_MISSION_START, 1).result == M.MAV_RESULT_DENIED  # not armed
    client.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.command(1, M.MAV_CMD_MISSION_START, 1).result == M.MAV_RESULT_ACCEPTED
    reached = [m.seq for m in advance(client, 10.0) if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [1, 2]


def test_parameters_list_read_and_set_and_a_live_one_changes_the_flight(
        fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1], options=LOCKSTEP, flavor="ardupilot")
    client = client_factory(running.ports[1])
    client.send(M.MAVLink_param_request_list_message(1, 1))
    first = client.wait_for("PARAM_VALUE")
    values = {first.param_id: first.param_value}
    for _ in range(first.param_count - 1):
        message = client.wait_for("PARAM_VALUE")
        values[message.param_id] = message.param_value
    assert values["SYSID_THISMAV"] == 1 and values["WPNAV_SPEED"] == pytest.approx(800.0)
    client.send(M.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 250.0, M.MAV_PARAM_TYPE_REAL32))
    assert client.wait_for("PARAM_VALUE", lambda m: m.param_id == "WPNAV_SPEED").param_value == pytest.approx(250.0)
    client.send(M.MAVLink_param_request_read_message(1, 1, b"WPNAV_SPEED", -1))
    assert client.wait_for("PARAM_VALUE").param_value == pytest.approx(250.0)
    assert running.fleet.autopilots[1].vehicle.speed == pytest.approx(2.5)


def test_reposition_flies_to_the_point_and_holds(fleet_factory: Callable[..., Any],
                                                 client_factory: Callable[..., Any]) -> None:
    running = fleet_factory(sysids=[1], options=LOCKSTEP)
    client = client_factory(running.ports[1])
    lat, lon = offset(47.397742, 8.545594, 40.0, 0.0)
    assert client.command(1, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, 498.0).result == \
        M.MAV_RESULT_DENIED  # disarmed
    client.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.command(1, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, 498.0).result == \
        M.MAV_RESULT_ACCEPTED
    positions = [m for m in advance(client, 15.0) if m.get_type() == "GLOBAL_POSITION_INT"]
    last = positions[-1]
    # COMMAND_LONG carries lat/lon as float32: 3.8e-6° (38 in degE7) near 47°
    assert abs(last.lat - round(lat * 1e7)) <= 38 and abs(last.lon - round(lon * 1e7)) <= 38
    assert abs(positions[0].lat - round(47.397742 * 1e7)) < 20_000  # it flew there
    assert last.relative_alt == pytest.approx(10_000, abs=500)


def test_a_span_leaves_in_few_datagrams_of_whole_packets_in_the_order_the_fleet_made_them(
        fleet_factory: Callable[..., Any]) -> None:
    config = RunConfig(gcs=None, listen=None, shared_socket=True, status_s=0)
    vehicles = default_vehicles([1, 2, 3, 4, 5, 6])
    running = fleet_factory(scenario(vehicles=vehicles, classes=4), config=config, options=LOCKSTEP)
    (port,) = set(running.ports.values())
    reference = Fleet(scenario(vehicles=vehicles, classes=4), LOCKSTEP)  # the same fleet, no sockets
    reference.start()
    expected = [(s, m.get_type()) for s, m in reference.advance(3.0)] + [(1, "COMMAND_ACK")]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)
    mav, parser = M.MAVLink(None, srcSystem=255, srcComponent=190), M.MAVLink(None)
    try:
        sock.sendto(M.MAVLink_command_long_message(1, 1, MAV_CMD_ADVANCE, 0, 3.0, 0, 0, 0, 0, 0, 0).pack(mav),
                    ("127.0.0.1", port))
        got: list[Any] = []
        sizes: list[int] = []
        while not got or got[-1].get_type() != "COMMAND_ACK":
            data = sock.recv(65535)
            sizes.append(len(data))
            got.extend(parser.parse_buffer(data) or [])
            assert parser.buf_len() == 0  # no packet runs on into the next datagram
    finally:
        sock.close()
    assert [(m.get_srcSystem(), m.get_type()) for m in got] == expected
    assert max(sizes) <= MAX_DATAGRAM_BYTES and len(sizes) * 5 < len(got)


def test_a_control_packet_releases_what_the_link_holds_first_in_order_without_waiting() -> None:
    link = FaultyLink(LinkFaults(delay_ms=20.0, reorder=0.5), 3, 1, 3)
    held = [p for i in range(20) for p in link.submit(i, now=1.0)]
    assert held == [] and link.deadline() is not None
    out = link.submit_in_order("ack", now=1.0)  # no wall time has passed
    assert out[-1] == "ack" and sorted(out[:-1]) == list(range(20)) and out[:-1] != list(range(20))
    assert link.deadline() is None and link.submit_in_order("next", now=1.0) == ["next"]


def test_an_advance_is_acknowledged_after_what_every_vehicle_sent_in_its_span_on_a_delaying_link(
        fleet_factory: Callable[..., Any]) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)
    slow = LinkFaults(reorder=0.3, delay_ms=30.0)
    config = RunConfig(gcs=sock.getsockname(), listen=None, status_s=0)
    running = fleet_factory(scenario(vehicles=default_vehicles([1, 2, 3]), faults=Faults(uplink=slow, downlink=slow)),
                            config=config, options=LOCKSTEP)
    mav, parser = M.MAVLink(None, srcSystem=255, srcComponent=190), M.MAVLink(None)
    heartbeats: Counter[int] = Counter()
    try:
        for k in range(1, 6):  # each advance right after the previous ACK: faster than the link's delay
            sock.sendto(M.MAVLink_command_long_message(1, 1, MAV_CMD_ADVANCE, 0, 1.0, k, 0, 0, 0, 0, 0).pack(mav),
                        ("127.0.0.1", running.ports[1]))
            acked = False
            while not acked:
                for message in parser.parse_buffer(sock.recv(65535)) or []:
                    if message.get_type() == "HEARTBEAT":
                        heartbeats[message.get_srcSystem()] += 1
                    acked = acked or (message.get_type() == "COMMAND_ACK" and message.command == MAV_CMD_ADVANCE)
            assert heartbeats == Counter({1: k + 1, 2: k + 1, 3: k + 1})  # t = 0 … k, nothing left behind
    finally:
        sock.close()
