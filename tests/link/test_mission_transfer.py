"""The mission-transfer state machines, driven by hand with a fake clock: no sockets, no waiting."""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import FakeClock, InvalidMission, LinkError, LinkTimeout, MissionItem, MissionRejected
from link.errors import CommandRejected, RemoteProtocolError, TransferCancelled
from link.mission_transfer import (
    HANDSHAKE_RETRIES,
    HANDSHAKE_TIMEOUT_S,
    ITEM_RETRIES,
    ITEM_TIMEOUT_S,
    MAX_RETRIES,
    NO_SPACE_RETRY_S,
    RESTART_AFTER,
    TIMEOUT_S,
    CommandTransfer,
    MissionClear,
    MissionDownload,
    MissionUpload,
    State,
    Step,
)

GCS = {"own_system": 255, "own_component": 190, "target_system": 1, "target_component": 1}
REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT


def names(step: Step) -> list[str]:
    return [m.get_type() for m in step.send]


def request(seq: int, *, legacy: bool = False, target: int = 255, mission_type: int = 0) -> Any:
    if legacy:
        return mavlink.MAVLink_mission_request_message(target, 190, seq, mission_type)
    return mavlink.MAVLink_mission_request_int_message(target, 190, seq, mission_type)


def ack(result: int, mission_type: int = 0) -> Any:
    return mavlink.MAVLink_mission_ack_message(255, 190, result, mission_type)


def run_upload(machine: MissionUpload, vehicle: Any, clock: FakeClock, n: int) -> None:
    machine.start(clock.now())
    run_upload_from_count(machine, vehicle, clock, n)


def run_upload_from_count(machine: MissionUpload, vehicle: Any, clock: FakeClock, n: int) -> None:
    """The vehicle requests every item of a (re-)sent MISSION_COUNT, then accepts."""
    for seq in range(n):
        assert names(machine.handle(vehicle(request(seq)), clock.now())) == ["MISSION_ITEM_INT"]
    machine.handle(vehicle(ack(mavlink.MAV_MISSION_ACCEPTED)), clock.now())


# ---------------------------------------------------------------- upload


def test_upload_sends_count_then_each_requested_item_then_finishes_on_ack(vehicle: Any, make_waypoints: Any) -> None:
    v, clock, items = vehicle(), FakeClock(100.0), make_waypoints(3)
    machine = MissionUpload(items, **GCS)
    step = machine.start(clock.now())
    assert names(step) == ["MISSION_COUNT"] and step.send[0].count == 3
    assert step.deadline == pytest.approx(100.0 + HANDSHAKE_TIMEOUT_S)
    sent = []
    for seq in range(3):
        step = machine.handle(v(request(seq)), clock.advance(0.01))
        sent.append(step.send[0])
        assert step.deadline == pytest.approx(clock.now() + ITEM_TIMEOUT_S)
    assert [m.seq for m in sent] == [0, 1, 2]
    assert sent[1].x == items[1].x and sent[1].frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    step = machine.handle(v(ack(mavlink.MAV_MISSION_ACCEPTED)), clock.now())
    assert machine.state is State.DONE and step.deadline is None and machine.error is None
    assert machine.result is not None and machine.result.count == 3 and machine.result.resent == 0


def test_upload_answers_legacy_mission_request_with_mission_item_int(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(2), **GCS)
    machine.start(clock.now())
    for seq in range(2):
        assert names(machine.handle(v(request(seq, legacy=True)), clock.now())) == ["MISSION_ITEM_INT"]
    machine.handle(v(ack(0)), clock.now())
    assert machine.state is State.DONE


def test_upload_resends_count_but_gives_up_after_retries(make_waypoints: Any) -> None:
    clock = FakeClock()
    machine = MissionUpload(make_waypoints(2), **GCS)
    step = machine.start(clock.now())
    counts = len(step.send)
    while step.deadline is not None:
        clock.set(step.deadline)
        step = machine.poll(clock.now())
        counts += len(step.send)
    assert counts == 1 + HANDSHAKE_RETRIES
    assert isinstance(machine.error, LinkTimeout) and machine.error.attempts == 1 + HANDSHAKE_RETRIES
    assert clock.now() == pytest.approx(HANDSHAKE_TIMEOUT_S * (1 + HANDSHAKE_RETRIES))
    assert clock.now() == pytest.approx(TIMEOUT_S * (1 + MAX_RETRIES))  # the specification's patience


