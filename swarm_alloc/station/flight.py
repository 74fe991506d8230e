"""Flying a plan: per-drone missions from the open units, concurrent uploads, mission starts, drones sent home.

:func:`build_missions` turns the plan X (m, n) into one waypoint mission per drone
(:func:`swarm_alloc.planning.routes.plan_missions`: nearest open units, NN + 2-opt, takeoff, holds, return to
launch) from where each drone is now. :class:`Flight` uploads them over the link, all drones at once; a drone
that already has this very mission is not sent it again (the link skips it) and, if it is flying it, not
restarted. A drone that gets no work and has some of the station's is sent home (RTL). While the station's clock
is paused (the web console holds the fleet) a cycle uploads its missions but starts none and sends no drone
home: the resume starts them.

How a mission is started depends on the drone's autopilot (``drone.flavor`` of the mission file): PX4 — arm,
MISSION_START, awaited in the cycle; ArduPilot — GUIDED, arm (retried while its pre-arm checks refuse),
NAV_TAKEOFF, MISSION_START (:mod:`swarm_alloc.station.autopilot`): its first step in the cycle, the next ones
at each of the station's steps (:meth:`Flight.step_starts`) until it flies, replaced by the drone's next upload.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import LinkError, MissionItem
from swarm_alloc.errors import StartFailed
from swarm_alloc.mission import GeoPoint, Mission, WorkUnit
from swarm_alloc.planning.routes import AIRBORNE_ALT_M, DroneMission, MissionPlan, plan_missions
from swarm_alloc.station.autopilot import ArduPilotStart, StartSettings
from swarm_alloc.station.tracking import DroneTrack, EventSink


@dataclass
class UploadOutcome:
    """One drone's mission upload and start: ``attempts`` whole uploads tried, ``resent`` packets the link
    re-sent inside them, ``skipped`` when the vehicle already had this very mission; ``error`` the last link
    error's text when it failed; ``seconds`` wall time."""

    sysid: int
    items: int
    ok: bool
    attempts: int
    seconds: float
    error: str | None = None
    resent: int = 0
    skipped: bool = False


class FleetLink(Protocol):
    """The part of ``link.GroundLink`` the station uses."""

    async def command(self, sysid: int, command_id: int, *params: float) -> Any: ...

    async def upload_mission(self, sysid: int, items: Sequence[Any], mission_type: int = 0) -> Any: ...

    async def start_mission(self, sysid: int) -> Any: ...

    async def arm(self, sysid: int) -> Any: ...

    async def set_mode(self, sysid: int, mode: str) -> Any: ...

    async def takeoff(self, sysid: int, rel_alt_m: float) -> Any: ...

    async def set_current_item(self, sysid: int, seq: int) -> Any: ...

    def telemetry(self, sysid: int) -> Any: ...


def mission_over(view: Any, count: int) -> bool:
    """Whether the vehicle has reached the last item of its ``count``-item mission (or reports none)."""
    seq = view.mission_seq
    last = view.last_item_reached
    return seq is None or seq >= count - 1 or (last is not None and last >= count - 1)


def build_missions(
    mission: Mission,
    flows: np.ndarray,
    tracks: dict[int, DroneTrack],
    open_units: list[WorkUnit],
    available_wh: Sequence[float] | None,
) -> MissionPlan:
    """The per-drone missions for plan ``flows`` (m, n) from each drone's position now (its home until one is
    known); ``available_wh`` (n,) the energy each may spend (None: no energy limit)."""
    positions, airborne = [], []
    for drone in mission.drones:
        track = tracks[drone.sysid]
        if track.position is None:
            positions.append(drone.home)
            airborne.append(False)
        else:
            lat, lon, alt = track.position
            positions.append(GeoPoint(lat, lon, drone.home.alt))
            airborne.append(track.armed and alt > AIRBORNE_ALT_M)
    energy = None if available_wh is None else [float(w) if math.isfinite(w) else 0.0 for w in available_wh]
    return plan_missions(mission, flows, open_units, positions=positions, airborne=airborne, available_wh=energy)


