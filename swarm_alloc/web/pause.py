"""Pausing and resuming the fleet's missions from the console.

Pausing does two things: every drone flying a mission of this station is told to hold where it is
(``MAV_CMD_DO_PAUSE_CONTINUE`` param1 = 0, as PX4 and ArduPilot take it; a vehicle that refuses that command gets
``MAV_CMD_NAV_LOITER_UNLIM`` instead), and the station's clock stops being advanced (:class:`PausableDriver`),
so the station plans nothing new while paused. Resuming continues those drones' missions at their current item
(``MAV_CMD_DO_PAUSE_CONTINUE`` param1 = 1, or ``MAV_CMD_MISSION_START`` with first item 0 = "from the current
item") and lets the clock run again; a cycle whose decision period ran out during the pause ends at the next
step and is re-planned from the fleet's situation then.

Pauses and resumes are serialized: one runs to its end (every command answered or given up) before the next
starts, so a resume clicked while a pause is still commanding the drones continues exactly the drones that pause
held — the console never says "running" while drones hover, nor "paused" while they fly on.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as _dialect

#: MAV_CMD_DO_PAUSE_CONTINUE (param1: 0 = pause/hold, 1 = continue)
MAV_CMD_DO_PAUSE_CONTINUE = _dialect.MAV_CMD_DO_PAUSE_CONTINUE
#: MAV_CMD_NAV_LOITER_UNLIM (hold position; the fall-back pause)
MAV_CMD_NAV_LOITER_UNLIM = _dialect.MAV_CMD_NAV_LOITER_UNLIM
#: MAV_CMD_MISSION_START (param1 first item, 0 = the current one; the fall-back continue)
MAV_CMD_MISSION_START = _dialect.MAV_CMD_MISSION_START


class PausableDriver:
    """A station clock (``TimeDriver``) whose ``advance`` waits while paused; ``now`` is the wrapped clock's."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self._running = asyncio.Event()
        self._running.set()

    @property
    def paused(self) -> bool:
        return not self._running.is_set()

    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    def now(self) -> float:
        return float(self.inner.now())

    async def advance(self, seconds: float) -> None:
        await self._running.wait()
        await self.inner.advance(seconds)

    async def ahead(self, seconds: float) -> bool:
        # paused: nothing starts; the next advance waits for the resume, then makes the step
        return False if self.paused else bool(await self.inner.ahead(seconds))

    def __getattr__(self, name: str) -> Any:  # steps, failed_masters, … of the wrapped driver
        return getattr(self.inner, name)


@dataclass
class PauseResult:
    """What one pause or resume did: per drone, the command that took, the error of the last one tried, or why
    it was left alone (lost, no mission of this station, not airborne)."""

    paused: bool
    commanded: dict[int, str] = field(default_factory=dict)
    failed: dict[int, str] = field(default_factory=dict)
    skipped: dict[int, str] = field(default_factory=dict)

    def as_json(self) -> dict[str, Any]:
        return {"paused": self.paused, "commanded": self.commanded, "failed": self.failed, "skipped": self.skipped}


class FleetPause:
    """Pause and resume the missions of ``station``'s drones through its link (see the module docstring)."""

    def __init__(self, station: Any, driver: PausableDriver) -> None:
        self.station = station
        self.driver = driver
        self._held: list[int] = []
        self._turn = asyncio.Lock()  # one pause or resume at a time, in the order they were asked

    @property
    def changing(self) -> bool:
        """A pause or resume is under way (its commands are in flight)."""
        return self._turn.locked()

    @property
    def paused(self) -> bool:
        return self.driver.paused

    async def pause(self) -> PauseResult:
        """Hold every flying drone of this station's missions and stop the station's clock (already paused: no-op)."""
        async with self._turn:
            return await self._pause()

    async def resume(self) -> PauseResult:
        """Continue the drones the pause held and let the clock run again (not paused: no-op)."""
        async with self._turn:
            return await self._resume()

    async def _pause(self) -> PauseResult:
        if self.paused:
            return PauseResult(True)
        self.driver.pause()
        result = PauseResult(True)
        flying = []
        for track in self.station.tracks.values():
            if track.lost:
                result.skipped[track.sysid] = "lost"
            elif not track.seq_units:
                result.skipped[track.sysid] = "no mission of this station"
            elif not self._airborne(track.sysid):
                result.skipped[track.sysid] = "not airborne"
            else:
                flying.append(track.sysid)
        await asyncio.gather(*(self._send(s, result, (MAV_CMD_DO_PAUSE_CONTINUE, 0.0),
                                          (MAV_CMD_NAV_LOITER_UNLIM,)) for s in flying))
        self._held = [s for s in flying if s in result.commanded]
        return result

    def _airborne(self, sysid: int) -> bool:
        """Armed and above the ground as the link sees it now (the station's own view is as old as its last look
        at the fleet); a drone still on the ground is not held (it may disarm, and the next plan starts it)."""
        from swarm_alloc.planning.routes import AIRBORNE_ALT_M

        try:
            view = self.station.link.telemetry(sysid)
        except KeyError:
            return False
        return bool(view.armed) and (view.rel_alt_m or 0.0) > AIRBORNE_ALT_M

    async def _resume(self) -> PauseResult:
        if not self.paused:
            return PauseResult(False)
        result = PauseResult(False)
        held, self._held = self._held, []
        for sysid in list(held):
            if not self._airborne(sysid):
                held.remove(sysid)
                result.skipped[sysid] = "landed or disarmed while paused (the next plan starts it again)"
        await asyncio.gather(*(self._send(s, result, (MAV_CMD_DO_PAUSE_CONTINUE, 1.0),
                                          (MAV_CMD_MISSION_START, 0.0, 0.0)) for s in held))
        self.driver.resume()
        return result

    async def _send(self, sysid: int, result: PauseResult, first: tuple[float, ...],
                    fallback: tuple[float, ...]) -> None:
        from link import LinkError

        for command in (first, fallback):
            try:
                await self.station.link.command(sysid, int(command[0]), *command[1:])
            except LinkError as error:
                result.failed[sysid] = str(error)
                continue
            result.commanded[sysid] = _NAMES[int(command[0])] + (f"({command[1]:g})" if len(command) > 1 else "")
            result.failed.pop(sysid, None)
            return


_NAMES = {
    MAV_CMD_DO_PAUSE_CONTINUE: "DO_PAUSE_CONTINUE",
    MAV_CMD_NAV_LOITER_UNLIM: "NAV_LOITER_UNLIM",
    MAV_CMD_MISSION_START: "MISSION_START",
}
