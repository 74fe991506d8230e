"""The ground station's clock: real time (optionally a fleet's speedup), or a lockstep fleet's virtual time.

A :class:`TimeDriver` gives the station clock (``now()``, s) and lets time pass (``await advance(s)``):

- :class:`RealTimeDriver` — wall time as a fleet running ``speedup`` × faster than real time sees it; used by
  ``swarm-alloc gcs`` against real autopilots (speedup 1) or ``swarm-alloc sim --speedup K``.
- :class:`LockstepDriver` — the virtual time of a ``sitl_mock --lockstep`` fleet, which stands still until the
  station sends ``COMMAND_LONG`` ``MAV_CMD_USER_1`` (31010) with ``param1`` = seconds to advance; the whole
  fleet steps through them and the addressed vehicle acknowledges. Replays use it: deterministic, and as fast
  as the machine allows.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from pymavlink.dialects.v20.ardupilotmega import MAV_CMD_USER_1

from link import LinkError
from swarm_alloc.errors import InvalidArgumentError
from swarm_alloc.errors import LockstepError as LockstepError  # defined in errors; still importable from here
from swarm_alloc.errors import StationError as StationError

#: MAV_CMD_USER_1: the lockstep "advance virtual time by param1 seconds" command agreed with sitl_mock
MAV_CMD_ADVANCE: int = MAV_CMD_USER_1


#: every other advance request asks for (1 + this) × the span: distinct in param1's float32, and so small that
#: the fleet (which floors Σ param1 / dt) never takes an extra physics step in a mission
SPAN_BUMP = 2.0**-20


class TimeDriver(Protocol):
    """The station clock: ``now()`` in s, and ``await advance(s)`` to let ``s`` seconds of it pass."""

    def now(self) -> float: ...

    async def advance(self, seconds: float) -> None: ...


class RealTimeDriver:
    """Wall time, as a fleet running ``speedup`` × faster than real time sees it: now = speedup · elapsed."""

    def __init__(self, speedup: float = 1.0, monotonic: Callable[[], float] = time.monotonic) -> None:
        if not speedup > 0:
            raise InvalidArgumentError("speedup", "> 0", speedup)
        self.speedup = speedup
        self._monotonic = monotonic
        self._start = monotonic()

    def now(self) -> float:
        return (self._monotonic() - self._start) * self.speedup

    async def advance(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds) / self.speedup)


class _Commands(Protocol):
    async def command(self, sysid: int, command_id: int, *params: float) -> Any: ...


class LockstepDriver:
    """Virtual time of a ``sitl_mock --lockstep`` fleet.

    ``advance(s)`` sends ``MAV_CMD_USER_1`` (param1 = s) to one vehicle, the *clock master*; the whole fleet
    steps through s virtual seconds (emitting the telemetry due in them) and the master acknowledges. The
    master is the first of ``sysids`` not in ``avoid`` (vehicles a scripted fault will kill or black out: an
    advance addressed to a dead vehicle is not carried out) that still answers. Consecutive requests of the
    same span differ in the low bits of param1 (:data:`SPAN_BUMP`, ≪ one physics step over a mission): the fleet
    takes a request that repeats the previous one's sender and span with ``confirmation`` > 0 for a
    retransmission of it — which a re-send after a lost first datagram would look like.
    """

    def __init__(
        self, link: _Commands, sysids: Sequence[int], *, avoid: Sequence[int] = (), start: float = 0.0
    ) -> None:
        preferred = [s for s in sysids if s not in set(avoid)]
        self.order = preferred + [s for s in sysids if s not in preferred]
        self.link = link
        self.failed_masters: list[int] = []
        self.steps = 0
        self._now = float(start)

    def now(self) -> float:
        return self._now

    async def advance(self, seconds: float) -> None:
        if seconds <= 0:
            return
        span = float(seconds) * (1.0 + (SPAN_BUMP if self.steps % 2 else 0.0))
        while self.order:
            master = self.order[0]
            try:
                await self.link.command(master, MAV_CMD_ADVANCE, span)
            except LinkError:  # a timeout (dead, blacked out) or a refusal (not in lockstep)
                self.failed_masters.append(self.order.pop(0))
                continue
            self.steps += 1
            self._now += seconds
            return
        raise LockstepError(self.failed_masters)
