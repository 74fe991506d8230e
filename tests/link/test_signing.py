"""MAVLink 2 signing: keyless, wrong key, replay, far-future timestamps, restart.

The rules checked (MAVLink 2 signing specification): a frame counts only with the right signature; a stream is
(link id, system, component), and its timestamps (10 µs units since 2015-01-01) must grow; the first frame of
a stream the link has not seen — every stream, after a restart — is accepted only if it is at most one minute
behind the link's own signing clock. A frame without the key must change nothing at all: not the stream's
last timestamp (or one forged frame per link id with a timestamp near 2⁴⁸ silences the vehicle), not our clock.
"""

from __future__ import annotations

import asyncio
import socket
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import FakeClock, GroundLink, MavCodec
from link.codec import NEW_STREAM_WINDOW, signing_timestamp

pytestmark = pytest.mark.timeout(60)

KEY = bytes(range(32))
#: a Unix time in 2025: the wall clock of the codecs and links made here
WALL = 1_750_000_000.0
#: a timestamp near 2⁴⁸ (the field's end: 10 µs units, 48 bits), as a forger would pick
FAR_FUTURE = (1 << 48) - 2


def sender(key: bytes | None, *, sysid: int = 9, compid: int = 1, link_id: int = 0,
           timestamp: int | None = None) -> Any:
    """A pymavlink encoder that signs with ``key`` (None: unsigned) from ``timestamp`` (default: ``WALL``)."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = signing_timestamp(WALL) if timestamp is None else timestamp
    return mav


def frame(mav: Any, message: Any | None = None) -> bytes:
    message = message if message is not None else mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)
    data: bytes = message.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def position(lat_deg: float) -> Any:
    return mavlink.MAVLink_global_position_int_message(1000, int(lat_deg * 1e7), 85_000_000, 500_000, 20_000,
                                                       0, 0, 0, 0xFFFF)


def station(wall: float = WALL) -> MavCodec:
    return MavCodec(255, 190, sign_key=KEY, wall_time=lambda: wall)


def timestamp_of(data: bytes) -> int:
    """The signing timestamp of a signed packet (6 bytes, little-endian, before the 6-byte signature)."""
    return int.from_bytes(data[-12:-6], "little")


def keyless_far_future_frames(sysid: int, seed: int) -> list[bytes]:
    """One frame per link id claiming ``sysid``, timestamp near 2⁴⁸, signed with a key that is not ours."""
    rng = np.random.default_rng(seed)
    frames = []
    for link_id in range(256):
        mav = sender(rng.bytes(32), sysid=sysid, link_id=link_id, timestamp=FAR_FUTURE)
        frames.append(frame(mav) + frame(mav, position(10.0)))  # a heartbeat and a position per datagram
    return frames


def test_unsigned_frames_are_rejected_by_a_signed_codec() -> None:
    codec = station()
    assert codec.decode_datagram(frame(sender(None))) == []
    stats = codec.stats()
    assert stats.bad_signatures == 1 and stats.packets_in == 0


def test_frames_signed_with_another_key_are_rejected() -> None:
    codec = station()
    assert codec.decode_datagram(frame(sender(bytes(32)))) == []
    assert codec.stats().bad_signatures == 1
    assert len(codec.decode_datagram(frame(sender(KEY)))) == 1  # the same stream with our key: accepted


def test_a_replayed_frame_is_rejected_and_a_newer_one_of_its_stream_accepted() -> None:
    codec, mav = station(), sender(KEY)
    first = frame(mav)
    assert len(codec.decode_datagram(first)) == 1
    assert codec.decode_datagram(first) == []  # its timestamp is not newer than the stream's last
    assert codec.stats().bad_signatures == 1
    assert len(codec.decode_datagram(frame(mav))) == 1


def test_keyless_far_future_frames_leave_every_stream_and_our_clock_as_they_were() -> None:
    codec = station()
    genuine = {link_id: sender(KEY, link_id=link_id) for link_id in range(256)}
    for mav in genuine.values():  # every stream known before the attack
        assert len(codec.decode_datagram(frame(mav))) == 1
    clock_before = timestamp_of(codec.encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))
    for data in keyless_far_future_frames(9, seed=1):
        assert codec.decode_datagram(data) == []
    assert codec.stats().bad_signatures == 2 * 256
    for link_id, mav in genuine.items():  # the next genuine frame of each stream still counts
        assert len(codec.decode_datagram(frame(mav))) == 1, link_id
    # a new stream is judged against our own clock, which no forged frame moved
    assert len(codec.decode_datagram(frame(sender(KEY, compid=2)))) == 1
    clock_after = timestamp_of(codec.encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))
    assert clock_after - clock_before < 100_000  # < 1 s: it moved only by the frames signed with the key


def test_a_new_stream_is_accepted_up_to_one_minute_behind_our_clock_and_no_further() -> None:
    now = signing_timestamp(WALL)
    assert NEW_STREAM_WINDOW == 60 * 100_000
    codec = station()
    assert len(codec.decode_datagram(frame(sender(KEY, link_id=1, timestamp=now - NEW_STREAM_WINDOW + 100)))) == 1
    assert codec.decode_datagram(frame(sender(KEY, link_id=2, timestamp=now - NEW_STREAM_WINDOW - 100))) == []
    assert codec.stats().bad_signatures == 1


def test_a_correctly_signed_frame_from_the_future_moves_our_signing_clock() -> None:
    """The specification's rule: the clock we sign with follows the newest authentic timestamp (only a key
    holder can move it)."""
    codec = station()
    ahead = signing_timestamp(WALL + 3600)
    assert len(codec.decode_datagram(frame(sender(KEY, timestamp=ahead)))) == 1
    assert timestamp_of(codec.encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))) >= ahead


def test_a_restarted_codec_rejects_a_two_minute_old_frame_it_would_have_taken_then() -> None:
    old = frame(sender(KEY))  # signed at WALL
    assert len(station(WALL).decode_datagram(old)) == 1
    restarted = station(WALL + 120)
    assert restarted.decode_datagram(old) == []
    assert restarted.stats().bad_signatures == 1
    assert len(restarted.decode_datagram(frame(sender(KEY, timestamp=signing_timestamp(WALL + 120))))) == 1


async def test_256_keyless_far_future_frames_leave_a_signed_vehicle_connected_and_heard(
    udp_peer: Any, wait_until: Any
) -> None:
    clock = FakeClock(100.0)
    async with GroundLink("udpin:127.0.0.1:0", sign_key=KEY, clock=clock) as gl, \
            udp_peer(gl.local_port, 9, sign_key=KEY) as vehicle:
        port = gl.local_port
        assert port
        vehicle.heartbeat()
        await gl.wait_vehicle(9, 5)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger:
            for data in keyless_far_future_frames(9, seed=2):
                forger.sendto(data, ("127.0.0.1", port))
        await wait_until(lambda: gl.stats().bad_signatures == 2 * 256)
        assert gl.stats().packets_in == 1 and gl.telemetry(9).lat_deg is None
        for second in range(1, 9):  # longer than lost_after_s (5 s): the vehicle's own frames keep it connected
            clock.advance(1.0)
            vehicle.heartbeat()
            vehicle.send(position(47.0 + second * 1e-3))
            await wait_until(lambda: gl.stats().packets_in == 1 + 2 * second)  # noqa: B023 - awaited here
            telemetry = gl.telemetry(9)
            assert telemetry.connected and telemetry.last_heartbeat == clock.now()
            assert telemetry.lat_deg == pytest.approx(47.0 + second * 1e-3)
        assert gl.stats().bad_signatures == 2 * 256
        # what the station signs with is still its own clock, not the forger's 2⁴⁸
        await wait_until(lambda: bool(vehicle.of_type("HEARTBEAT")))
        ours = vehicle.of_type("HEARTBEAT")[-1]
        assert ours.get_signed() and timestamp_of(ours.get_msgbuf()) < signing_timestamp(2e9)


async def test_a_signed_frame_two_minutes_old_replayed_to_a_restarted_link_is_rejected(wait_until: Any) -> None:
    wall = [WALL]
    recorded = frame(sender(KEY))  # what a listener recorded at WALL
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as air:
        async with GroundLink("udpin:127.0.0.1:0", sign_key=KEY, wall_time=lambda: wall[0]) as first:
            air.sendto(recorded, ("127.0.0.1", first.local_port))
            await first.wait_vehicle(9, 5)  # genuine when it was sent
        wall[0] = WALL + 120  # the station restarts two minutes later
        async with GroundLink("udpin:127.0.0.1:0", sign_key=KEY, wall_time=lambda: wall[0]) as restarted:
            air.sendto(recorded, ("127.0.0.1", restarted.local_port))
            await wait_until(lambda: restarted.stats().bad_signatures == 1)
            assert restarted.vehicles() == {}
            air.sendto(frame(sender(KEY, timestamp=signing_timestamp(wall[0]))), ("127.0.0.1", restarted.local_port))
            await restarted.wait_vehicle(9, 5)  # the vehicle's current frames are taken
            await asyncio.sleep(0)
            assert restarted.stats().bad_signatures == 1
