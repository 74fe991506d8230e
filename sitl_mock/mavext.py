"""Message fields newer than pymavlink 2.4.50's dialects, which the MAVLink specification now defines.

pymavlink 2.4.50 lacks ``opaque_id`` (uint32 extension) of MISSION_COUNT and MISSION_ACK and ``mission_id``,
``fence_id``, ``rally_points_id`` (uint32 extensions) of MISSION_CURRENT. Extension fields are appended to the
payload and do not enter CRC_EXTRA, so these subclasses pack the base payload and append them; a peer with an
older dialect simply ignores the extra bytes (MAVLink 2 truncates trailing zeros either way). ``wire_payload()``
is that payload (what :func:`sitl_mock.framing.pack` frames).
"""

from __future__ import annotations

import struct
from typing import Any

from pymavlink.dialects.v20 import common as mavlink


def _base_payload(message: Any) -> bytes:
    return bytes(message.unpacker.pack(*(getattr(message, name) for name in message.ordered_fieldnames)))


class MissionAck(mavlink.MAVLink_mission_ack_message):  # type: ignore[misc]
    """MISSION_ACK with ``opaque_id`` (the id of the mission now on the vehicle, after an accepted upload)."""

    def __init__(self, target_system: int, target_component: int, type: int, mission_type: int,
                 opaque_id: int = 0) -> None:
        super().__init__(target_system, target_component, type, mission_type)
        self.opaque_id = opaque_id

    def wire_payload(self) -> bytes:
        return _base_payload(self) + struct.pack("<I", self.opaque_id)

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        return bytes(self._pack(mav, self.crc_extra, self.wire_payload(), force_mavlink1=force_mavlink1))


class MissionCount(mavlink.MAVLink_mission_count_message):  # type: ignore[misc]
    """MISSION_COUNT with ``opaque_id`` (the id of the stored mission, on download)."""

    def __init__(self, target_system: int, target_component: int, count: int, mission_type: int,
                 opaque_id: int = 0) -> None:
        super().__init__(target_system, target_component, count, mission_type)
        self.opaque_id = opaque_id

    def wire_payload(self) -> bytes:
        return _base_payload(self) + struct.pack("<I", self.opaque_id)

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        return bytes(self._pack(mav, self.crc_extra, self.wire_payload(), force_mavlink1=force_mavlink1))


class MissionCurrent(mavlink.MAVLink_mission_current_message):  # type: ignore[misc]
    """MISSION_CURRENT with ``mission_id``, ``fence_id`` and ``rally_points_id``."""

    def __init__(self, seq: int, total: int, mission_state: int, mission_mode: int, mission_id: int = 0,
                 fence_id: int = 0, rally_points_id: int = 0) -> None:
        super().__init__(seq, total, mission_state, mission_mode)
        self.mission_id = mission_id
        self.fence_id = fence_id
        self.rally_points_id = rally_points_id

    def wire_payload(self) -> bytes:
        return _base_payload(self) + struct.pack("<III", self.mission_id, self.fence_id, self.rally_points_id)

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        return bytes(self._pack(mav, self.crc_extra, self.wire_payload(), force_mavlink1=force_mavlink1))


def extension_u32(message: Any, index: int) -> int:
    """The ``index``-th uint32 extension field after pymavlink's known payload of a received ``message``.

    0 when the sender left it out (or truncated it as zeros).
    """
    buffer = bytes(message.get_msgbuf())
    if not buffer or buffer[0] != 0xFD:
        return 0
    length = buffer[1]
    payload = buffer[10:10 + length]
    start = message.unpacker.size + 4 * index
    chunk = payload[start:start + 4].ljust(4, b"\0")
    value: int = struct.unpack("<I", chunk)[0]
    return value
