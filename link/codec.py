"""The MAVLink 2 codec: pymavlink's generated ``ardupilotmega`` dialect (which includes ``common``).

This is the only module of the station that imports pymavlink's dialect; everything else in ``link`` takes the
dialect from here as ``link.codec.mavlink``. Parsing is robust: bytes that do not form a valid packet (bad
prefix, bad CRC, bad length, wrong or missing signature, truncated) are counted and dropped, never raised.

Decoding is this module's own frame loop (``MavCodec._frames``), not pymavlink's byte-at-a-time parser: it cuts
a datagram into packets, checks CRC and signature, and builds the very message objects pymavlink would (the
per-id tables are ``link.frames``'), dropping and counting exactly what pymavlink's robust parser drops — about
three times as fast. Encoding is pymavlink's.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fastcrc import crc16
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link.errors import InvalidSetting
from link.frames import Decoder, Encoder, decoders, encoders

__all__ = ["CodecStats", "MavCodec", "Message", "Packed", "mavlink", "signing_timestamp"]

#: A decoded MAVLink message (an instance of one of the dialect's generated ``MAVLink_*_message`` classes).
Message = Any

#: Seconds from the Unix epoch to the MAVLink signing epoch (2015-01-01 00:00:00 UTC).
SIGNING_EPOCH_S = 1420070400

_MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
_MAGIC_V1 = mavlink.PROTOCOL_MARKER_V1
_MARKERS = (bytes((_MAGIC_V2,)), bytes((_MAGIC_V1,)))
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_HEADER_LEN = mavlink.HEADER_LEN_V2
_HEADER_LEN_V1 = mavlink.HEADER_LEN_V1
#: bytes of a packet besides its payload: header and CRC (and the signature block when signed)
_V2_OVERHEAD = _HEADER_LEN + 2
_V2_SIGNED_OVERHEAD = _V2_OVERHEAD + mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_V1_OVERHEAD = _HEADER_LEN_V1 + 2
#: magic, payload length, incompatibility flags, compatibility flags, sequence, system, component, message id
#: (low 16 bits, high 8 bits)
_HEADER_V2 = struct.Struct("<BBBBBBBHB")
#: magic, payload length, sequence, system, component, message id
_HEADER_V1 = struct.Struct("<BBBBBB")
#: CRC-16/MCRF4XX (MAVLink's X.25 checksum) of bytes from a start value
_crc16: Callable[[bytes, int], int] = crc16.mcrf4xx

#: how far behind our signing clock the first timestamp of a stream may be, in 10 µs units: one minute, the
#: MAVLink 2 signing specification's rule for a stream not seen before (e.g. by a link that just restarted)
NEW_STREAM_WINDOW = 60 * 100_000
_SIGN_TIMESTAMP = struct.Struct("<IH")
#: a packet's CRC (little-endian); the signature block's link id and timestamp (the first 7 of these 9 bytes)
_CRC = struct.Struct("<H")
_SIGN_BLOCK = struct.Struct("<BQ")


def signing_timestamp(unix_time_s: float) -> int:
    """The MAVLink 2 signing timestamp (units of 10 µs since 2015-01-01) of a Unix time in seconds."""
    return int((unix_time_s - SIGNING_EPOCH_S) * 100_000)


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


class Packed:
    """A message of scalar fields whose payload is packed already: ``MavCodec.encode`` frames ``payload`` (the
    bytes of ``cls``'s fields in wire order, untrimmed) without the message object. The message itself is made
    from the payload on first use, so a ``Packed`` reads as the message it stands for (``get_type()``, fields).

    What the mission upload answers each request with: the fields packed straight from the mission item, not a
    pymavlink message built and then read back field by field to be packed."""

    __slots__ = ("_message", "cls", "payload")

    def __init__(self, cls: Any, payload: bytes) -> None:
        self.cls = cls
        self.payload = payload
        self._message: Message = None

    @property
    def message(self) -> Message:
        """The pymavlink message of these fields (made once, on first use)."""
        if self._message is None:
            decoder = _DECODERS[self.cls.id]
            values = decoder.unpack(self.payload)
            self._message = self.cls(*(values if decoder.reshape is None else decoder.reshape(values)))
        return self._message

    def __getattr__(self, name: str) -> Any:  # what a Packed does not have, its message has
        if name == "_message":  # (not set yet: an object made without __init__, e.g. by copy)
            raise AttributeError(name)
        return getattr(self.message, name)

    def __repr__(self) -> str:
        return f"Packed({self.message})"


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
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)  # encodes, holds signing
        self._decoders: dict[int, Decoder] = _DECODERS
        self._pending = b""  # decode_stream: the start of a packet whose rest has not come yet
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
        """The wire bytes of ``message`` from our identity (next sequence number, signed if signing).

        The bytes pymavlink's ``pack`` makes; a message of scalar fields only (most of what the link sends) is
        framed here (``link.frames.encoders``) without pymavlink's per-packet objects, and is left unchanged; a
        ``Packed`` message is framed from its payload.
        """
        mav = self._mav
        kind = type(message)
        encoder: Encoder | None
        if kind is Packed:
            encoder = _ENCODERS[message.cls]
            payload = message.payload
        else:
            encoder = _ENCODERS.get(kind)
            payload = b"" if encoder is None else encoder.payload(message)
        if encoder is None:
            data: bytes = message.pack(mav)
        else:
            payload = payload.rstrip(b"\x00") or b"\x00"  # MAVLink 2 trims trailing zeros
            signing = mav.signing
            msg_id = encoder.msg_id
            head = _HEADER_V2.pack(
                _MAGIC_V2,
                len(payload),
                _SIGNED if signing.sign_outgoing else 0,
                0,
                mav.seq,
                mav.srcSystem,
                mav.srcComponent,
                msg_id & 0xFFFF,
                msg_id >> 16,
            )
            data = head + payload
            data += _CRC.pack(_crc16(data[1:] + encoder.extra, 0xFFFF))
            if signing.sign_outgoing:  # link id, timestamp (6 bytes), first 6 bytes of sha256(key + all before)
                data += _SIGN_BLOCK.pack(signing.link_id, signing.timestamp)[:7]
                data += hashlib.sha256(signing.secret_key + data).digest()[:6]
                signing.timestamp += 1
        mav.seq = (mav.seq + 1) & 0xFF
        self._packets_out += 1
        return data

    def decode_datagram(self, data: bytes) -> list[Message]:
        """Decode one datagram (whole packets only): valid messages in order; anything else counted, dropped.

        A packet cut off at the end of the datagram is dropped with it (datagrams never continue each other).
        """
        messages, end = self._frames(data)
        leftover = len(data) - end
        if leftover:
            self._bad_bytes += leftover
            self._bad_packets += 1
        return messages

    def decode_stream(self, data: bytes) -> list[Message]:
        """Decode the next chunk of a byte stream (TCP, serial); a packet may span chunks."""
        if self._pending:
            data = self._pending + data
        messages, end = self._frames(data)
        self._pending = data[end:]  # the start of a packet, at most one packet long (280 bytes)
        return messages

    def reset_stream(self) -> None:
        """Forget any partial packet buffered by ``decode_stream``."""
        self._pending = b""

    def _frames(self, data: bytes) -> tuple[list[Message], int]:
        """The valid messages of the whole packets at the start of ``data``, and where the first incomplete one
        starts (``len(data)`` if none). What pymavlink's robust parser does, in one pass: bytes up to the next
        start-of-frame byte are one bad packet (as are a packet with unknown incompatibility flags, a bad CRC, a
        bad signature); a packet of an unknown message id is dropped unchecked (``unknown_packets``)."""
        good: list[Message] = []
        end = len(data)
        i = 0
        size_in = 0
        table = self._decoders
        key = self._mav.signing.secret_key
        while i < end:
            magic = data[i]
            if magic == _MAGIC_V2:
                if end - i < 3:
                    break
                flags = data[i + 2]
                stop = i + data[i + 1] + (_V2_SIGNED_OVERHEAD if flags & _SIGNED else _V2_OVERHEAD)
                if stop > end:
                    break
                frame = data[i:stop]
                i = stop
                if flags & ~_SIGNED:  # an incompatibility flag we do not know: nothing of it can be read
                    self._bad_packets += 1
                    self._bad_bytes += len(frame)
                    continue
                _, mlen, flags, compat, seq, sysid, compid, low, high = _HEADER_V2.unpack_from(frame)
                msg_id = low | (high << 16)
                header_len = _HEADER_LEN
            elif magic == _MAGIC_V1:
                if end - i < 3:
                    break
                stop = i + data[i + 1] + _V1_OVERHEAD
                if stop > end:
                    break
                frame = data[i:stop]
                i = stop
                _, mlen, seq, sysid, compid, msg_id = _HEADER_V1.unpack_from(frame)
                flags = compat = 0
                header_len = _HEADER_LEN_V1
            else:  # junk up to the next start-of-frame byte (or the end): one bad packet
                stop = end
                for marker in _MARKERS:
                    found = data.find(marker, i + 1, stop)
                    if found >= 0:
                        stop = found
                self._bad_packets += 1
                self._bad_bytes += stop - i
                i = stop
                continue
            decoder = table.get(msg_id)
            if decoder is None:
                self._unknown += 1
                self._bad_bytes += len(frame)
                continue
            crc_end = header_len + mlen
            crc = frame[crc_end] | (frame[crc_end + 1] << 8)
            signed = False
            if _crc16(frame[1:crc_end] + decoder.extra, 0xFFFF) != crc:
                bad = True
            elif key is not None:
                signed = flags & _SIGNED != 0 and self._signature_ok(key, frame, sysid, compid)
                bad = not signed
                self._bad_signatures += bad
            else:
                bad = False
            if bad:
                self._bad_packets += 1
                self._bad_bytes += len(frame)
                continue
            payload = frame[header_len:crc_end]
            if mlen != decoder.size:  # MAVLink 2 trims trailing zeros: give them back; cut what is too long
                payload = payload + bytes(decoder.size - mlen) if mlen < decoder.size else payload[: decoder.size]
            values = decoder.unpack(payload)
            try:
                message = decoder.cls(*(values if decoder.reshape is None else decoder.reshape(values)))
            except Exception:  # a generated class refusing its fields (pymavlink: "Unable to instantiate")
                self._bad_packets += 1
                self._bad_bytes += len(frame)
                continue
            msgbuf = bytearray(frame)
            if signed:  # (the class's __init__ made it unsigned, with flags 0: only what differs is set)
                message._signed = True
                message._link_id = frame[-13]
            message._msgbuf = msgbuf
            message._payload = msgbuf[6:crc_end]
            message._crc = crc
            header = message._header  # the class's __init__ made it with the id: the rest as pymavlink sets it
            header.mlen, header.seq, header.srcSystem, header.srcComponent = mlen, seq, sysid, compid
            if flags or compat:
                header.incompat_flags, header.compat_flags = flags, compat
            good.append(message)
            size_in += len(frame)
        self._packets_in += len(good)
        self._bytes_in += size_in
        return good, i

    def _signature_ok(self, key: bytes, frame: bytes, sysid: int, compid: int) -> bool:
        """The signing check in the order the specification gives: signature, then time.

        pymavlink 2.4.50's ``check_signature`` stores a stream's timestamp *before* it compares the signature, so
        one frame with any signature and a timestamp near 2⁴⁸ makes every later genuine frame of that
        (link id, system, component) stream look like a replay. Here a frame changes no state unless its
        signature is right: only then does its timestamp become the stream's and move our signing clock.
        """
        signing = self._mav.signing
        # the signature block: link id (1 byte), timestamp (6 bytes, little-endian), signature (6 bytes)
        low, high = _SIGN_TIMESTAMP.unpack_from(frame, len(frame) - 12)
        timestamp: int = low | (high << 32)
        stream = (frame[-13], sysid, compid)
        last = signing.stream_timestamps.get(stream)
        if last is not None:
            if timestamp <= last:  # a replay, or older than what this stream already sent
                return False
        elif timestamp + NEW_STREAM_WINDOW < signing.timestamp:  # a new stream more than a minute behind us
            return False
        # signature = the first 48 bits of sha256(secret key + the packet up to and with the timestamp)
        if not hmac.compare_digest(hashlib.sha256(key + frame[:-6]).digest()[:6], frame[-6:]):
            return False
        signing.stream_timestamps[stream] = timestamp
        if timestamp > signing.timestamp:  # the clock we sign with follows the newest authentic frame
            signing.timestamp = timestamp
        return True


#: every message id's decoding table, built once (it depends on the dialect only)
_DECODERS = decoders(mavlink.mavlink_map)
_ENCODERS = encoders(mavlink.mavlink_map)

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
