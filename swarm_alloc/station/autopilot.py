"""Starting an uploaded mission on an ArduPilot (ArduCopter) vehicle.

A PX4 vehicle flies its mission on arm + MISSION_START. ArduCopter does not: it arms only once its pre-arm
checks pass (≈ 40 s of simulated time after boot on SITL, "PreArm: Need Position Estimate" until the EKF uses
GPS), and an armed copter that has not taken off disarms itself about 2 s later. :class:`ArduPilotStart` is the
sequence a ground station flies it with::

    on the ground   GUIDED → arm (refused: the vehicle's reason is told once, and the arm retried every
                    ``retry_s``) → NAV_TAKEOFF at once → airborne (a disarm after the arming was seen is
                    noticed, and the arm starts over) → item 1 current → MISSION_START (AUTO)
    in the air      item 1 current → MISSION_START (AUTO): the new mission from its first item

ArduPilot's item 0 is home: the first item flown is 1. A vehicle that refuses GUIDED (an ArduPilot without that
mode) is started as PX4 is: arm, MISSION_START.

No timers and no waiting of its own: the station calls :meth:`ArduPilotStart.step` once per look at the fleet
with its clock's time, and each step sends what is due then and returns. So a lockstep replay stays repeatable
(every command is sent at a step, answered before virtual time moves on) and a real-time fleet is looked at
every ``StationSettings.step_s``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from link import CommandRejected
from swarm_alloc.errors import StartFailed

#: the first item ArduPilot flies (item 0 is home)
FIRST_ITEM = 1


class StartLink(Protocol):
    """The part of ``link.GroundLink`` the start sequence uses."""

    async def set_mode(self, sysid: int, mode: str) -> Any: ...

    async def arm(self, sysid: int) -> Any: ...

    async def takeoff(self, sysid: int, rel_alt_m: float) -> Any: ...

    async def set_current_item(self, sysid: int, seq: int) -> Any: ...

    async def start_mission(self, sysid: int) -> Any: ...


@dataclass(frozen=True)
class StartSettings:
    """``patience_s``: station seconds to keep trying before giving up; ``retry_s``: station seconds between two
    refused arms; ``airborne_m``: height above home that counts as taken off; ``climb_s``: station seconds a
    takeoff may take to get there before the arm is tried again."""

    patience_s: float = 180.0
    retry_s: float = 2.0
    airborne_m: float = 1.5
    climb_s: float = 30.0


#: (kind, detail) → the station's event sink and log
Say = Callable[[str, dict[str, Any]], None]


class ArduPilotStart:
    """One drone's start sequence for the mission just uploaded (module docstring). ``view()``: the vehicle's
    telemetry now (or None); ``say``: tells the station what happened (``arm_refused``, ``takeoff_refused``,
    ``disarmed_before_takeoff``, ``takeoff_stalled``). Step it until :attr:`done`; :attr:`how` then says how it
    started (``"in the air"``, ``"took off"``, ``"armed and started"``); a failure raises :class:`StartFailed`."""

    def __init__(
        self, link: StartLink, sysid: int, *, takeoff_alt_m: float, view: Callable[[], Any | None], say: Say,
        settings: StartSettings | None = None,
    ) -> None:
        self.link = link
        self.sysid = sysid
        self.takeoff_alt_m = takeoff_alt_m
        self.view = view
        self.say = say
        self.settings = settings or StartSettings()
        self.state = "begin"
        self.how: str | None = None
        self._deadline = math.inf
        self._next_arm = -math.inf
        self._climb_until = math.inf
        self._seen_armed = False
        self._told: str | None = None

    @property
    def done(self) -> bool:
        return self.how is not None

    async def step(self, now: float) -> None:
        """Send what is due at station time ``now`` (module docstring)."""
        s = self.settings
        if self.state == "begin":
            self._deadline = now + s.patience_s
            if self._airborne():
                await self._fly_from_first("in the air")
                return
            try:
                await self.link.set_mode(self.sysid, "GUIDED")
                self.state = "arm"
            except CommandRejected:
                self.state = "arm, no guided"
        if self.state in ("arm", "arm, no guided"):
            if now < self._next_arm:
                return
            if not await self._arm(now):
                return
            if self.state == "arm, no guided":
                await self.link.start_mission(self.sysid)  # a vehicle without GUIDED flies its mission as PX4 does
                self.how = "armed and started"
                return
            try:
                await self.link.takeoff(self.sysid, self.takeoff_alt_m)
            except CommandRejected as refusal:
                self.say("takeoff_refused", {"error": str(refusal), "text": self._text()})
                self._next_arm = now + s.retry_s
                self._check_patience(now, "takeoff refused")
                return
            self.state = "climb"
            current = self.view()  # right after the arm's ACK the telemetry may not show it armed yet
            self._seen_armed = bool(current is not None and current.armed)
            self._climb_until = now + s.climb_s
            return
        if self.state == "climb":
            current = self.view()
            if self._airborne():
                await self._fly_from_first("took off")
                return
            if current is not None and current.armed:
                self._seen_armed = True
            elif current is not None and self._seen_armed:
                self.say("disarmed_before_takeoff", {"text": self._text()})
                self._again(now, "disarmed before takeoff")
            elif now >= self._climb_until:
                self.say("takeoff_stalled", {"text": self._text()})
                self._again(now, "the takeoff stalled")

    def _again(self, now: float, what: str) -> None:
        self._check_patience(now, what)
        self.state = "arm"
        self._next_arm = now

    async def _arm(self, now: float) -> bool:
        """Arm (True when armed); a refusal's reason is told once per new reason."""
        current = self.view()
        if current is not None and current.armed:
            return True
        try:
            await self.link.arm(self.sysid)
            return True
        except CommandRejected as refusal:
            reason = self._text() or str(refusal)
            if reason != self._told:
                self._told = reason
                self.say("arm_refused", {"reason": reason})
            self._next_arm = now + self.settings.retry_s
            self._check_patience(now, f"arming refused: {reason}")
            return False

    def _check_patience(self, now: float, what: str) -> None:
        if now >= self._deadline:
            raise StartFailed(self.sysid, what)

    async def _fly_from_first(self, how: str) -> None:
        """Item 1 current, then MISSION_START (ArduCopter switches to AUTO and flies it)."""
        await self.link.set_current_item(self.sysid, FIRST_ITEM)
        await self.link.start_mission(self.sysid)
        self.how = how

    def _airborne(self) -> bool:
        view = self.view()
        if view is None or not view.armed or view.rel_alt_m is None:
            return False
        return bool(math.isfinite(view.rel_alt_m) and view.rel_alt_m >= self.settings.airborne_m)

    def _text(self) -> str:
        """The vehicle's latest warning (STATUSTEXT of severity WARNING or worse), or ''."""
        view = self.view()
        text = getattr(view, "warning_text", None) if view is not None else None
        return str(text) if text else ""


__all__ = ["FIRST_ITEM", "ArduPilotStart", "StartLink", "StartSettings"]
