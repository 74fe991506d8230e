"""MAVLink 2 framing of outgoing messages without pymavlink's per-packet objects: the same bytes, faster.

``Framer().pack(message, encoder)`` returns exactly ``message.pack(encoder)`` (the encoder's sequence number is
not moved on, as there): header, the payload with its trailing zero bytes cut (but at least one byte), and the
CRC-16/MCRF4XX over header and payload plus the message's CRC_EXTRA. pymavlink builds a header object, a CRC
object and a byte array per packet; here it is one ``struct`` call, one join and two CRC calls.

The payload is the message's fields in wire order (``ordered_fieldnames``; arrays spread, ``char[]`` fields
whole), or ``wire_payload()`` for messages that define it (:mod:`sitl_mock.mavext`'s extended ones). A signing
encoder, a dialect without the ``fastcrc`` CRC, or a message class whose first packet differs from pymavlink's
(checked once per class) goes through ``message.pack`` itself.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_mcrf4xx: Callable[[bytes, int], int] | None = getattr(mavlink, "mcrf4xx", None)

class Framer:
    """Frames messages (module docstring); keeps each message class's payload builder once checked."""

    def __init__(self) -> None:
        #: message class → its payload builder, or None where pymavlink's own pack is used
        self.payloads: dict[type, Callable[[Any], bytes] | None] = {}

    def pack(self, message: Any, encoder: Any) -> bytes:
        """``message.pack(encoder)``, the same bytes (module docstring)."""
        crc16 = _mcrf4xx
        if crc16 is None or encoder.signing.sign_outgoing:
            return bytes(message.pack(encoder))
        kind = type(message)
        try:
            payload_of = self.payloads[kind]
        except KeyError:
            payload_of = self._checked(kind, message, encoder)
        if payload_of is None:
            return bytes(message.pack(encoder))
        payload = payload_of(message)
        trimmed = payload.rstrip(b"\x00") or payload[:1]
        msg_id = message._header.msgId
        header = _HEADER.pack(253, len(trimmed), 0, 0, encoder.seq, encoder.srcSystem, encoder.srcComponent,
                              msg_id & 0xFFFF, msg_id >> 16)
        body = header[1:] + trimmed
        crc = crc16(bytes((message.crc_extra,)), crc16(body, 0xFFFF))
        return header[:1] + body + _CRC.pack(crc)

    def _checked(self, kind: type, message: Any, encoder: Any) -> Callable[[Any], bytes] | None:
        """Build the class's payload builder and keep it only if this first packet equals pymavlink's."""
        self.payloads[kind] = _builder(kind, message)
        if self.payloads[kind] is not None:
            try:
                same = self.pack(message, encoder) == bytes(message.pack(encoder))
            except (struct.error, TypeError, AttributeError):
                same = False
            if not same:
                self.payloads[kind] = None
        return self.payloads[kind]


def _builder(kind: type, example: Any) -> Callable[[Any], bytes] | None:
    """The payload builder of a message class: its ``wire_payload``, or its fields through its ``unpacker``
    (a ``char[]`` field as the raw bytes pymavlink keeps beside the decoded text, ``_<name>_raw``)."""
    own = getattr(kind, "wire_payload", None)
    if own is not None:
        return own  # type: ignore[no-any-return]
    names = getattr(kind, "ordered_fieldnames", None)
    lengths = getattr(kind, "lengths", None)
    unpacker = getattr(kind, "unpacker", None)
    if names is None or lengths is None or unpacker is None or len(names) != len(lengths):
        return None
    names = [f"_{name}_raw" if hasattr(example, f"_{name}_raw") else name for name in names]
    spread = [length > 1 for length in lengths]
    if not any(spread):
        fields = list(names)
        packer = unpacker.pack

        def plain(message: Any) -> bytes:
            return bytes(packer(*[getattr(message, name) for name in fields]))

        return plain
    parts = list(zip(names, spread, strict=True))

    def spreading(message: Any) -> bytes:
        values: list[Any] = []
        for name, many in parts:
            if many:
                values.extend(getattr(message, name))
            else:
                values.append(getattr(message, name))
        return bytes(unpacker.pack(*values))

    return spreading
