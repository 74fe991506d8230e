"""Starting an uploaded mission on an ArduPilot (ArduCopter) vehicle.

A PX4 vehicle flies its mission on arm + MISSION_START. ArduCopter does not: it arms only once its pre-arm
checks pass (≈ 40 s of simulated time after boot on SITL, "PreArm: Need Position Estimate" until the EKF uses
GPS), and an armed copter that has not taken off disarms itself about 2 s later. :func:`start_ardupilot` runs
the sequence a ground station flies it with::

    on the ground   GUIDED → arm (refused: the vehicle's reason is told, and the arm retried every
                    ``retry_s``) → NAV_TAKEOFF at once → airborne (a disarm before that is noticed, and the
                    sequence starts over) → first item → MISSION_START (AUTO)
    in the air      first item → MISSION_START (AUTO): the new mission from its first item

ArduPilot's item 0 is home: the first item flown is 1. A vehicle that refuses GUIDED (``sitl_mock``'s ArduPilot
flavor has no such mode) is started as PX4 is: arm, MISSION_START. Times are the station's clock (``now``);
the waits poll the vehicle's telemetry every ``poll_s`` of wall time, so the sequence is a task of its own that
the station runs beside its cycle.
"""

from __future__ import annotations

import asyncio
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
    takeoff may take to reach it; ``poll_s``: wall seconds between two looks at the telemetry."""

    patience_s: float = 180.0
    retry_s: float = 2.0
    airborne_m: float = 1.5
    climb_s: float = 30.0
    poll_s: float = 0.05


#: (kind, detail) → the station's event sink and log
Say = Callable[[str, dict[str, Any]], None]


async def start_ardupilot(
    link: StartLink,
    sysid: int,
    *,
    takeoff_alt_m: float,
    view: Callable[[], Any | None],
    now: Callable[[], float],
    say: Say,
    settings: StartSettings | None = None,
) -> str:
    """Start the mission just uploaded to ArduPilot vehicle ``sysid`` (module docstring); returns how
    (``"in the air"``, ``"took off"``, ``"armed and started"``). Raises :class:`StartFailed` after
    ``patience_s``, or at once when the vehicle refuses the mission start itself."""
    s = settings or StartSettings()
    if _airborne(view(), s):
        await _fly_from_first(link, sysid)
        return "in the air"
    deadline = now() + s.patience_s
    try:
        await link.set_mode(sysid, "GUIDED")
    except CommandRejected:
        await _arm_until(link, sysid, view, now, say, deadline, s)
        await link.start_mission(sysid)  # a vehicle without GUIDED flies its mission as PX4 does
        return "armed and started"
    while True:
        await _arm_until(link, sysid, view, now, say, deadline, s)
        try:
            await link.takeoff(sysid, takeoff_alt_m)
        except CommandRejected as refusal:
            say("takeoff_refused", {"error": str(refusal), "text": _text(view())})
            await _pause(now, s.retry_s, deadline, s)
            continue
        outcome = await _climb(view, now, s, min(deadline, now() + s.climb_s))
        if outcome == "airborne":
            break
        say("disarmed_before_takeoff" if outcome == "disarmed" else "takeoff_stalled", {"text": _text(view())})
        if now() >= deadline:
            raise StartFailed(sysid, outcome)
    await _fly_from_first(link, sysid)
    return "took off"


async def _fly_from_first(link: StartLink, sysid: int) -> None:
    """Item 1 current, then MISSION_START (ArduCopter switches to AUTO and flies it)."""
    await link.set_current_item(sysid, FIRST_ITEM)
    await link.start_mission(sysid)


async def _arm_until(
    link: StartLink, sysid: int, view: Callable[[], Any | None], now: Callable[[], float], say: Say,
    deadline: float, s: StartSettings,
) -> None:
    """Arm, retrying while refused; each new reason the vehicle gives is told once."""
    told: str | None = None
    while True:
        current = view()
        if current is not None and current.armed:
            return
        try:
            await link.arm(sysid)
            return
        except CommandRejected as refusal:
            reason = _text(view()) or str(refusal)
            if reason != told:
                told = reason
                say("arm_refused", {"reason": reason})
            if now() >= deadline:
                raise StartFailed(sysid, f"arming refused: {reason}") from None
        await _pause(now, s.retry_s, deadline, s)


async def _climb(view: Callable[[], Any | None], now: Callable[[], float], s: StartSettings, until: float) -> str:
    """Wait for the takeoff: ``"airborne"``, ``"disarmed"`` (it was seen armed, then disarmed on the ground) or
    ``"stalled"``. The telemetry shows the arming with the vehicle's next HEARTBEAT: until then a disarmed view
    is the old news, not a disarm."""
    seen_armed = False
    while True:
        current = view()
        if _airborne(current, s):
            return "airborne"
        if current is not None:
            if current.armed:
                seen_armed = True
            elif seen_armed:
                return "disarmed"
        if now() >= until:
            return "stalled"
        await asyncio.sleep(s.poll_s)


async def _pause(now: Callable[[], float], seconds: float, deadline: float, s: StartSettings) -> None:
    """Wait ``seconds`` of station time (not past ``deadline``)."""
    until = min(deadline, now() + seconds)
    while now() < until:
        await asyncio.sleep(s.poll_s)


def _airborne(view: Any | None, s: StartSettings) -> bool:
    if view is None or not view.armed or view.rel_alt_m is None:
        return False
    return bool(math.isfinite(view.rel_alt_m) and view.rel_alt_m >= s.airborne_m)


def _text(view: Any | None) -> str:
    """The vehicle's latest warning (STATUSTEXT of severity WARNING or worse), or ''."""
    text = getattr(view, "warning_text", None) if view is not None else None
    return str(text) if text else ""


__all__ = ["FIRST_ITEM", "StartFailed", "StartLink", "StartSettings", "start_ardupilot"]

