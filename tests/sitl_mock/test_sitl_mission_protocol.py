"""The vehicle side of the mission protocol as a pure state machine, driven with a fake clock."""

from __future__ import annotations

from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.mavext import extension_u32
from sitl_mock.mission_items import MissionItem
from sitl_mock.mission_protocol import RETRIES, MissionServer, mission_id

GCS = (255, 190)
OTHER_GCS = (254, 190)
M = mavlink


def wire(message: Any, src: tuple[int, int] = GCS) -> Any:
    """``message`` as it arrives: packed by a ground station's codec and parsed again."""
    codec = M.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    (parsed,) = M.MAVLink(None).parse_buffer(message.pack(codec))
    return parsed


def reparse(message: Any) -> Any:
    """An outgoing message of the vehicle, as the ground station decodes it."""
    codec = M.MAVLink(None, srcSystem=1, srcComponent=1)
    (parsed,) = M.MAVLink(None).parse_buffer(message.pack(codec))
    return parsed


def item_int(seq: int, frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command: int = M.MAV_CMD_NAV_WAYPOINT,
             mission_type: int = 0) -> Any:
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, command, 0, 1, 0.0, 2.0, 0.0, 0.0,
                                              473977420 + seq, 85455940, 20.0 + seq, mission_type)


def upload(server: MissionServer, n: int, now: float = 0.0, src: tuple[int, int] = GCS) -> list[Any]:
    """A whole upload of ``n`` waypoints; the vehicle's last answer."""
    out = server.handle(wire(M.MAVLink_mission_count_message(1, 1, n, 0), src), now)
    for seq in range(n):
        assert out[-1].get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST")
        assert out[-1].seq == seq
        out = server.handle(wire(item_int(seq), src), now)
    return out


def test_upload_requests_each_item_and_acks_with_the_mission_id() -> None:
    server = MissionServer(1)
    (ack,) = upload(server, 5)
    assert ack.get_type() == "MISSION_ACK" and ack.type == M.MAV_MISSION_ACCEPTED
    assert (ack.target_system, ack.target_component) == GCS
    assert len(server.stores[0]) == 5
    assert server.ids[0] == mission_id(server.stores[0]) != 0
    assert extension_u32(reparse(ack), 0) == server.ids[0]
    assert server.take_changes() == [0]


def test_download_returns_what_was_uploaded_with_count_and_opaque_id() -> None:
    server = MissionServer(1)
    upload(server, 4)
    (count,) = server.handle(wire(M.MAVLink_mission_request_list_message(1, 1, 0)), 1.0)
    assert count.count == 4 and extension_u32(reparse(count), 0) == server.ids[0]
    for seq in (2, 0, 3, 1):  # random access
        (item,) = server.handle(wire(M.MAVLink_mission_request_int_message(1, 1, seq, 0)), 1.0)
        assert item.get_type() == "MISSION_ITEM_INT" and item.seq == seq
        assert (item.x, item.z, item.frame) == (473977420 + seq, 20.0 + seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    assert server.busy
    assert server.handle(wire(M.MAVLink_mission_ack_message(1, 1, 0, 0)), 1.0) == []
    assert not server.busy


def test_legacy_mission_item_is_accepted_and_converted() -> None:
    server = MissionServer(1)
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 1, 0)), 0.0)
    legacy = M.MAVLink_mission_item_message(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                            0, 0, 0, 0, 47.397742, 8.545594, 15.0, 0)
    (ack,) = server.handle(wire(legacy), 0.0)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    stored = server.stores[0][0]
    # a float32 degree near 47° resolves 3.8e-6° (38 in degE7): the legacy message's own precision
    assert abs(stored.x - 473977420) <= 38 and abs(stored.y - 85455940) <= 38
    (item,) = server.handle(wire(M.MAVLink_mission_request_message(1, 1, 0, 0)), 0.0)
    assert item.get_type() == "MISSION_ITEM" and item.x == pytest.approx(47.397742, abs=4e-6)


def test_upload_rerequests_after_silence_then_gives_up_and_keeps_the_old_mission() -> None:
    server = MissionServer(1)
    upload(server, 2)
    old = server.stores[0]
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 3, 0)), 10.0)
    server.handle(wire(item_int(0)), 10.0)
    now, rerequests = 10.0, 0
    while server.deadline() is not None:
        deadline = server.deadline()
        assert deadline is not None and deadline > now
        now = deadline
        for message in server.poll(now):
            if message.get_type() == "MISSION_REQUEST_INT":
                assert message.seq == 1
                rerequests += 1
            else:
                assert message.get_type() == "MISSION_ACK"
                assert message.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert rerequests == RETRIES
    assert server.stores[0] == old


