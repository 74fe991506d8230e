"""The MAVLink 2 codec: pymavlink's generated ``ardupilotmega`` dialect (which includes ``common``).

This is the only module of the station that imports pymavlink's dialect; everything else in ``link`` takes the
dialect from here as ``link.codec.mavlink``. Parsing is robust: bytes that do not form a valid packet (bad
prefix, bad CRC, bad length, wrong or missing signature, truncated) are counted and dropped, never raised.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link.errors import InvalidSetting

__all__ = ["CodecStats", "MavCodec", "Message", "mavlink", "signing_timestamp"]

#: A decoded MAVLink message (an instance of one of the dialect's generated ``MAVLink_*_message`` classes).
Message = Any

#: Seconds from the Unix epoch to the MAVLink signing epoch (2015-01-01 00:00:00 UTC).
SIGNING_EPOCH_S = 1420070400

_BAD_DATA = mavlink.MAVLink_bad_data
_UNKNOWN = mavlink.MAVLink_unknown

#: how far behind our signing clock the first timestamp of a stream may be, in 10 µs units: one minute, the
#: MAVLink 2 signing specification's rule for a stream not seen before (e.g. by a link that just restarted)
NEW_STREAM_WINDOW = 60 * 100_000
_SIGN_TIMESTAMP = struct.Struct("<IH")


def signing_timestamp(unix_time_s: float) -> int:
    """The MAVLink 2 signing timestamp (units of 10 µs since 2015-01-01) of a Unix time in seconds."""
    return int((unix_time_s - SIGNING_EPOCH_S) * 100_000)


class _SignatureFirst(mavlink.MAVLink):  # type: ignore[misc]  # pymavlink ships no type information
    """pymavlink's parser with the signing check in the order the specification gives: signature, then time.

    pymavlink 2.4.50's ``check_signature`` stores a stream's timestamp *before* it compares the signature, so
    one frame with any signature and a timestamp near 2⁴⁸ makes every later genuine frame of that
    (link id, system, component) stream look like a replay. Here a frame changes no state unless its
    signature is right: only then does its timestamp become the stream's and move our signing clock.
    """

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        signing = self.signing
        key: bytes = signing.secret_key
        # the signature block: link id (1 byte), timestamp (6 bytes, little-endian), signature (6 bytes)
        low, high = _SIGN_TIMESTAMP.unpack_from(msgbuf, len(msgbuf) - 12)
        timestamp: int = low | (high << 32)
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = signing.stream_timestamps.get(stream)
        if last is not None:
            if timestamp <= last:  # a replay, or older than what this stream already sent
                return False
        elif timestamp + NEW_STREAM_WINDOW < signing.timestamp:  # a new stream more than a minute behind us
            return False
        # signature = the first 48 bits of sha256(secret key + the packet up to and with the timestamp)
        if not hmac.compare_digest(hashlib.sha256(key + msgbuf[:-6]).digest()[:6], msgbuf[-6:]):
            return False
        signing.stream_timestamps[stream] = timestamp
        if timestamp > signing.timestamp:  # the clock we sign with follows the newest authentic frame
            signing.timestamp = timestamp
        return True


@dataclass(frozen=True)
class CodecStats:
    """Counters of one codec since it was made.

    ``packets_in``: valid packets decoded; ``packets_out``: packets encoded; ``bad_packets``: framed packets that
    failed (CRC, length, flags, signature); ``bad_bytes``: bytes dropped in all (bad packets, junk between
    packets, truncated tails, packets of unknown ids); ``bad_signatures``: packets rejected for their signature
    (unsigned, wrong key, replayed or stale timestamp) — included in ``bad_packets``; ``unknown_packets``:
    framing of a message id this dialect does not know (dropped: without the id's CRC extra nothing of it can
    be checked); ``bytes_in``: bytes of the valid packets. Every byte given to the decoder is in ``bytes_in``
    or in ``bad_bytes``, once a datagram ends (a stream's partial packet waits for the rest).
    """

    packets_in: int
    packets_out: int
    bad_packets: int
    bad_bytes: int
    bad_signatures: int
    unknown_packets: int
    bytes_in: int


class MavCodec:
    """Encode and decode MAVLink 2 for one local identity (``system_id``, ``component_id``).

    ``sign_key`` (32 bytes), when given, signs every outgoing packet and rejects incoming packets that are
    unsigned, signed with another key, or carry a timestamp not newer than the last one seen from that stream
    (a replay), or — the first of a stream — more than a minute (``NEW_STREAM_WINDOW``) behind our signing
    clock. The signature is checked before the timestamp is taken: a frame without the key changes nothing.
    ``wall_time`` (Unix seconds) seeds the signing timestamp.
    """

    def __init__(
        self,
        system_id: int = 255,
        component_id: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
        *,
        sign_key: bytes | None = None,
        link_id: int = 0,
        wall_time: Callable[[], float] = time.time,
    ) -> None:
        if not 1 <= system_id <= 255:
            raise InvalidSetting("system_id", "1..255", system_id)
        if not 0 <= component_id <= 255:
            raise InvalidSetting("component_id", "0..255", component_id)
        self._mav = _SignatureFirst(None, srcSystem=system_id, srcComponent=component_id)
        self._mav.robust_parsing = True
        self._wall_time = wall_time
        self.system_id = system_id
        self.component_id = component_id
        self._packets_in = 0
        self._packets_out = 0
        self._bad_packets = 0
        self._bad_bytes = 0
        self._bad_signatures = 0
        self._unknown = 0
        self._bytes_in = 0
        if sign_key is not None:
            if len(sign_key) != 32:
                raise InvalidSetting("sign_key length", "32 bytes (a MAVLink 2 signing key)", len(sign_key))
            signing = self._mav.signing
            signing.secret_key = bytes(sign_key)
            signing.sign_outgoing = True
            signing.link_id = link_id
            signing.timestamp = signing_timestamp(wall_time())

    @property
    def signing(self) -> bool:
        """Whether this codec signs and checks signatures."""
        return self._mav.signing.secret_key is not None

    def stats(self) -> CodecStats:
        return CodecStats(
            self._packets_in,
            self._packets_out,
            self._bad_packets,
            self._bad_bytes,
            self._bad_signatures,
            self._unknown,
            self._bytes_in,
        )

    def tick_signing_clock(self) -> None:
        """Move the signing timestamp up to the wall clock (it never goes back); call it now and then."""
        if self._mav.signing.secret_key is not None:
            self._mav.signing.timestamp = max(self._mav.signing.timestamp, signing_timestamp(self._wall_time()))

    def encode(self, message: Message) -> bytes:
        """The wire bytes of ``message`` from our identity (next sequence number, signed if signing)."""
        mav = self._mav
        data: bytes = message.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        self._packets_out += 1
        return data

    def decode_datagram(self, data: bytes) -> list[Message]:
        """Decode one datagram (whole packets only): valid messages in order; anything else counted, dropped.

        A packet cut off at the end of the datagram is dropped with it (datagrams never continue each other).
        """
        messages = self._parse(data)
        mav = self._mav
        leftover = len(mav.buf) - mav.buf_index
        if leftover:
            self._bad_bytes += leftover
            self._bad_packets += 1
            self.reset_stream()
        return messages

    def decode_stream(self, data: bytes) -> list[Message]:
        """Decode the next chunk of a byte stream (TCP, serial); a packet may span chunks."""
        return self._parse(data)

    def reset_stream(self) -> None:
        """Forget any partial packet buffered by ``decode_stream``."""
        mav = self._mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2

    def _parse(self, data: bytes) -> list[Message]:
        try:
            parsed = self._mav.parse_buffer(data)
        except Exception:  # pymavlink raises a few things besides MAVError on hostile input
            self._bad_bytes += len(data)
            self._bad_packets += 1
            self.reset_stream()
            return []
        if not parsed:
            return []
        good: list[Message] = []
        size = 0
        for message in parsed:
            kind = type(message)
            if kind is _BAD_DATA:
                self._bad_packets += 1
                self._bad_bytes += len(message.data)
                if message.reason == "Invalid signature":
                    self._bad_signatures += 1
            elif kind is _UNKNOWN:
                self._unknown += 1
                self._bad_bytes += len(message.data)
            else:
                good.append(message)
                size += len(message.get_msgbuf())
        self._packets_in += len(good)
        self._bytes_in += size
        return good


_EXTENSION_U32 = struct.Struct("<I")
_HEADER_LEN = mavlink.HEADER_LEN_V2


def extension_u32(message: Message, offset: int) -> int:
    """An unsigned 32-bit field at byte ``offset`` of the payload that this dialect does not define (0 if absent).

    pymavlink 2.4.50 lacks the newer ``opaque_id`` / ``mission_id`` extensions; MAVLink 2 trims trailing zero
    bytes, so a short payload reads as zeros, as the specification says.
    """
    buf = message.get_msgbuf()
    if len(buf) < _HEADER_LEN or buf[0] != mavlink.PROTOCOL_MARKER_V2:
        return 0
    payload_len = buf[1]
    payload = bytes(buf[_HEADER_LEN : _HEADER_LEN + payload_len]) + bytes(offset + 4)
    value: int = _EXTENSION_U32.unpack_from(payload, offset)[0]
    return value


def mode_name(heartbeat: Message) -> str:
    """The flight-mode name of a HEARTBEAT as ground stations show it (ArduPilot ``"AUTO"``, PX4 ``"MISSION"``,
    ``"Mode(…)"`` when unknown), from pymavlink's mode tables."""
    from pymavlink import mavutil

    name: str = mavutil.mode_string_v10(heartbeat)
    if name == "UNKNOWN" and heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4:  # modes pymavlink does not name
        main, sub = (heartbeat.custom_mode >> 16) & 0xFF, (heartbeat.custom_mode >> 24) & 0xFF
        name = _PX4_EXTRA_MODES.get((main, sub), f"PX4({main},{sub})")
    return name


#: PX4 (main, sub) modes missing from pymavlink's table (px4_custom_mode.h)
_PX4_EXTRA_MODES = {(4, 1): "READY", (4, 9): "PRECLAND", (4, 10): "VTOL_TAKEOFF", (0, 0): "NONE"}


def mode_command_params(autopilot: int, vehicle_type: int, name: str) -> tuple[float, float, float] | None:
    """MAV_CMD_DO_SET_MODE param1–param3 (base mode, custom/main mode, sub mode) for flight mode ``name`` of
    this autopilot and vehicle type, from pymavlink's mode tables; None if the name is unknown there."""
    from pymavlink import mavutil

    key = name.upper()
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        entry = mavutil.px4_map.get(key)
        return None if entry is None else (float(entry[0]), float(entry[1]), float(entry[2]))
    mapping = mavutil.mode_mapping_byname(vehicle_type) or {}
    number = mapping.get(key)
    return None if number is None else (float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(number), 0.0)