def test_upload_resends_items_but_gives_up_after_retries(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(3), **GCS)
    machine.start(clock.now())
    step = machine.handle(v(request(0)), clock.now())
    resent = []
    while step.deadline is not None:
        clock.set(step.deadline)
        step = machine.poll(clock.now())
        resent += [m.get_type() for m in step.send]
    # the last item for a default timeout, then a fresh COUNT (the vehicle may have dropped us) until given up
    assert resent == ["MISSION_ITEM_INT"] * (RESTART_AFTER - 1) + ["MISSION_COUNT"] * (1 + HANDSHAKE_RETRIES)
    assert machine.state is State.FAILED and isinstance(machine.error, LinkTimeout)
    assert clock.now() == pytest.approx(TIMEOUT_S + HANDSHAKE_TIMEOUT_S * (1 + HANDSHAKE_RETRIES))


def test_upload_poll_before_the_deadline_sends_nothing(make_waypoints: Any) -> None:
    clock = FakeClock()
    machine = MissionUpload(make_waypoints(1), **GCS)
    first = machine.start(clock.now())
    step = machine.poll(clock.advance(HANDSHAKE_TIMEOUT_S / 2))
    assert step.send == () and step.deadline == first.deadline


def lose_the_final_ack(machine: MissionUpload, vehicle: Any, clock: FakeClock) -> None:
    """A 2-item upload whose final ACK is lost: both items requested and sent, then the last one re-sent."""
    machine.start(clock.now())
    machine.handle(vehicle(request(0)), clock.now())
    step = machine.handle(vehicle(request(1)), clock.now())
    clock.set(step.deadline)
    assert [m.seq for m in machine.poll(clock.now()).send] == [1]


def test_upload_recovers_a_lost_final_ack_by_resending_the_last_item(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(2), **GCS)
    lose_the_final_ack(machine, v, clock)
    machine.handle(v(ack(0)), clock.now())
    assert machine.state is State.DONE and machine.result is not None and machine.result.resent == 1


def test_upload_starts_again_when_a_re_sent_last_item_is_refused(vehicle: Any, make_waypoints: Any) -> None:
    # ArduPilot: the final ACK ACCEPTED is lost; the last item, re-sent, reaches a vehicle no longer receiving,
    # which answers MAV_MISSION_ERROR. Whether it holds our mission is unknown: upload it again
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(2), **GCS)
    lose_the_final_ack(machine, v, clock)
    step = machine.handle(v(ack(mavlink.MAV_MISSION_ERROR)), clock.now())
    assert names(step) == ["MISSION_COUNT"] and machine.state is State.COUNTING
    run_upload_from_count(machine, v, clock, 2)
    assert machine.state is State.DONE and machine.result is not None and machine.result.resent == 2


def test_upload_passes_over_a_late_error_for_an_earlier_upload_while_counting(
    vehicle: Any, make_waypoints: Any
) -> None:
    # a duplicated item of the last upload reached the vehicle after that upload ended: its ERROR is no verdict
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(2), **GCS)
    machine.start(clock.now())
    step = machine.handle(v(ack(mavlink.MAV_MISSION_ERROR)), clock.now())
    assert step.send == () and machine.state is State.COUNTING  # passed over: our COUNT is on its way
    run_upload_from_count(machine, v, clock, 2)
    assert machine.state is State.DONE


def test_upload_whose_count_is_always_refused_as_not_receiving_fails_naming_it(
    vehicle: Any, make_waypoints: Any
) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(2), **GCS)
    step = machine.start(clock.now())
    while not machine.done:
        machine.handle(v(ack(mavlink.MAV_MISSION_ERROR)), clock.now())
        clock.set(step.deadline)
        step = machine.poll(clock.now())
    assert isinstance(machine.error, MissionRejected) and machine.error.stage == "count"
    assert clock.now() < 1 + MAX_RETRIES * HANDSHAKE_TIMEOUT_S


def test_upload_refused_after_every_restart_fails_naming_the_refusal(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(1), **GCS)
    machine.start(clock.now())
    for _ in range(MAX_RETRIES + 1):
        step = machine.handle(v(request(0)), clock.now())
        clock.set(step.deadline)
        machine.poll(clock.now())
        machine.handle(v(ack(mavlink.MAV_MISSION_ERROR)), clock.now())
    assert machine.state is State.FAILED and isinstance(machine.error, MissionRejected)
    assert machine.error.result == mavlink.MAV_MISSION_ERROR