def test_upload_rerequest_comes_after_about_0_2_s_of_silence() -> None:
    server = MissionServer(1)
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 3, 0)), 0.0)
    assert server.poll(0.19) == []
    (again,) = server.poll(0.2)
    assert again.get_type() == "MISSION_REQUEST_INT" and again.seq == 0


def test_final_ack_is_repeated_when_the_last_item_arrives_again() -> None:
    server = MissionServer(1)
    (first,) = upload(server, 3)
    assert first.type == M.MAV_MISSION_ACCEPTED
    (again,) = server.handle(wire(item_int(2)), 0.5)
    assert again.get_type() == "MISSION_ACK" and again.type == M.MAV_MISSION_ACCEPTED
    assert len(server.stores[0]) == 3


def test_final_ack_is_repeated_twice_unasked_until_the_ground_station_moves_on() -> None:
    server = MissionServer(1)
    upload(server, 3)
    repeats = []
    now = 0.0
    while (deadline := server.deadline()) is not None:
        now = deadline
        repeats += server.poll(now)
    assert [(m.get_type(), m.type) for m in repeats] == [("MISSION_ACK", M.MAV_MISSION_ACCEPTED)] * 2
    upload(server, 3, now=10.0)
    server.handle(wire(M.MAVLink_mission_request_list_message(1, 1, 0)), 10.1)  # the next transfer: no repeats
    assert all(m.get_type() != "MISSION_ACK" for m in server.poll(10.5))


@pytest.mark.parametrize(("frame", "command", "result"), [
    (M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, M.MAV_MISSION_UNSUPPORTED_FRAME),
    (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_WINCH, M.MAV_MISSION_UNSUPPORTED),
])
def test_unsupported_item_is_refused_and_the_old_mission_stays(frame: int, command: int, result: int) -> None:
    server = MissionServer(1)
    upload(server, 2)
    old = server.stores[0]
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 2, 0)), 1.0)
    server.handle(wire(item_int(0)), 1.0)
    (ack,) = server.handle(wire(item_int(1, frame, command)), 1.0)
    assert ack.type == result
    assert server.stores[0] == old and not server.busy


def test_count_above_capacity_is_refused_with_no_space() -> None:
    server = MissionServer(1, capacity={0: 10, 1: 5, 2: 5})
    (ack,) = server.handle(wire(M.MAVLink_mission_count_message(1, 1, 11, 0)), 0.0)
    assert ack.type == M.MAV_MISSION_NO_SPACE


def test_second_transfer_from_another_ground_station_is_denied_and_the_first_goes_on() -> None:
    server = MissionServer(1)
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 2, 0)), 0.0)
    (denied,) = server.handle(wire(M.MAVLink_mission_count_message(1, 1, 5, 0), OTHER_GCS), 0.0)
    assert denied.type == M.MAV_MISSION_DENIED and denied.target_system == OTHER_GCS[0]
    server.handle(wire(item_int(0)), 0.0)
    (ack,) = server.handle(wire(item_int(1)), 0.0)
    assert ack.type == M.MAV_MISSION_ACCEPTED and len(server.stores[0]) == 2


def test_item_from_the_future_aborts_with_invalid_sequence_px4() -> None:
    server = MissionServer(1)
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 3, 0)), 0.0)
    (ack,) = server.handle(wire(item_int(2)), 0.0)
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE and not server.busy


def test_duplicate_item_rerequests_the_expected_one() -> None:
    server = MissionServer(1)
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 3, 0)), 0.0)
    server.handle(wire(item_int(0)), 0.0)
    (request,) = server.handle(wire(item_int(0)), 0.0)
    assert request.get_type() == "MISSION_REQUEST_INT" and request.seq == 1


def test_clear_all_types_and_fence_and_rally_are_separate_stores() -> None:
    server = MissionServer(1)
    upload(server, 2)
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 1, M.MAV_MISSION_TYPE_RALLY)), 0.0)
    (ack,) = server.handle(wire(item_int(0, command=M.MAV_CMD_NAV_RALLY_POINT, mission_type=2)), 0.0)
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == 2
    assert len(server.stores[0]) == 2 and len(server.stores[2]) == 1
    (ack,) = server.handle(wire(M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_ALL)), 0.0)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert server.stores == {0: (), 1: (), 2: ()}


