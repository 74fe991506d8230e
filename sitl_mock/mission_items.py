"""Mission items as the vehicle stores them, and their conversion to and from MAVLink messages.

An item is stored in its ``MISSION_ITEM_INT`` form: for the global frames ``x``/``y`` are latitude/longitude in
degrees × 10^7 (int), ``z`` is altitude in metres; a legacy ``MISSION_ITEM`` (float degrees) is converted on
arrival. What a vehicle accepts (:func:`check_item`) depends on the mission type.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
ALL_TYPES = mavlink.MAV_MISSION_TYPE_ALL
MISSION_TYPES = (MISSION, FENCE, RALLY)

#: global frames whose x/y are latitude/longitude
GLOBAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
#: frames a vehicle of this mock accepts in a mission item
SUPPORTED_FRAMES = GLOBAL_FRAMES | {mavlink.MAV_FRAME_MISSION}
#: the INT frame → its non-INT variant (what an ArduPilot returns on download)
NON_INT_FRAME = {
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
#: frames whose z is relative to home (terrain is flat at home altitude in this mock)
RELATIVE_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})

#: navigation commands (they have a position) the vehicle flies
NAV_COMMANDS = frozenset({
    mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TURNS,
    mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_DELAY,
})
#: commands per mission type that a vehicle of this mock accepts
SUPPORTED_COMMANDS = {
    MISSION: NAV_COMMANDS | {
        mavlink.MAV_CMD_DO_JUMP, mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_CMD_CONDITION_DELAY,
        mavlink.MAV_CMD_DO_SET_ROI_LOCATION, mavlink.MAV_CMD_DO_SET_ROI_NONE, mavlink.MAV_CMD_DO_SET_SERVO,
        mavlink.MAV_CMD_DO_DIGICAM_CONTROL, mavlink.MAV_CMD_IMAGE_START_CAPTURE, mavlink.MAV_CMD_IMAGE_STOP_CAPTURE,
        mavlink.MAV_CMD_DO_MOUNT_CONTROL, mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    },
    FENCE: frozenset({
        mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    }),
    RALLY: frozenset({mavlink.MAV_CMD_NAV_RALLY_POINT}),
}


@dataclass(frozen=True)
class MissionItem:
    """One stored item (the fields of MISSION_ITEM_INT; x/y in degE7 for global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7

    @property
    def has_position(self) -> bool:
        """True if x/y name a place (0, 0 means "here" for takeoff, land and similar)."""
        return self.frame in GLOBAL_FRAMES and (self.x != 0 or self.y != 0)


def item_from_int(msg: mavlink.MAVLink_mission_item_int_message) -> MissionItem:
    """A stored item from a received MISSION_ITEM_INT."""
    return MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                       msg.param3, msg.param4, int(msg.x), int(msg.y), float(msg.z), msg.mission_type)


def item_from_legacy(msg: mavlink.MAVLink_mission_item_message) -> MissionItem:
    """A stored item from a received legacy MISSION_ITEM (float degrees for global frames)."""
    if msg.frame in GLOBAL_FRAMES:
        x, y = round(msg.x * 1e7), round(msg.y * 1e7)
    else:
        x, y = round(msg.x), round(msg.y)
    return MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                       msg.param3, msg.param4, x, y, float(msg.z), msg.mission_type)


def item_to_int(item: MissionItem, target_system: int, target_component: int,
                frame: int | None = None) -> mavlink.MAVLink_mission_item_int_message:
    """The MISSION_ITEM_INT that sends ``item`` (optionally with another frame number)."""
    return mavlink.MAVLink_mission_item_int_message(
        target_system, target_component, item.seq, item.frame if frame is None else frame, item.command,
        item.current, item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x, item.y,
        item.z, item.mission_type)


def item_to_legacy(item: MissionItem, target_system: int, target_component: int,
                   frame: int | None = None) -> mavlink.MAVLink_mission_item_message:
    """The legacy MISSION_ITEM that sends ``item`` (float degrees for global frames)."""
    scale = 1e-7 if item.frame in GLOBAL_FRAMES else 1.0
    return mavlink.MAVLink_mission_item_message(
        target_system, target_component, item.seq, item.frame if frame is None else frame, item.command,
        item.current, item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x * scale,
        item.y * scale, item.z, item.mission_type)


def check_item(item: MissionItem) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT that refuses ``item`` (frame, command, coordinates)."""
    if item.frame not in SUPPORTED_FRAMES:
        return int(mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
    if item.command not in SUPPORTED_COMMANDS.get(item.mission_type, frozenset()):
        return int(mavlink.MAV_MISSION_UNSUPPORTED)
    if item.frame in GLOBAL_FRAMES:
        if not -900_000_000 <= item.x <= 900_000_000:
            return int(mavlink.MAV_MISSION_INVALID_PARAM5_X)
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return int(mavlink.MAV_MISSION_INVALID_PARAM6_Y)
    if item.z != item.z:  # NaN altitude
        return int(mavlink.MAV_MISSION_INVALID_PARAM7)
    return int(mavlink.MAV_MISSION_ACCEPTED)