def test_upload_restarts_when_the_vehicle_dropped_it(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(3), **GCS)
    machine.start(clock.now())
    machine.handle(v(request(0)), clock.now())
    # the vehicle answers a late duplicate of our earlier REQUEST_LIST: it is downloading, not receiving
    step = machine.handle(v(mavlink.MAVLink_mission_count_message(255, 190, 7, 0)), clock.now())
    assert names(step) == ["MISSION_COUNT"] and step.send[0].count == 3
    for seq in range(3):
        machine.handle(v(request(seq)), clock.now())
    machine.handle(v(ack(0)), clock.now())
    assert machine.state is State.DONE


def test_upload_ack_too_early_is_a_remote_protocol_error(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(3), **GCS)
    machine.start(clock.now())
    machine.handle(v(request(0)), clock.now())
    machine.handle(v(ack(mavlink.MAV_MISSION_ACCEPTED)), clock.now())
    assert machine.state is State.FAILED and isinstance(machine.error, RemoteProtocolError)
    assert "1 of 3" in str(machine.error)


def test_upload_tolerates_duplicated_late_and_reordered_requests(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(4), **GCS)
    machine.start(clock.now())
    answered = []
    for seq in [0, 0, 1, 0, 2, 1, 3, 3, 2]:
        step = machine.handle(v(request(seq)), clock.advance(0.01))
        answered += [m.seq for m in step.send]
    assert answered == [0, 0, 1, 0, 2, 1, 3, 3, 2]
    machine.handle(v(ack(0)), clock.now())
    assert machine.state is State.DONE and machine.result is not None and machine.result.duplicate_requests == 5


def test_upload_ignores_invalid_sequence_mid_transfer(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(3), **GCS)
    machine.start(clock.now())
    machine.handle(v(request(0)), clock.now())
    step = machine.handle(v(ack(mavlink.MAV_MISSION_INVALID_SEQUENCE)), clock.now())
    assert machine.state is State.SENDING and step.send == ()
    machine.handle(v(request(1)), clock.now())
    machine.handle(v(request(2)), clock.now())
    machine.handle(v(ack(0)), clock.now())
    assert machine.state is State.DONE


def test_upload_retries_no_space_while_the_autopilot_starts_then_succeeds(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(2), **GCS)
    step = machine.start(clock.now())
    counts = 1
    for _ in range(4):  # "not ready" for about four seconds
        step = machine.handle(v(ack(mavlink.MAV_MISSION_NO_SPACE)), clock.advance(0.01))
        assert step.send == () and step.deadline == pytest.approx(clock.now() + NO_SPACE_RETRY_S)
        clock.set(step.deadline)
        step = machine.poll(clock.now())
        counts += names(step).count("MISSION_COUNT")
    assert counts == 5 and machine.state is State.COUNTING
    machine.handle(v(request(0)), clock.now())
    machine.handle(v(request(1)), clock.now())
    machine.handle(v(ack(0)), clock.now())
    assert machine.state is State.DONE


def test_upload_no_space_for_longer_than_the_window_is_a_rejection(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(2), **GCS, no_space_window_s=3.0)
    machine.start(clock.now())
    while not machine.done:
        step = machine.handle(v(ack(mavlink.MAV_MISSION_NO_SPACE)), clock.now())
        if step.deadline is not None:
            clock.set(step.deadline)
            machine.poll(clock.now())
    error = machine.error
    assert isinstance(error, MissionRejected)
    assert (error.result, error.sysid, error.stage) == (mavlink.MAV_MISSION_NO_SPACE, 1, "count")
    assert "NO_SPACE" in str(error)


def test_upload_error_ack_mid_transfer_is_a_rejection_naming_the_stage(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(3), **GCS)
    machine.start(clock.now())
    machine.handle(v(request(0)), clock.now())
    machine.handle(v(ack(mavlink.MAV_MISSION_UNSUPPORTED_FRAME)), clock.now())
    assert isinstance(machine.error, MissionRejected) and machine.error.stage == "items"
    assert machine.error.result == mavlink.MAV_MISSION_UNSUPPORTED_FRAME


def test_upload_request_beyond_the_count_is_a_remote_protocol_error(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(2), **GCS)
    machine.start(clock.now())
    step = machine.handle(v(request(5)), clock.now())
    assert isinstance(machine.error, RemoteProtocolError) and names(step) == ["MISSION_ACK"]


