"""The codec: robust decoding with counters, signing, extension fields, mode names."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link.codec import MavCodec, extension_u32, mode_command_params, mode_name


def _heartbeat(autopilot: int = 3, base_mode: int = 1, custom_mode: int = 3) -> object:
    return mavlink.MAVLink_heartbeat_message(2, autopilot, base_mode, custom_mode, 4, 3)


def test_decode_keeps_valid_packets_and_counts_everything_else() -> None:
    vehicle, station = MavCodec(1, 1), MavCodec(255, 190)
    packet = vehicle.encode(_heartbeat())
    corrupt = bytearray(packet)
    corrupt[-2] ^= 0x55
    datagram = b"\x00junk" + packet + bytes(corrupt) + packet[:7]
    messages = station.decode_datagram(datagram)
    assert [m.get_type() for m in messages] == ["HEARTBEAT"]
    stats = station.stats()
    assert stats.packets_in == 1 and stats.bad_packets == 3  # junk, bad CRC, truncated tail
    assert stats.bad_bytes == 5 + len(packet) + 7
    assert station.decode_datagram(packet)[0].get_srcSystem() == 1  # a truncated tail does not leak over


def test_random_bytes_never_raise() -> None:
    station = MavCodec()
    rng = np.random.default_rng(3)
    for _ in range(2000):
        data = bytes(rng.integers(0, 256, int(rng.integers(0, 400)), dtype=np.uint8))
        if rng.random() < 0.3:
            data = b"\xfd" + data
        station.decode_datagram(data)
        station.decode_stream(data)
    assert station.stats().bad_bytes > 0


def test_stream_decoding_reassembles_packets_split_anywhere() -> None:
    vehicle, station = MavCodec(3, 1), MavCodec()
    data = b"".join(vehicle.encode(_heartbeat()) for _ in range(5))
    got = []
    for i in range(0, len(data), 3):
        got += station.decode_stream(data[i : i + 3])
    assert len(got) == 5 and {m.get_srcSystem() for m in got} == {3}


def test_signing_rejects_unsigned_wrong_key_and_replays() -> None:
    key = bytes(range(32))
    vehicle, other, plain = MavCodec(1, 1, sign_key=key), MavCodec(2, 1, sign_key=bytes(32)), MavCodec(3, 1)
    station = MavCodec(sign_key=key)
    first = vehicle.encode(_heartbeat())
    assert len(station.decode_datagram(first)) == 1
    assert station.decode_datagram(other.encode(_heartbeat())) == []
    assert station.decode_datagram(plain.encode(_heartbeat())) == []
    assert station.decode_datagram(first) == []  # replayed timestamp
    assert len(station.decode_datagram(vehicle.encode(_heartbeat()))) == 1
    assert station.stats().bad_signatures == 3


def test_extension_fields_beyond_the_dialect_read_as_zero_when_absent() -> None:
    vehicle, station = MavCodec(1, 1), MavCodec()
    ack = station.decode_datagram(vehicle.encode(mavlink.MAVLink_mission_ack_message(255, 190, 0, 0)))[0]
    assert extension_u32(ack, 4) == 0


def test_mode_names_and_mode_commands_round_trip() -> None:
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert mode_name(_heartbeat(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, custom, 4)) == "GUIDED"
    assert mode_name(_heartbeat(mavlink.MAV_AUTOPILOT_PX4, custom, (4 << 16) | (4 << 24))) == "MISSION"
    assert mode_name(_heartbeat(mavlink.MAV_AUTOPILOT_PX4, custom, (4 << 16) | (1 << 24))) == "READY"
    assert mode_command_params(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 2, "auto") == (custom, 3.0, 0.0)
    params = mode_command_params(mavlink.MAV_AUTOPILOT_PX4, 2, "MISSION")
    assert params is not None and params[1:] == (4.0, 4.0)
    assert mode_command_params(mavlink.MAV_AUTOPILOT_PX4, 2, "WARP") is None
