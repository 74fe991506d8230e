"""What the station knows of each drone, kept up to date from the link's telemetry view.

One :meth:`FleetTracker.look` per station step takes in what every vehicle reported since the last one:

    liveness     a drone with no new HEARTBEAT for ``lost_after_s`` (station clock) is lost; found again when
                 one arrives (events ``vehicle_lost`` / ``vehicle_found``)
    battery      below the mission's ``low_battery_pct`` it gets no more work (event ``battery_low``)
    progress     MISSION_ITEM_REACHED comes on arrival at an item; a work unit is done once its hold is over,
                 i.e. once the vehicle has gone on to a later item
    demand       each new ``demand.<k>`` NAMED_VALUE_FLOAT reading, stamped with the station time it was first seen
    readiness    (ArduPilot) a drone whose pre-arm checks fail (the SYS_STATUS bit) is not ready, with
                 the vehicle's own reason (its latest warning STATUSTEXT); each new warning is told once
                 (event ``vehicle_says``); returning home and landing are noticed (``vehicle_rtl``,
                 ``vehicle_landed``)

and returns a :class:`Look`: the fleet snapshot (:class:`~swarm_alloc.planning.situation.FleetSnapshot`), the
units completed per class, and what fired (``vehicle_lost``, ``battery``) for the trigger rule.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from link import mavlink
from swarm_alloc.mission import Mission, WorkUnit
from swarm_alloc.planning.situation import DemandReading, DroneSnapshot, FleetSnapshot, parse_demand_name


class NamedValue(Protocol):
    value: float
    time_boot_ms: int


class TelemetryView(Protocol):
    """The part of ``link``'s per-vehicle telemetry view the tracker reads."""

    last_heartbeat: float | None
    armed: bool
    lat_deg: float | None
    lon_deg: float | None
    rel_alt_m: float | None
    battery_remaining_pct: float | None
    mission_seq: int | None
    last_item_reached: int | None
    items_reached: Sequence[int]
    items_reached_count: int
    named_values: Mapping[str, Any]


@dataclass
class DroneTrack:
    """What the station keeps per drone between steps (column ``index`` of every matrix)."""

    sysid: int
    index: int
    lost: bool = False
    lost_at: float | None = None
    last_heartbeat_link: float | None = None
    last_heartbeat_t: float = 0.0
    low_battery: bool = False
    armed: bool = False
    battery_pct: float | None = None
    position: tuple[float, float, float] | None = None
    #: seq → work-unit uid of the mission now on the vehicle
    seq_units: dict[int, int] = field(default_factory=dict)
    #: how many of the link's ``items_reached_count`` have been taken (reset on upload)
    reached_taken: int = 0
    #: the seqs of the current mission the vehicle has arrived at
    arrived: set[int] = field(default_factory=set)
    #: per demand name: (time_boot_ms of the last reading taken, station time it was first seen)
    reading_stamp: dict[str, tuple[int, float]] = field(default_factory=dict)
    route: list[tuple[float, float]] = field(default_factory=list)
    #: why the vehicle would not fly now, in its own words ('' when ready)
    not_ready: str = ""
    #: the last warning text of the vehicle's that was told
    told: str | None = None
    mode: str = ""

    def new_mission(self, seq_units: Mapping[int, int], *, replaced: bool) -> None:
        """A mission with ``seq_units`` is on the vehicle now; ``replaced``: a different one than before (its
        progress starts over)."""
        self.seq_units = dict(seq_units)
        if replaced:
            self.reached_taken = 0
            self.arrived = set()

    def no_mission(self) -> None:
        """The vehicle was sent home: no work of the station's on it any more."""
        self.seq_units = {}
        self.arrived = set()


@dataclass(frozen=True)
class Look:
    """One look at the fleet: the snapshot, units completed per class and drone (m, n) since the last look,
    and the trigger events that fired (``"vehicle_lost"``, ``"battery"``)."""

    snapshot: FleetSnapshot
    done: np.ndarray
    fired: frozenset[str]


#: an event sink: (station time s, kind, sysid or None, detail)
EventSink = Callable[[float, str, "int | None", dict[str, Any]], None]