def test_upload_filters_replies_by_source_and_target(vehicle: Any, make_waypoints: Any) -> None:
    clock = FakeClock()
    machine = MissionUpload(make_waypoints(1), **GCS)
    machine.start(clock.now())
    ignored = [
        vehicle(2, 1)(request(0)),  # another vehicle
        vehicle(1, 154)(request(0)),  # another component of our vehicle
        vehicle()(request(0, target=254)),  # addressed to another ground station
        vehicle()(request(0, mission_type=1)),  # another mission type
        vehicle(2, 1)(ack(mavlink.MAV_MISSION_ERROR)),
    ]
    for message in ignored:
        assert machine.handle(message, clock.now()).send == ()
    assert machine.state is State.COUNTING
    machine.handle(vehicle()(request(0, target=0)), clock.now())  # broadcast is fine
    machine.handle(vehicle()(ack(0)), clock.now())
    assert machine.state is State.DONE


@pytest.mark.parametrize(
    ("items", "field"),
    [
        ([MissionItem(0, REL_INT, WAYPOINT, current=1), MissionItem(2, REL_INT, WAYPOINT)], "seq"),
        ([MissionItem(0, REL_INT, WAYPOINT, current=1), MissionItem(1, REL_INT, WAYPOINT, current=1)], "current"),
        ([MissionItem(0, REL_INT, WAYPOINT)], "current"),
        ([MissionItem(0, mavlink.MAV_FRAME_RESERVED_13, WAYPOINT, current=1)], "frame"),
        ([MissionItem(0, REL_INT, WAYPOINT, current=1, x=950_000_000)], "x"),
        ([MissionItem(0, REL_INT, WAYPOINT, current=1, autocontinue=2)], "autocontinue"),
        ([MissionItem(0, REL_INT, WAYPOINT, current=1, param1=float("inf"))], "param1"),
        ([MissionItem(0, REL_INT, WAYPOINT, current=1, z=1e39)], "z"),  # finite, but ±inf as a float32
        ([MissionItem(0, REL_INT, WAYPOINT, current=1, mission_type=1)], "mission_type"),
    ],
)
def test_upload_validates_the_mission_before_the_first_packet(items: list[MissionItem], field: str) -> None:
    with pytest.raises(InvalidMission) as caught:
        MissionUpload(items, **GCS)
    assert caught.value.field == field and field in str(caught.value)


