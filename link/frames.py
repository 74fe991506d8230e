"""Per-message tables for ``link.codec``: pymavlink's ``MAVLink.decode`` and ``MAVLink_message.pack``, worked out once.

pymavlink's ``decode`` works out, for every packet, how the unpacked payload maps to the message's fields
(field order, arrays, NUL-terminated strings); that depends on the message id only, so :func:`decoders` works it
out once per id from the generated classes. The codec then builds the very objects pymavlink would — the same
class, made by its own ``__init__`` with the same arguments, the same header, buffer, payload, CRC and signed
flag — which ``tests/link/test_codec.py`` checks against pymavlink's parser for every message of the dialect.

Encoding: a message class of scalar fields only (no arrays, no strings) packs its payload as its generated
``pack`` does — ``unpacker.pack`` of the fields in wire order — so :func:`encoders` gives the codec that payload
function and the codec frames it itself (``tests/link/test_codec.py`` compares the bytes with pymavlink's for
every such class, signed and not); the other classes keep pymavlink's ``pack``.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

__all__ = ["Decoder", "Encoder", "decoders", "encoders"]

#: the unpacked payload (``struct.unpack``'s tuple) → the arguments of the message class, in its field order
Reshape = Callable[[tuple[Any, ...]], Sequence[Any]]


class Decoder(NamedTuple):
    """How to decode one message id: its ``cls``, the CRC ``extra`` byte (1 byte), the payload ``unpack``
    function and ``size`` (bytes; shorter payloads are zero-padded, longer ones cut, as pymavlink does), and
    ``reshape`` (None: the unpacked tuple is already the arguments)."""

    cls: Any
    extra: bytes
    unpack: Callable[[bytes], tuple[Any, ...]]
    size: int
    reshape: Reshape | None


def _reshape(cls: Any) -> Reshape | None:
    """What pymavlink's ``decode`` does between ``unpack`` and ``cls(*fields)``, for one message class."""
    orders: list[int] = list(cls.orders)
    lengths: list[int] = list(cls.lengths)
    is_bytes = [isinstance(value, bytes) for value in cls.unpacker.unpack(bytes(cls.unpacker.size))]
    # (start, None): one element of the unpacked tuple; (start, end): a list of elements (an array field)
    plan: list[tuple[int, int | None]]
    if sum(lengths) == len(lengths):  # no arrays: only the wire order (largest types first) to undo
        plan = [(orders[i], None) for i in range(len(orders))]
    else:
        plan = []
        for order in orders:
            length, tip = lengths[order], sum(lengths[:order])
            plan.append((tip, None) if length == 1 or is_bytes[tip] else (tip, tip + length))
    strings = [i for i, (start, end) in enumerate(plan) if end is None and is_bytes[start]]
    scalar = all(end is None for _, end in plan)
    if scalar and not strings:
        starts = [start for start, _ in plan]
        if starts == list(range(len(starts))):
            return None
        if len(starts) > 1:
            getter: Reshape = operator.itemgetter(*starts)
            return getter

    def reshape(values: tuple[Any, ...]) -> list[Any]:
        fields: list[Any] = [values[start] if end is None else list(values[start:end]) for start, end in plan]
        for i in strings:  # terminate strings: trailing NULs go, as pymavlink does
            fields[i] = values[plan[i][0]].rstrip(b"\x00")
        return fields

    return reshape


def decoders(mavlink_map: Mapping[int, Any]) -> dict[int, Decoder]:
    """The :class:`Decoder` of every message id of a dialect (``mavlink_map``: id → its generated class)."""
    table: dict[int, Decoder] = {}
    for msg_id, cls in mavlink_map.items():
        unpacker = cls.unpacker
        table[msg_id] = Decoder(cls, bytes((cls.crc_extra,)), unpacker.unpack, unpacker.size, _reshape(cls))
    return table


class Encoder(NamedTuple):
    """How to encode one message class: its ``msg_id``, the CRC ``extra`` byte (1 byte) and ``payload``, the
    untrimmed payload bytes of a message."""

    msg_id: int
    extra: bytes
    payload: Callable[[Any], bytes]


def _payload_function(cls: Any) -> Callable[[Any], bytes] | None:
    """``unpacker.pack`` of the fields in wire order, for a class of scalar fields only; None for the others."""
    unpacker = cls.unpacker
    names: list[str] = list(cls.ordered_fieldnames)
    zeros = unpacker.unpack(bytes(unpacker.size))
    if len(zeros) != len(names) or any(isinstance(v, bytes) for v in zeros) or any(cls.array_lengths):
        return None
    pack = unpacker.pack
    if len(names) == 1:
        name = names[0]
        return lambda message: pack(getattr(message, name))
    fields = operator.attrgetter(*names)
    return lambda message: pack(*fields(message))


def encoders(mavlink_map: Mapping[int, Any]) -> dict[type, Encoder]:
    """The :class:`Encoder` of every message class of a dialect whose fields are all scalars, by class."""
    table: dict[type, Encoder] = {}
    for msg_id, cls in mavlink_map.items():
        payload = _payload_function(cls)
        if payload is not None:
            table[cls] = Encoder(msg_id, bytes((cls.crc_extra,)), payload)
    return table