def test_rally_item_in_a_mission_is_unsupported() -> None:
    server = MissionServer(1)
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 1, 0)), 0.0)
    (ack,) = server.handle(wire(item_int(0, command=M.MAV_CMD_NAV_RALLY_POINT)), 0.0)
    assert ack.type == M.MAV_MISSION_UNSUPPORTED


def test_request_of_a_missing_item_is_invalid_sequence() -> None:
    server = MissionServer(1)
    upload(server, 2)
    (ack,) = server.handle(wire(M.MAVLink_mission_request_int_message(1, 1, 7, 0)), 0.0)
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE


# ---------------------------------------------------------------------------------------------- ArduPilot


def home() -> MissionItem:
    return MissionItem(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 473000000, 85000000, 488.0)


def test_ardupilot_refuses_uploads_until_ready_with_no_space() -> None:
    server = MissionServer(1, ardupilot=True, home_item=home, ready_at=3.0)
    (ack,) = server.handle(wire(M.MAVLink_mission_count_message(1, 1, 2, 0)), 1.0)
    assert ack.type == M.MAV_MISSION_NO_SPACE
    (request,) = server.handle(wire(M.MAVLink_mission_count_message(1, 1, 2, 0)), 3.5)
    assert request.get_type() == "MISSION_REQUEST"  # legacy, as ArduCopter does


def test_ardupilot_download_gives_home_at_0_and_non_int_frames() -> None:
    server = MissionServer(1, ardupilot=True, home_item=home)
    upload(server, 3)
    server.handle(wire(M.MAVLink_mission_request_list_message(1, 1, 0)), 0.0)
    (zero,) = server.handle(wire(M.MAVLink_mission_request_int_message(1, 1, 0, 0)), 0.0)
    assert (zero.x, zero.y, zero.z, zero.frame) == (473000000, 85000000, 488.0, M.MAV_FRAME_GLOBAL)
    (one,) = server.handle(wire(M.MAVLink_mission_request_int_message(1, 1, 1, 0)), 0.0)
    assert one.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT and one.x == 473977421


def test_ardupilot_sends_invalid_sequence_mid_transfer_and_carries_on() -> None:
    server = MissionServer(1, ardupilot=True, home_item=home)
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 3, 0)), 0.0)
    server.handle(wire(item_int(0)), 0.0)
    ack, request = server.handle(wire(item_int(0)), 0.0)
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE and request.seq == 1
    server.handle(wire(item_int(1)), 0.0)
    (done,) = server.handle(wire(item_int(2)), 0.0)
    assert done.type == M.MAV_MISSION_ACCEPTED


def test_ardupilot_answers_an_item_after_its_final_ack_with_an_error_and_never_repeats_the_ack() -> None:
    server = MissionServer(1, ardupilot=True, home_item=home)
    server.handle(wire(M.MAVLink_mission_count_message(1, 1, 1, 0)), 0.0)
    (done,) = server.handle(wire(item_int(0)), 0.0)
    assert done.type == M.MAV_MISSION_ACCEPTED and server.deadline() is None
    (again,) = server.handle(wire(item_int(0)), 0.3)  # the ground station lost the ACK and re-sends
    assert again.type == M.MAV_MISSION_ERROR and len(server.stores[0]) == 1


# ---------------------------------------------------------------------------------------------- robustness

MESSAGES = st.sampled_from([
    lambda s, n, t: M.MAVLink_mission_count_message(1, 1, n, t),
    lambda s, n, t: item_int(s, mission_type=t),
    lambda s, n, t: M.MAVLink_mission_request_list_message(1, 1, t),
    lambda s, n, t: M.MAVLink_mission_request_int_message(1, 1, s, t),
    lambda s, n, t: M.MAVLink_mission_request_message(1, 1, s, t),
    lambda s, n, t: M.MAVLink_mission_ack_message(1, 1, n % 16, t),
    lambda s, n, t: M.MAVLink_mission_clear_all_message(1, 1, t),
])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(MESSAGES, st.integers(0, 6), st.integers(0, 8), st.sampled_from([0, 1, 2, 7, 255]),
                          st.booleans(), st.floats(0, 1)), max_size=40),
       st.booleans())
def test_does_not_crash_on_random_message_sequences(steps: list[Any], ardupilot: bool) -> None:
    server = MissionServer(1, ardupilot=ardupilot, home_item=home)
    now = 0.0
    for make, seq, count, mission_type, other, dt in steps:
        now += dt
        server.handle(wire(make(seq, count, mission_type), OTHER_GCS if other else GCS), now)
        server.poll(now)
        assert all(len(items) <= 1000 for items in server.stores.values())
        for items in server.stores.values():
            assert [item.seq for item in items] == list(range(len(items)))
