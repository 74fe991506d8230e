"""link: the ground station's MAVLink layer (the only package that imports pymavlink on the station side).

``GroundLink`` is the whole station-side API: transports from a URL, telemetry per vehicle, an event stream,
mission upload/download/clear, commands, signing and tlog recording, with all its time and timers on one
``Clock`` (``link.clock``). The mission-transfer protocol lives in ``link.mission_transfer`` as state machines
with no I/O; ``link.codec`` wraps pymavlink's generated dialect (decoding with a frame loop of its own, on the
per-message tables of ``link.frames``); ``link.streams`` asks the vehicles that send telemetry only on request
(ArduPilot) for what the station reads, again whenever one comes back. Everything link raises on purpose is a
``LinkError`` (the tree is drawn in ``link.errors``).
"""

from link.clock import Clock, FakeClock, MonotonicClock, Timer
from link.codec import CodecStats, MavCodec, mavlink
from link.errors import (
    CommandRejected,
    InvalidCommand,
    InvalidMission,
    InvalidSetting,
    LinkClosed,
    LinkError,
    LinkTimeout,
    LocalProtocolError,
    MissionRejected,
    RemoteProtocolError,
    TimeWentBack,
    TransferCancelled,
    TransportError,
    UnknownVehicle,
)
from link.events import (
    ArmedChanged,
    DuplicateSystemId,
    Event,
    EventsDropped,
    MissionCurrentChanged,
    MissionItemReached,
    ModeChanged,
    StatusText,
    VehicleFound,
    VehicleLost,
)
from link.ground_link import EventStream, GroundLink
from link.mission import MissionItem, MissionType, items_equivalent, validate_mission
from link.mission_transfer import DownloadResult, UploadResult
from link.telemetry import NamedValue, VehicleTelemetry
from link.tlog import TlogWriter
from link.transports import parse_url

__all__ = [
    "ArmedChanged",
    "Clock",
    "CodecStats",
    "CommandRejected",
    "DownloadResult",
    "DuplicateSystemId",
    "Event",
    "EventStream",
    "EventsDropped",
    "FakeClock",
    "GroundLink",
    "InvalidCommand",
    "InvalidMission",
    "InvalidSetting",
    "LinkClosed",
    "LinkError",
    "LinkTimeout",
    "LocalProtocolError",
    "MavCodec",
    "MissionCurrentChanged",
    "MissionItem",
    "MissionItemReached",
    "MissionRejected",
    "MissionType",
    "ModeChanged",
    "MonotonicClock",
    "NamedValue",
    "RemoteProtocolError",
    "StatusText",
    "TimeWentBack",
    "Timer",
    "TlogWriter",
    "TransferCancelled",
    "TransportError",
    "UnknownVehicle",
    "UploadResult",
    "VehicleFound",
    "VehicleLost",
    "VehicleTelemetry",
    "items_equivalent",
    "mavlink",
    "parse_url",
    "validate_mission",
]
