"""Events of the link, as frozen dataclasses: what the event stream of ``GroundLink.events()`` yields.

Every event has ``sysid`` (the vehicle's system id) and ``time`` (the link clock's monotonic seconds).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class VehicleFound:
    """A vehicle's first HEARTBEAT, or its first after being lost. ``address``: where it was heard (or None)."""

    sysid: int
    time: float
    component: int
    autopilot: int
    vehicle_type: int
    address: tuple[str, int] | None
    reconnected: bool


@dataclass(frozen=True, slots=True)
class VehicleLost:
    """No HEARTBEAT from the vehicle for ``silent_s`` seconds (≥ the link's ``lost_after_s``)."""

    sysid: int
    time: float
    silent_s: float


@dataclass(frozen=True, slots=True)
class DuplicateSystemId:
    """Two senders with one system id: the vehicle's own address and others sending as its component, both
    heard within the liveness window (or two autopilot identities on one stream link). ``addresses``: all of
    them, sorted ("host:port"); the vehicle stays on the address it was found at (``VehicleTelemetry.address``).
    Reported once per change of that set."""

    sysid: int
    time: float
    addresses: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class MissionItemReached:
    """MISSION_ITEM_REACHED ``seq``."""

    sysid: int
    time: float
    seq: int


@dataclass(frozen=True, slots=True)
class MissionCurrentChanged:
    """The vehicle's current mission item changed to ``seq`` (of ``total`` items, 0 if not reported)."""

    sysid: int
    time: float
    seq: int
    total: int


@dataclass(frozen=True, slots=True)
class StatusText:
    """A STATUSTEXT: ``severity`` is MAV_SEVERITY (0 emergency … 7 debug)."""

    sysid: int
    time: float
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class ModeChanged:
    """The vehicle's flight mode changed (``mode`` is its name, e.g. ``"AUTO"`` or ``"MISSION"``)."""

    sysid: int
    time: float
    mode: str
    previous: str


@dataclass(frozen=True, slots=True)
class ArmedChanged:
    """The vehicle was armed (``armed`` true) or disarmed."""

    sysid: int
    time: float
    armed: bool


@dataclass(frozen=True, slots=True)
class EventsDropped:
    """This subscriber fell behind: ``count`` older events were dropped from its queue (``sysid`` is 0)."""

    sysid: int
    time: float
    count: int


Event = (
    VehicleFound
    | VehicleLost
    | DuplicateSystemId
    | MissionItemReached
    | MissionCurrentChanged
    | StatusText
    | ModeChanged
    | ArmedChanged
    | EventsDropped
)