class Flight:
    """Uploads and starts missions on the fleet (module docstring). ``attempts``: whole uploads per drone per
    cycle (the link retries packets itself); ``paused``: whether the station's clock is paused now."""

    def __init__(
        self, link: FleetLink, *, attempts: int, paused: Callable[[], bool], event: EventSink,
        now: Callable[[], float], log: Callable[[str], None] | None = None,
        start_settings: StartSettings | None = None,
    ) -> None:
        self.link = link
        self.attempts = attempts
        self.paused = paused
        self.event = event
        self.now = now
        self.log = log or (lambda _line: None)
        self.start_settings = start_settings or StartSettings()
        #: station seconds of HEARTBEAT silence after which an ArduPilot vehicle is not sent a mission
        self.silent_s = 10.0
        #: sysid → the ArduPilot start sequence under way for its latest mission
        self.starts: dict[int, ArduPilotStart] = {}

    def telemetry(self, sysid: int) -> Any | None:
        """The link's telemetry view of ``sysid``, or None if the vehicle was never heard."""
        try:
            return self.link.telemetry(sysid)
        except KeyError:
            return None

    async def fly(self, plan: MissionPlan, tracks: dict[int, DroneTrack]) -> list[UploadOutcome]:
        """Upload every drone's mission of ``plan`` concurrently and start them; send drones that got no work
        and have some of the station's home."""
        jobs = []
        given = set()
        for drone_mission in plan.missions:
            given.add(drone_mission.sysid)
            track = tracks[drone_mission.sysid]
            if not track.lost and not self._silent(track, drone_mission):
                jobs.append(self._upload(track, drone_mission))
        outcomes = list(await asyncio.gather(*jobs))
        await self.step_starts()  # the ArduPilot starts of this cycle's uploads: their first step, drone by drone
        idle = [t for t in tracks.values() if not t.lost and t.sysid not in given and t.seq_units]
        await asyncio.gather(*(self._send_home(t) for t in idle))
        return outcomes

    async def _upload(self, track: DroneTrack, drone_mission: DroneMission) -> UploadOutcome:
        """Upload one drone's mission, arm it if needed and start it — unless it is flying that same mission."""
        # the fields as they are (a frozen dataclass's own dict: asdict's deep copy cost 17–32 ms a 200-drone cycle)
        items = [MissionItem(**vars(item)) for item in drone_mission.items]
        started = time.perf_counter()
        error: str | None = None
        resent = 0
        for attempt in range(1, self.attempts + 1):
            try:
                result = await self.link.upload_mission(track.sysid, items)
                resent += int(getattr(result, "resent", 0))
                skipped = bool(getattr(result, "skipped", False))
                view = self.telemetry(track.sysid)
                track.new_mission(drone_mission.seq_units, replaced=not skipped)
                flying_it = skipped and view is not None and view.armed and not mission_over(view, len(items))
                if not flying_it and not self.paused():
                    if drone_mission.flavor == "ardupilot":
                        self._start_ardupilot(track.sysid, drone_mission)
                    else:
                        if view is not None and not view.armed:
                            await self.link.arm(track.sysid)
                        await self.link.start_mission(track.sysid)
                return UploadOutcome(track.sysid, len(items), True, attempt, time.perf_counter() - started,
                                     None, resent, skipped=skipped)
            except LinkError as failure:
                error = str(failure)
        return UploadOutcome(track.sysid, len(items), False, self.attempts, time.perf_counter() - started,
                             error, resent)

    def _silent(self, track: DroneTrack, drone_mission: DroneMission) -> bool:
        """An ArduPilot vehicle whose HEARTBEATs stopped more than ``silent_s`` ago (not lost yet) is not sent
        its mission: on a real-time fleet an upload to a dead vehicle holds the cycle for the link's timeouts."""
        silent = self.now() - track.last_heartbeat_t
        if drone_mission.flavor != "ardupilot" or silent <= self.silent_s:
            return False
        self.event(self.now(), "upload_skipped", track.sysid, {"silent_s": round(silent, 3)})
        return True

    def _start_ardupilot(self, sysid: int, drone_mission: DroneMission) -> None:
        """The ArduPilot start sequence for the mission just uploaded (instead of one still under way); its first
        step comes once every upload of the cycle is done."""
        units = drone_mission.units
        alt = units[0].altitude_m if units else AIRBORNE_ALT_M * 2

        def say(kind: str, detail: dict[str, Any]) -> None:
            self.event(self.now(), kind, sysid, detail)
            words = ", ".join(f"{k} {v}" for k, v in detail.items() if v not in (None, ""))
            said = kind.replace("_", " ") + (f": {words}" if words else "")
            self.log(f"t={self.now():7.1f} s  drone {sysid}: {said}")

        self.starts[sysid] = ArduPilotStart(
            self.link, sysid, takeoff_alt_m=alt, view=lambda: self.telemetry(sysid), say=say,
            settings=self.start_settings,
        )

    async def step_starts(self) -> None:
        """One step of every ArduPilot start sequence under way (the station calls it once per look), drone by
        drone in system-id order (what they tell the station comes in the same order every run)."""
        for sysid in sorted(self.starts):
            await self._step_start(sysid)

    async def _step_start(self, sysid: int) -> None:
        start = self.starts.get(sysid)
        if start is None or self.paused():
            return
        try:
            await start.step(self.now())
        except (StartFailed, LinkError) as failure:
            reason = failure.reason if isinstance(failure, StartFailed) else str(failure)
            self.starts.pop(sysid, None)
            start.say("start_failed", {"reason": reason})
            return
        if start.done:
            self.starts.pop(sysid, None)
            self.event(self.now(), "mission_started", sysid, {"how": start.how})

    def _cancel_start(self, sysid: int) -> None:
        self.starts.pop(sysid, None)

    async def stop(self) -> None:
        """Forget the start sequences still under way (the station is done)."""
        self.starts.clear()

    async def _send_home(self, track: DroneTrack) -> None:
        """A drone with no work this cycle: return to launch (best effort; its old work is re-planned)."""
        track.no_mission()
        self._cancel_start(track.sysid)
        if self.paused():
            return
        try:
            await self.link.command(track.sysid, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        except LinkError as failure:
            self.event(self.now(), "rtl_failed", track.sysid, {"error": str(failure)})
