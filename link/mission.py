"""Mission items as values: the MISSION_ITEM_INT fields, validation before upload, semantic comparison."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from link.codec import Message, Packed, mavlink
from link.errors import InvalidMission

__all__ = [
    "GLOBAL_FRAMES",
    "KNOWN_FRAMES",
    "MissionItem",
    "MissionType",
    "item_from_message",
    "item_to_message",
    "items_equivalent",
    "packed_item",
    "validate_mission",
]


class MissionType:
    """MAV_MISSION_TYPE values."""

    MISSION: int = mavlink.MAV_MISSION_TYPE_MISSION
    FENCE: int = mavlink.MAV_MISSION_TYPE_FENCE
    RALLY: int = mavlink.MAV_MISSION_TYPE_RALLY
    ALL: int = mavlink.MAV_MISSION_TYPE_ALL


#: frame (INT variant) → its float-coordinate variant; ArduPilot sends downloads in the latter
_INT_TO_FLOAT_FRAME = {
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
#: frames whose x, y are latitude and longitude
GLOBAL_FRAMES = frozenset(_INT_TO_FLOAT_FRAME) | frozenset(_INT_TO_FLOAT_FRAME.values())
#: frames a mission item may use (MAV_FRAME values defined by MAVLink, reserved ones excluded)
KNOWN_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_LOCAL_NED,
        mavlink.MAV_FRAME_MISSION,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_LOCAL_ENU,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_NED,
        mavlink.MAV_FRAME_BODY_OFFSET_NED,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
        mavlink.MAV_FRAME_BODY_FRD,
        mavlink.MAV_FRAME_LOCAL_FRD,
        mavlink.MAV_FRAME_LOCAL_FLU,
    }
)
#: commands whose position fields an autopilot may ignore and return as it likes (return to launch)
_POSITIONLESS_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH})
#: the largest finite float32: the params and z of a mission item travel as float32
FLOAT32_MAX = 3.4028234663852886e38


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item, field for field as MISSION_ITEM_INT.

    ``x``, ``y``: latitude, longitude in degrees × 1e7 (ints) for global frames, else local x, y × 1e4
    (as MISSION_ITEM_INT defines); ``z``: altitude, m (relative to home in the ``*_RELATIVE_ALT*`` frames);
    ``param1``–``param4``: the command's parameters (MAV_CMD units); ``current``: 1 on the one current item;
    ``autocontinue``: 1 to go on to the next item when this one is done.
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MissionType.MISSION

    @classmethod
    def waypoint(
        cls,
        seq: int,
        lat_deg: float,
        lon_deg: float,
        rel_alt_m: float,
        *,
        hold_s: float = 0.0,
        acceptance_radius_m: float = 0.0,
        current: int = 0,
    ) -> MissionItem:
        """A NAV_WAYPOINT at (lat, lon) in degrees and altitude above home in metres, holding ``hold_s``."""
        return cls(
            seq=seq,
            frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=mavlink.MAV_CMD_NAV_WAYPOINT,
            current=current,
            param1=float(hold_s),
            param2=float(acceptance_radius_m),
            x=round(lat_deg * 1e7),
            y=round(lon_deg * 1e7),
            z=float(rel_alt_m),
        )

    @property
    def lat_deg(self) -> float:
        """Latitude, degrees (meaningful in global frames)."""
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        """Longitude, degrees (meaningful in global frames)."""
        return self.y / 1e7


def item_to_message(item: MissionItem, target_system: int, target_component: int) -> Message:
    """The MISSION_ITEM_INT message carrying ``item`` to (``target_system``, ``target_component``)."""
    return mavlink.MAVLink_mission_item_int_message(
        target_system,
        target_component,
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.mission_type,
    )


_ITEM_INT = mavlink.MAVLink_mission_item_int_message
_PACK_ITEM_INT = _ITEM_INT.unpacker.pack
assert _ITEM_INT.ordered_fieldnames == [  # the wire order packed_item follows (pymavlink's generated class)
    "param1", "param2", "param3", "param4", "x", "y", "z", "seq", "command", "target_system", "target_component",
    "frame", "current", "autocontinue", "mission_type",
]  # fmt: skip


def packed_item(item: MissionItem, target_system: int, target_component: int) -> Packed:
    """:func:`item_to_message` as a :class:`~link.codec.Packed` message: the fields packed straight from ``item``
    (the same bytes on the wire; the message object only if something reads its fields)."""
    payload = _PACK_ITEM_INT(
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.seq,
        item.command,
        target_system,
        target_component,
        item.frame,
        item.current,
        item.autocontinue,
        item.mission_type,
    )
    return Packed(_ITEM_INT, payload)


def item_from_message(message: Message) -> MissionItem:
    """A ``MissionItem`` from MISSION_ITEM_INT, or from legacy MISSION_ITEM (float lat/lon → × 1e7 ints)."""
    x, y = message.x, message.y
    if message.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_ITEM:
        if message.frame in GLOBAL_FRAMES:
            x, y = round(x * 1e7), round(y * 1e7)
        else:
            x, y = round(x * 1e4), round(y * 1e4)
    return MissionItem(
        seq=message.seq,
        frame=message.frame,
        command=message.command,
        current=message.current,
        autocontinue=message.autocontinue,
        param1=message.param1,
        param2=message.param2,
        param3=message.param3,
        param4=message.param4,
        x=int(x),
        y=int(y),
        z=message.z,
        mission_type=message.mission_type,
    )


def validate_mission(items: Sequence[MissionItem], mission_type: int = MissionType.MISSION) -> None:
    """Raise ``InvalidMission`` unless ``items`` can be uploaded as is.

    Checks: every item is a ``MissionItem`` of ``mission_type``; seq runs 0, 1, …, n−1 in order; at most one
    item has ``current`` = 1 (exactly one for a non-empty MISSION); frames are known MAV_FRAMEs; ``current`` and
    ``autocontinue`` are 0 or 1; the integer fields fit their wire types; float fields fit a float32 (beyond it
    the wire would carry ±inf) or are NaN.
    """
    if mission_type not in (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY):
        raise InvalidMission(None, "mission_type", "0 (mission), 1 (fence) or 2 (rally)", mission_type)
    if len(items) > 0xFFFF:
        raise InvalidMission(None, "count", "at most 65535 items", len(items))
    currents = 0
    for index, item in enumerate(items):
        if not isinstance(item, MissionItem):
            raise InvalidMission(index, "type", "a MissionItem", type(item).__name__)
        if item.seq != index:
            raise InvalidMission(index, "seq", f"{index} (contiguous from 0)", item.seq)
        if item.mission_type != mission_type:
            raise InvalidMission(index, "mission_type", str(mission_type), item.mission_type)
        if item.frame not in KNOWN_FRAMES:
            raise InvalidMission(index, "frame", "a known MAV_FRAME", item.frame)
        if item.current not in (0, 1):
            raise InvalidMission(index, "current", "0 or 1", item.current)
        if item.autocontinue not in (0, 1):
            raise InvalidMission(index, "autocontinue", "0 or 1", item.autocontinue)
        if not 0 <= item.command <= 0xFFFF:
            raise InvalidMission(index, "command", "a MAV_CMD in 0..65535", item.command)
        for name in ("x", "y"):
            value = getattr(item, name)
            if not isinstance(value, int) or not -(2**31) <= value < 2**31:
                raise InvalidMission(index, name, "an int32 (degrees × 1e7 in global frames)", value)
        if item.frame in GLOBAL_FRAMES and item.command not in _POSITIONLESS_COMMANDS:
            if not -900_000_000 <= item.x <= 900_000_000:
                raise InvalidMission(index, "x", "a latitude × 1e7 in [-90°, 90°]", item.x)
            if not -1_800_000_000 <= item.y <= 1_800_000_000:
                raise InvalidMission(index, "y", "a longitude × 1e7 in [-180°, 180°]", item.y)
        for name in ("param1", "param2", "param3", "param4", "z"):
            if abs(getattr(item, name)) > FLOAT32_MAX:  # NaN compares False: allowed
                raise InvalidMission(index, name, "a float32 (|v| ≤ 3.4e38) or NaN", getattr(item, name))
        currents += item.current
    if currents > 1:
        raise InvalidMission(None, "current", "exactly one item with current=1", currents)
    if mission_type == MissionType.MISSION and items and currents == 0:
        raise InvalidMission(None, "current", "exactly one item with current=1", 0)


def _float_equal(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= 1e-5 * max(1.0, abs(a), abs(b))


def _canonical(item: MissionItem) -> MissionItem:
    return replace(item, frame=_INT_TO_FLOAT_FRAME.get(item.frame, item.frame), current=0)


def items_equivalent(sent: MissionItem, received: MissionItem) -> bool:
    """Whether a downloaded item means the same as the uploaded one.

    Frames compare by meaning (GLOBAL_RELATIVE_ALT_INT == GLOBAL_RELATIVE_ALT, as ArduPilot returns them);
    float fields compare within float32 rounding; ``current`` is ignored (it moves as the mission runs); a
    return-to-launch item's frame and position are ignored; coordinates agree within 1 unit (1e-7°, ≈1 cm) in
    INT frames, within float32 rounding (≈0.3 m) when the received frame is a float one.
    """
    if sent.seq != received.seq or sent.command != received.command:
        return False
    if sent.autocontinue != received.autocontinue or sent.mission_type != received.mission_type:
        return False
    a, b = _canonical(sent), _canonical(received)
    params = ("param1", "param2", "param3", "param4")
    if not all(_float_equal(getattr(a, p), getattr(b, p)) for p in params):
        return False
    if sent.command in _POSITIONLESS_COMMANDS:
        return True
    if a.frame != b.frame:
        return False
    # INT frames carry exact ints; a float frame may have travelled as float32 degrees (one ulp ≈ 2^-23 relative)
    float_frame = received.frame not in _INT_TO_FLOAT_FRAME
    tol_x = 1 + (abs(a.x) * 2**-23 if float_frame else 0)
    tol_y = 1 + (abs(a.y) * 2**-23 if float_frame else 0)
    return abs(a.x - b.x) <= tol_x and abs(a.y - b.y) <= tol_y and _float_equal(a.z, b.z)