def test_upload_can_be_cancelled(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(3), **GCS)
    machine.start(clock.now())
    machine.handle(v(request(0)), clock.now())
    step = machine.cancel(clock.now())
    assert names(step) == ["MISSION_ACK"] and step.send[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert machine.state is State.CANCELLED and isinstance(machine.error, TransferCancelled)
    assert machine.handle(v(request(1)), clock.now()).send == () and machine.poll(clock.advance(9)).send == ()


def test_upload_reads_the_opaque_id_extension_of_the_final_ack(vehicle: Any, make_waypoints: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionUpload(make_waypoints(1), **GCS)
    machine.start(clock.now())
    machine.handle(v(request(0)), clock.now())
    wire = v.wire(ack(0))
    # append opaque_id (uint32 at payload offset 4) the way a newer dialect would: re-frame the packet, new CRC
    head = mavlink.HEADER_LEN_V2
    payload = bytes(wire[head : head + wire[1]]).ljust(4, b"\0") + (0xCAFE1234).to_bytes(4, "little")
    header = bytes(wire[:1]) + bytes([len(payload)]) + bytes(wire[2:head])
    crc = mavlink.x25crc(header[1:] + payload)
    crc.accumulate(bytes([mavlink.MAVLink_mission_ack_message.crc_extra]))
    (message,) = v.codec.decode_datagram(header + payload + struct.pack("<H", crc.crc))
    assert message.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_ACK and message.type == mavlink.MAV_MISSION_ACCEPTED
    machine.handle(message, clock.now())
    assert machine.result is not None and machine.result.opaque_id == 0xCAFE1234


def _random_message(rng: np.random.Generator, v_ok: Any, v_other: Any) -> Any:
    seq = int(rng.integers(-1, 6)) % 65536
    kind = int(rng.integers(0, 7))
    sender = v_ok if rng.random() < 0.5 else v_other
    mission_type = int(rng.choice([0, 0, 0, 1, 2, 255]))
    target = int(rng.choice([255, 255, 0, 1, 254]))
    if kind == 0:
        message = mavlink.MAVLink_mission_request_int_message(target, 190, seq, mission_type)
    elif kind == 1:
        message = mavlink.MAVLink_mission_request_message(target, 0, seq, mission_type)
    elif kind == 2:
        message = mavlink.MAVLink_mission_ack_message(target, 190, int(rng.integers(0, 16)), mission_type)
    elif kind == 3:
        message = mavlink.MAVLink_mission_count_message(target, 190, seq, mission_type)
    elif kind == 4:
        message = mavlink.MAVLink_mission_item_int_message(
            target, 190, seq, REL_INT, WAYPOINT, 0, 1, 0, 0, 0, 0, int(rng.integers(-1e9, 1e9)), 0, 1.0, mission_type
        )
    elif kind == 5:
        message = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)
    else:
        message = mavlink.MAVLink_command_ack_message(WAYPOINT, int(rng.integers(0, 10)), 0, 0, target, 190)
    return sender(message)


@pytest.mark.parametrize("machine_kind", ["upload", "download", "clear", "command"])
def test_machines_do_not_crash_on_random_messages(vehicle: Any, make_waypoints: Any, machine_kind: str) -> None:
    rng = np.random.default_rng(20261214)
    v_ok, v_other = vehicle(), vehicle(9, 1)
    for _ in range(60):
        clock = FakeClock()
        machine: Any
        if machine_kind == "upload":
            machine = MissionUpload(make_waypoints(4), **GCS)
        elif machine_kind == "download":
            machine = MissionDownload(**GCS)
        elif machine_kind == "clear":
            machine = MissionClear(**GCS)
        else:
            machine = CommandTransfer(WAYPOINT, [1, 2], **GCS)
        step = machine.start(clock.now())
        for _ in range(40):
            if rng.random() < 0.2 and step.deadline is not None:
                clock.set(step.deadline)
                step = machine.poll(clock.now())
            else:
                step = machine.handle(_random_message(rng, v_ok, v_other), clock.advance(0.01))
            assert isinstance(step, Step)
            assert (step.deadline is None) == machine.done
        assert machine.state in set(State)
        assert machine.error is None or isinstance(machine.error, LinkError)


def test_upload_completes_with_unrelated_traffic_interleaved(vehicle: Any, make_waypoints: Any) -> None:
    rng = np.random.default_rng(7)
    v, other = vehicle(), vehicle(9, 1)
    clock = FakeClock()
    machine = MissionUpload(make_waypoints(5), **GCS)
    machine.start(clock.now())
    for seq in range(5):
        for _ in range(5):  # noise from another vehicle
            machine.handle(_random_message(rng, other, other), clock.now())
        machine.handle(v(request(seq)), clock.now())
    machine.handle(v(ack(0)), clock.now())
    assert machine.state is State.DONE


# ---------------------------------------------------------------- download


def item_int(seq: int, x: int = 473977000) -> Any:
    return mavlink.MAVLink_mission_item_int_message(
        255, 190, seq, REL_INT, WAYPOINT, int(seq == 0), 1, 0, 0, 0, 0, x, 85456000, 20, 0
    )


def test_download_requests_every_item_then_acks(vehicle: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionDownload(**GCS)
    assert names(machine.start(clock.now())) == ["MISSION_REQUEST_LIST"]
    step = machine.handle(v(mavlink.MAVLink_mission_count_message(255, 190, 3, 0)), clock.now())
    assert names(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 0
    for seq in range(3):
        step = machine.handle(v(item_int(seq)), clock.now())
    assert names(step) == ["MISSION_ACK"] and step.send[0].type == mavlink.MAV_MISSION_ACCEPTED
    assert machine.result is not None and [i.seq for i in machine.result.items] == [0, 1, 2]


def test_download_re_requests_a_lost_item_but_gives_up_after_retries(vehicle: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionDownload(**GCS)
    machine.start(clock.now())
    step = machine.handle(v(mavlink.MAVLink_mission_count_message(255, 190, 2, 0)), clock.now())
    step = machine.handle(v(item_int(0)), clock.now())
    requests = []
    while step.deadline is not None:
        clock.set(step.deadline)
        step = machine.poll(clock.now())
        requests += [m.seq for m in step.send]
    assert requests == [1] * ITEM_RETRIES and isinstance(machine.error, LinkTimeout)


def test_download_ignores_duplicated_and_reordered_items(vehicle: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionDownload(**GCS)
    machine.start(clock.now())
    machine.handle(v(mavlink.MAVLink_mission_count_message(255, 190, 3, 0)), clock.now())
    for seq in [0, 0, 2, 1, 1, 2]:
        machine.handle(v(item_int(seq, x=seq)), clock.now())
    assert machine.result is not None and [i.x for i in machine.result.items] == [0, 1, 2]


def test_download_takes_legacy_float_items_and_a_repeated_count(vehicle: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionDownload(**GCS)
    machine.start(clock.now())
    count = mavlink.MAVLink_mission_count_message(255, 190, 1, 0)
    machine.handle(v(count), clock.now())
    assert names(machine.handle(v(count), clock.now())) == ["MISSION_REQUEST_INT"]  # our request was lost
    legacy = mavlink.MAVLink_mission_item_message(
        255, 190, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, WAYPOINT, 1, 1, 0, 0, 0, 0, 47.3977, 8.5456, 20, 0)
    machine.handle(v(legacy), clock.now())
    assert machine.result is not None
    item = machine.result.items[0]
    assert item.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert abs(item.x - 473977000) <= 60 and abs(item.y - 85456000) <= 60  # float32 degrees


def test_download_of_an_empty_mission_acks_at_once(vehicle: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionDownload(**GCS)
    machine.start(clock.now())
    step = machine.handle(v(mavlink.MAVLink_mission_count_message(255, 190, 0, 0)), clock.now())
    assert names(step) == ["MISSION_ACK"] and machine.result is not None and machine.result.items == ()


def test_download_can_be_cancelled_and_a_nack_is_a_rejection(vehicle: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionDownload(**GCS)
    machine.start(clock.now())
    machine.handle(v(mavlink.MAVLink_mission_count_message(255, 190, 4, 0)), clock.now())
    step = machine.cancel(clock.now())
    assert step.send[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED and machine.state is State.CANCELLED
    other = MissionDownload(**GCS)
    other.start(clock.now())
    other.handle(v(ack(mavlink.MAV_MISSION_DENIED)), clock.now())
    assert isinstance(other.error, MissionRejected) and other.error.stage == "download"


# ---------------------------------------------------------------- clear and command


def test_clear_resends_until_acked(vehicle: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = MissionClear(**GCS)
    step = machine.start(clock.now())
    clock.set(step.deadline)
    assert names(machine.poll(clock.now())) == ["MISSION_CLEAR_ALL"]
    machine.handle(v(ack(0)), clock.now())
    assert machine.state is State.DONE


def test_command_resends_with_rising_confirmation_and_reports_rejection(vehicle: Any) -> None:
    v, clock = vehicle(), FakeClock()
    machine = CommandTransfer(mavlink.MAV_CMD_MISSION_START, [0, 0], **GCS)
    step = machine.start(clock.now())
    assert step.send[0].confirmation == 0
    clock.set(step.deadline)
    step = machine.poll(clock.now())
    assert step.send[0].confirmation == 1
    start, in_progress = mavlink.MAV_CMD_MISSION_START, mavlink.MAV_RESULT_IN_PROGRESS
    failed = mavlink.MAV_RESULT_FAILED
    step = machine.handle(v(mavlink.MAVLink_command_ack_message(start, in_progress, 50, 0, 255, 190)), clock.now())
    assert not machine.done and step.deadline is not None and step.deadline > clock.now() + TIMEOUT_S
    other = mavlink.MAV_CMD_NAV_LAND
    machine.handle(v(mavlink.MAVLink_command_ack_message(other, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)),
                   clock.now())
    assert not machine.done
    machine.handle(v(mavlink.MAVLink_command_ack_message(start, failed, 0, 0, 255, 190)), clock.now())
    assert isinstance(machine.error, CommandRejected) and machine.error.result == failed
    assert "FAILED" in str(machine.error)


def test_command_gives_up_after_retries() -> None:
    clock = FakeClock()
    machine = CommandTransfer(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1], **GCS)
    step = machine.start(clock.now())
    sent = 1
    while step.deadline is not None:
        clock.set(step.deadline)
        step = machine.poll(clock.now())
        sent += len(step.send)
    assert sent == 1 + MAX_RETRIES and isinstance(machine.error, LinkTimeout)