class FleetTracker:
    """Per-drone state of one mission's fleet; see the module docstring.

    ``units``: the mission's work units by uid; ``event``: called for every notable thing; ``log``: one line
    per lost drone.
    """

    def __init__(
        self,
        mission: Mission,
        units: Mapping[int, WorkUnit],
        *,
        lost_after_s: float,
        event: EventSink,
        log: Callable[[str], None],
    ) -> None:
        self.mission = mission
        self.units = units
        self.lost_after_s = lost_after_s
        self.event = event
        self.log = log
        self.tracks = {d.sysid: DroneTrack(d.sysid, j) for j, d in enumerate(mission.drones)}
        #: uid → sysid of the drone that did it
        self.done_by: dict[int, int] = {}

    def look(self, telemetry: Callable[[int], TelemetryView | None], now: float) -> Look:
        """Take in what every vehicle reported since the last look (module docstring)."""
        m = self.mission.m
        fired: set[str] = set()
        done_now = np.zeros((m, self.mission.n), dtype=np.int64)
        drones: list[DroneSnapshot] = []
        for sysid, track in self.tracks.items():
            view = telemetry(sysid)
            if view is not None and view.last_heartbeat != track.last_heartbeat_link:
                track.last_heartbeat_link = view.last_heartbeat
                track.last_heartbeat_t = now
                if track.lost:
                    track.lost = False
                    self.event(now, "vehicle_found", sysid, {})
            elif not track.lost and now - track.last_heartbeat_t > self.lost_after_s:
                self._mark_lost(track, now)
                fired.add("vehicle_lost")
            if view is None:
                drones.append(DroneSnapshot(sysid, math.nan, math.nan, math.nan, math.nan, lost=track.lost))
                continue
            was_armed = track.armed
            if self._battery(track, view, now):
                fired.add("battery")
            self._autopilot(track, view, now, was_armed)
            self._position(track, view)
            for unit_class in self._progress(track, view):
                done_now[unit_class, track.index] += 1
            readings = [] if track.lost else self._readings(track, view, now)
            lat, lon, alt = track.position if track.position is not None else (math.nan, math.nan, math.nan)
            battery = track.battery_pct if track.battery_pct is not None else math.nan
            drones.append(DroneSnapshot(sysid, lat, lon, alt, battery, lost=track.lost, demand=tuple(readings),
                                        not_ready=track.not_ready))
        return Look(FleetSnapshot(now, tuple(drones)), done_now, frozenset(fired))

    def open_units(self, now: float) -> list[WorkUnit]:
        """The units that have appeared by ``now`` and are not done."""
        return [u for u in self.units.values() if u.appear_s <= now + 1e-9 and u.uid not in self.done_by]

    def plan_done(self) -> bool:
        """Whether every unit on every vehicle's current mission is done."""
        return all(uid in self.done_by for t in self.tracks.values() for uid in t.seq_units.values())

    def _mark_lost(self, track: DroneTrack, now: float) -> None:
        track.lost = True
        track.lost_at = now
        silent = now - track.last_heartbeat_t
        self.event(now, "vehicle_lost", track.sysid, {"silent_s": round(silent, 3)})
        self.log(f"t={now:7.1f} s  drone {track.sysid} lost (no heartbeat for {silent:.1f} s)")

    def _battery(self, track: DroneTrack, view: TelemetryView, now: float) -> bool:
        """Take the battery reading; True when it just fell below the low-battery level."""
        track.armed = view.armed
        pct = view.battery_remaining_pct
        if pct is None:
            return False
        track.battery_pct = pct
        low = pct < self.mission.situation.low_battery_pct
        crossed = low and not track.low_battery
        if crossed:
            self.event(now, "battery_low", track.sysid, {"pct": pct})
        track.low_battery = low
        return crossed

    def _autopilot(self, track: DroneTrack, view: TelemetryView, now: float, was_armed: bool) -> None:
        """Readiness, the vehicle's warnings, RTL and landing (module docstring); ArduPilot vehicles only (a PX4
        one flies when armed and tells its own story)."""
        if getattr(view, "autopilot", None) != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return
        warning = getattr(view, "warning_text", None)
        if warning and warning != track.told:
            track.told = warning
            self.event(now, "vehicle_says", track.sysid, {"text": warning})
            self.log(f"t={now:7.1f} s  drone {track.sysid} says: {warning}")
        prearm_ok = getattr(view, "prearm_ok", None)
        if prearm_ok is False and not view.armed:
            track.not_ready = warning if warning and "arm" in warning.lower() else "pre-arm checks failing"
        else:
            track.not_ready = ""
        mode = getattr(view, "mode", "") or ""
        if mode != track.mode:
            if mode.upper() in ("RTL", "AUTO.RTL", "RETURN") and track.mode:
                self.event(now, "vehicle_rtl", track.sysid, {"from": track.mode})
            track.mode = mode
        if was_armed and not view.armed:
            self.event(now, "vehicle_landed", track.sysid, {"landed_state": getattr(view, "landed_state", None)})

    @staticmethod
    def _position(track: DroneTrack, view: TelemetryView) -> None:
        if view.lat_deg is None or view.lon_deg is None:
            return
        track.position = (view.lat_deg, view.lon_deg, view.rel_alt_m or 0.0)
        point = (round(view.lat_deg, 7), round(view.lon_deg, 7))
        if not track.route or track.route[-1] != point:
            track.route.append(point)

    def _progress(self, track: DroneTrack, view: TelemetryView) -> list[int]:
        """The classes of the units this vehicle finished since the last look (one entry per unit)."""
        reached, count = view.items_reached, view.items_reached_count
        if count < track.reached_taken:  # the link started over on a new upload
            track.reached_taken = 0
        new = count - track.reached_taken  # since the last look; the link keeps only the newest of them
        track.arrived.update(reached[len(reached) - min(new, len(reached)):])
        track.reached_taken = count
        passed = max([view.mission_seq or 0, *track.arrived]) if track.arrived else -1
        finished = []
        for seq in sorted(track.arrived):
            uid = track.seq_units.get(seq)
            if uid is None or uid in self.done_by or not (seq < passed):
                continue
            self.done_by[uid] = track.sysid
            finished.append(self.units[uid].class_index)
        return finished

    def _readings(self, track: DroneTrack, view: TelemetryView, now: float) -> list[DemandReading]:
        readings = []
        m = self.mission.m
        for name, value in view.named_values.items():
            k = parse_demand_name(name)
            if k is None or not 0 <= k < m or not math.isfinite(value.value):
                continue
            stamp = track.reading_stamp.get(name)
            if stamp is None or stamp[0] != value.time_boot_ms:
                stamp = (value.time_boot_ms, now)  # first seen now: its time on the station clock
                track.reading_stamp[name] = stamp
                readings.append(DemandReading(k, float(value.value), now))
        return readings
