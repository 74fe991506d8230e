"""Mission items: construction, conversion to and from messages, and semantic comparison of downloads."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import MissionItem, items_equivalent
from link.codec import MavCodec
from link.mission import item_from_message, item_to_message, packed_item


def test_waypoint_stores_degrees_as_int_e7() -> None:
    item = MissionItem.waypoint(0, 47.3977419, 8.5455938, 25.0, hold_s=3, current=1)
    assert (item.x, item.y, item.z, item.param1) == (473977419, 85455938, 25.0, 3.0)
    assert item.lat_deg == pytest.approx(47.3977419) and item.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


@given(
    lat=st.floats(-90, 90),
    lon=st.floats(-180, 180),
    alt=st.floats(-500, 10_000, width=32),
    hold=st.floats(0, 3600, width=32),
    seq=st.integers(0, 65535),
)
def test_an_item_survives_the_wire_unchanged(lat: float, lon: float, alt: float, hold: float, seq: int) -> None:
    item = MissionItem.waypoint(seq, lat, lon, alt, hold_s=hold)
    mav = mavlink.MAVLink(None, 1, 1)
    decoded = mavlink.MAVLink(None).parse_buffer(item_to_message(item, 1, 1).pack(mav))[0]
    assert item_from_message(decoded) == item


def test_ardupilot_style_download_is_equivalent_to_the_upload() -> None:
    sent = MissionItem.waypoint(3, 47.3977419, 8.5455938, 25.0, hold_s=2.5)
    back = replace(sent, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, current=1)  # 6 → 3, current moved
    assert items_equivalent(sent, back)
    rtl = MissionItem(4, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, x=5, y=6)
    assert items_equivalent(rtl, replace(rtl, frame=0, x=0, y=0, z=0.0))


def test_a_float32_legacy_coordinate_is_equivalent_but_a_real_difference_is_not() -> None:
    sent = MissionItem.waypoint(1, 47.3977419, 8.5455938, 25.0)
    f32 = mavlink.MAVLink_mission_item_message(
        255,
        190,
        1,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_CMD_NAV_WAYPOINT,
        0,
        1,
        0,
        0,
        0,
        0,
        47.3977419,
        8.5455938,
        25,
        0,
    )
    mav = mavlink.MAVLink(None, 1, 1)
    back = item_from_message(mavlink.MAVLink(None).parse_buffer(f32.pack(mav))[0])
    assert back.x != sent.x and items_equivalent(sent, back)
    assert not items_equivalent(sent, replace(sent, x=sent.x + 1000))  # 1e-4° ≈ 11 m
    assert not items_equivalent(sent, replace(sent, z=26.0))
    assert not items_equivalent(sent, replace(sent, command=mavlink.MAV_CMD_NAV_LOITER_TIME))
    assert not items_equivalent(sent, replace(sent, frame=mavlink.MAV_FRAME_GLOBAL))  # AMSL is not relative
    assert not items_equivalent(sent, replace(sent, seq=2))


def test_nan_params_compare_equal_to_nan_only() -> None:
    sent = replace(MissionItem.waypoint(0, 1.0, 2.0, 3.0), param4=math.nan)
    assert items_equivalent(sent, sent)
    assert not items_equivalent(sent, replace(sent, param4=0.0))


@given(
    lat=st.floats(-90, 90),
    lon=st.floats(-180, 180),
    alt=st.floats(-500, 10_000, width=32),
    param=st.floats(allow_nan=True, allow_infinity=False, width=32),
    seq=st.integers(0, 65535),
    mission_type=st.integers(0, 2),
    signed=st.booleans(),
)
def test_a_packed_item_is_on_the_wire_what_its_message_is_and_reads_as_it(
    lat: float, lon: float, alt: float, param: float, seq: int, mission_type: int, signed: bool
) -> None:
    item = replace(MissionItem.waypoint(seq, lat, lon, alt), param3=param, mission_type=mission_type)
    key = bytes(range(32)) if signed else None
    ours, theirs = (MavCodec(255, 190, sign_key=key, wall_time=lambda: 1.6e9) for _ in range(2))
    packed, message = packed_item(item, 7, 1), item_to_message(item, 7, 1)
    assert ours.encode(packed) == theirs.encode(message)
    assert packed.get_type() == "MISSION_ITEM_INT" and packed.target_system == 7 and packed.seq == seq
    assert item_from_message(packed) == item or math.isnan(param)
