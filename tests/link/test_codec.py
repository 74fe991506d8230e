"""The codec: robust decoding with counters, signing, extension fields, mode names."""

from __future__ import annotations

import hashlib
import math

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


# ---------------------------------------------------------------- the frame decoder is pymavlink's parser, faster


def _frame(msg_id: int, payload: bytes, *, seq: int = 7, sysid: int = 3, compid: int = 1, v1: bool = False,
           key: bytes | None = None, link_id: int = 2, timestamp: int = 1 << 44) -> bytes:
    """A well-formed packet of any payload: MAVLink 1 or 2, signed with ``key`` when given."""
    extra = bytes((mavlink.mavlink_map[msg_id].crc_extra,))
    if v1:
        head = bytes((0xFE, len(payload), seq, sysid, compid, msg_id))
    else:
        flags = 1 if key is not None else 0
        head = bytes((0xFD, len(payload), flags, 0, seq, sysid, compid)) + msg_id.to_bytes(3, "little")
    body = head + payload
    body += mavlink.x25crc(body[1:] + extra).crc.to_bytes(2, "little")
    if key is not None:
        body += bytes((link_id,)) + timestamp.to_bytes(6, "little")
        body += hashlib.sha256(key + body).digest()[:6]
    return body


def _canon(value: object) -> object:
    """A value comparable with ==: NaN as a string, lists and tuples element-wise, a header by its fields."""
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    if isinstance(value, list | tuple):
        return [_canon(v) for v in value]
    if isinstance(value, mavlink.MAVLink_header):
        return vars(value)
    return value


def _state(message: object) -> dict[str, object]:
    return {name: _canon(v) for name, v in vars(message).items()}


def _pymavlink(data: bytes, key: bytes | None = None) -> tuple[list[object], tuple[int, int, int, int]]:
    """pymavlink's robust parser on one datagram: its valid messages and (bad packets, bad bytes, unknown,
    bytes in) counted as the codec counts them."""
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
    good, bad, bad_bytes, unknown = [], 0, 0, 0
    for message in mav.parse_buffer(data) or []:
        if isinstance(message, mavlink.MAVLink_bad_data):
            bad, bad_bytes = bad + 1, bad_bytes + len(message.data)
        elif isinstance(message, mavlink.MAVLink_unknown):
            unknown, bad_bytes = unknown + 1, bad_bytes + len(message.data)
        else:
            good.append(message)
    leftover = len(mav.buf) - mav.buf_index
    counts = (bad + bool(leftover), bad_bytes + leftover, unknown, sum(len(m.get_msgbuf()) for m in good))
    return good, counts


def test_every_message_of_the_dialect_decodes_to_what_pymavlink_makes() -> None:
    """Random payloads of every length (trimmed, full, too long) of every message id, MAVLink 1 and 2, signed
    and not: the same class, fields, header, buffer, payload, CRC and signed flag as pymavlink's parser."""
    rng = np.random.default_rng(11)
    key = bytes(range(32))
    for msg_id, cls in sorted(mavlink.mavlink_map.items()):
        size = cls.unpacker.size
        for length in sorted({0, 1, size // 2, size - 1, size, min(size + 3, 255), int(rng.integers(0, 256))}):
            for v1, signed in ((False, False), (False, True), (True, False)):
                if v1 and (msg_id > 255 or length > 255):
                    continue
                data = _frame(msg_id, rng.bytes(length), v1=v1, key=key if signed else None)
                for codec_key in (None, key) if signed else (None,):
                    ours = MavCodec(sign_key=codec_key, wall_time=lambda: 1.5e9).decode_datagram(data)
                    theirs, _ = _pymavlink(data, codec_key)
                    assert [_state(m) for m in ours] == [_state(m) for m in theirs], (cls.msgname, length, v1)


def test_what_the_decoder_drops_is_counted_as_pymavlink_would() -> None:
    """Seeded datagrams of genuine packets, junk, flipped bits, unknown ids, odd flags and cut tails: the same
    messages as pymavlink's parser, and the same bad packets, bad bytes, unknown packets and bytes in."""
    rng = np.random.default_rng(5)
    vehicle = MavCodec(4, 1)
    genuine = [vehicle.encode(m) for m in (_heartbeat(), mavlink.MAVLink_statustext_message(4, b"low battery"),
                                           mavlink.MAVLink_battery_status_message(0, 0, 0, 20, [3800] * 10, 5, 6,
                                                                                  7, 55))]
    unknown = bytes((0xFD, 3, 0, 0, 1, 4, 1)) + (60_000).to_bytes(3, "little") + b"abc\x00\x00"
    odd_flags = bytearray(genuine[0])
    odd_flags[2] = 4
    pieces = [*genuine, unknown, bytes(odd_flags), b"\xfe", b"\xfd\x05", b"\x00\x01junk"]
    for _ in range(3000):
        parts = [pieces[int(i)] for i in rng.integers(0, len(pieces), int(rng.integers(1, 6)))]
        data = bytearray(b"".join(parts))
        if data and rng.random() < 0.5:
            data[int(rng.integers(0, len(data)))] ^= 1 << int(rng.integers(0, 8))
        if data and rng.random() < 0.3:
            data = data[: int(rng.integers(0, len(data)))]
        codec = MavCodec()
        ours = codec.decode_datagram(bytes(data))
        theirs, counts = _pymavlink(bytes(data))
        stats = codec.stats()
        assert [_state(m) for m in ours] == [_state(m) for m in theirs], bytes(data)
        assert (stats.bad_packets, stats.bad_bytes, stats.unknown_packets, stats.bytes_in) == counts, bytes(data)
        assert stats.bytes_in + stats.bad_bytes == len(data)


def test_what_the_codec_frames_itself_is_byte_for_byte_what_pymavlink_packs() -> None:
    """Every message class the codec frames without pymavlink's ``pack`` (scalar fields only), with random field
    values, from a few identities, signed and not: the same bytes as pymavlink's ``pack``, the message left as
    it was; the sequence numbers and the signing clock go on alike."""
    from link.codec import _ENCODERS

    rng = np.random.default_rng(17)
    key = bytes(range(1, 33))
    reader = MavCodec()
    framed = set(_ENCODERS)
    assert {mavlink.MAVLink_mission_item_int_message, mavlink.MAVLink_mission_count_message,
            mavlink.MAVLink_heartbeat_message, mavlink.MAVLink_command_long_message} <= framed
    assert mavlink.MAVLink_statustext_message not in framed and mavlink.MAVLink_battery_status_message not in framed
    for sysid, compid, sign_key in ((255, 190, None), (250, 0, key), (1, 1, key)):
        ours = MavCodec(sysid, compid, sign_key=sign_key, link_id=3, wall_time=lambda: 1.7e9)
        theirs = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        if sign_key is not None:
            theirs.signing.secret_key, theirs.signing.sign_outgoing = sign_key, True
            theirs.signing.link_id, theirs.signing.timestamp = 3, ours._mav.signing.timestamp
        for msg_id, cls in sorted(mavlink.mavlink_map.items()):
            if cls not in framed:
                continue
            for length in (0, cls.unpacker.size // 2, cls.unpacker.size):
                message = reader.decode_datagram(_frame(msg_id, rng.bytes(length)))[0]
                before = _state(message)
                data = ours.encode(message)
                assert _state(message) == before, cls.msgname
                assert data == message.pack(theirs), (cls.msgname, length, sysid)
                theirs.seq = (theirs.seq + 1) % 256
