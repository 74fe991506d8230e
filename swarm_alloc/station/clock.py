"""The ground station's clock: real time (optionally a fleet's speedup), or a lockstep fleet's virtual time.

A :class:`TimeDriver` gives the station clock (``now()``, s) and lets time pass (``await advance(s)``):

- :class:`RealTimeDriver` — wall time as a fleet running ``speedup`` × faster than real time sees it; used by
  ``swarm-alloc gcs`` against real autopilots (speedup 1) or ``swarm-alloc sim --speedup K``.
- :class:`LockstepDriver` — the virtual time of a ``sitl_mock --lockstep`` fleet, which stands still until the
  station sends ``COMMAND_LONG`` ``MAV_CMD_USER_1`` (31010) with ``param1`` = seconds to advance; the whole
  fleet steps through them and the addressed vehicle acknowledges. Replays use it: deterministic, and as fast
  as the machine allows.

In a replay the link's own timers (command and transfer timeouts, its heartbeat and liveness ticks) run on the
same virtual time: the link is given the driver's :class:`~link.clock.FakeClock`, which moves only with the
fleet (at each advance, just before the request goes out), and the station's link calls go through
:class:`PacedLink`. While they wait — for an answer lost on
the way, say — the driver lets virtual time pass (:meth:`LockstepDriver.paced`): first a barrier
(``MAV_CMD_USER_2``, 31011: the fleet answers everything sent before it, then acknowledges; no time passes) until
nothing more is said, then an advance of :data:`WAIT_STEP_S` of virtual time, over and over. So a timeout costs
no wall time, and what happens — which packets the fleet's seeded fault model loses, which the link re-sends —
depends on virtual time only: the same seed gives the same replay.

The station's loop steps ahead (:meth:`LockstepDriver.ahead`): once a step's report is in, the next advance goes
out at once, and the fleet makes that step on the other core while the station handles the report. The link
takes nothing in meanwhile (its input is paused until the station asks the fleet for something), so the station
acts on the report of the step before, one step of reaction time, whatever the speed of either side.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable, Sequence
from typing import Any, Protocol, TypeVar

from pymavlink.dialects.v20.ardupilotmega import MAV_CMD_USER_1, MAV_CMD_USER_2

from link import LinkError
from link.clock import FakeClock
from swarm_alloc.errors import InvalidArgumentError
from swarm_alloc.errors import LockstepError as LockstepError  # defined in errors; still importable from here
from swarm_alloc.errors import StationError as StationError

#: MAV_CMD_USER_1: the lockstep "advance virtual time by param1 seconds" command agreed with sitl_mock
MAV_CMD_ADVANCE: int = MAV_CMD_USER_1
#: MAV_CMD_USER_2: the lockstep barrier agreed with sitl_mock (answer all sent before it, then acknowledge)
MAV_CMD_SYNC: int = MAV_CMD_USER_2
#: virtual seconds one advance lets pass while link calls wait (a fifth of a second: a vehicle's re-request of
#: a lost upload item, or the link's 1.5 s timeout, is heard within one such step of when it falls due)
WAIT_STEP_S = 0.2
#: wall seconds the driver waits for the clock master's ACK before it takes the next vehicle (with virtual
#: timers the link's own re-sends of an advance never fall due: the fleet never loses one, only a dead or
#: blacked-out master does not answer)
MASTER_WALL_TIMEOUT_S = 5.0
#: event-loop turns at most that the driver lets the station's tasks run before it judges them all waiting
SETTLE_TURNS = 100

_T = TypeVar("_T")


#: every other advance request asks for (1 + this) × the span: distinct in param1's float32, and so small that
#: the fleet (which floors Σ param1 / dt) never takes an extra physics step in a mission
SPAN_BUMP = 2.0**-20


class TimeDriver(Protocol):
    """The station clock: ``now()`` in s, ``await advance(s)`` to let ``s`` seconds of it pass, and ``await
    ahead(s)`` to let the next ``s`` start passing while the station handles the last ones (a lockstep fleet
    steps meanwhile; the next ``advance(s)`` completes them; real time passes anyway: nothing to do)."""

    def now(self) -> float: ...

    async def advance(self, seconds: float) -> None: ...

    async def ahead(self, seconds: float) -> bool: ...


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

    async def ahead(self, seconds: float) -> bool:
        """Real time passes while the station works: nothing to start (False)."""
        return False


class _Commands(Protocol):
    async def command(self, sysid: int, command_id: int, *params: float) -> Any: ...


class _Input(Protocol):
    def pause_reading(self) -> None: ...

    def resume_reading(self) -> None: ...


class LockstepDriver:
    """Virtual time of a ``sitl_mock --lockstep`` fleet.

    ``advance(s)`` sends ``MAV_CMD_USER_1`` (param1 = s, param2 = a request id, new for each request) to one
    vehicle, the *clock master*; the whole fleet steps through s virtual seconds (emitting the telemetry due in
    them) and the master acknowledges. The master is the first of ``sysids`` not in ``avoid`` (vehicles a
    scripted fault will kill or black out: an advance addressed to a dead vehicle is not carried out) that still
    answers. Consecutive requests of the same span also differ in the low bits of param1 (:data:`SPAN_BUMP`,
    ≪ one physics step over a mission), for a fleet that tells retransmissions by sender and span.

    ``clock`` (a replay's): the link's :class:`~link.clock.FakeClock`; ``now()`` is its time, every advance moves
    it just before the request (running the link's timers that fell due), and :meth:`paced` lets virtual
    time pass while link calls wait; ``packets_out()`` then counts the packets the link has sent. The fleet runs
    with ``--virtual-timers``. A master that does not acknowledge within :data:`MASTER_WALL_TIMEOUT_S` wall
    seconds is given up. Without a clock the driver keeps its own time and the link times out by itself.
    """

    def __init__(
        self,
        link: _Commands,
        sysids: Sequence[int],
        *,
        avoid: Sequence[int] = (),
        start: float = 0.0,
        clock: FakeClock | None = None,
        packets_out: Callable[[], int] | None = None,
        link_input: _Input | None = None,
    ) -> None:
        preferred = [s for s in sysids if s not in set(avoid)]
        self.order = preferred + [s for s in sysids if s not in preferred]
        self.link = link
        self.failed_masters: list[int] = []
        #: advances acknowledged (the station's steps and the waits' steps)
        self.steps = 0
        #: of them, advances made while link calls waited, and advances started ahead; barriers asked for
        self.wait_steps = 0
        self.steps_ahead = 0
        self.barriers = 0
        self.clock = clock
        if clock is not None and packets_out is None:
            raise InvalidArgumentError("packets_out", "a packet counter with a clock", None)
        self._packets_out = packets_out or (lambda: 0)
        self._now = float(start) if clock is None else clock.now()
        self._lock = asyncio.Lock()  # one request to the master at a time
        self._waiting: set[asyncio.Future[Any]] = set()
        self._pump: asyncio.Task[None] | None = None
        self._idle = asyncio.Event()  # set while no request to the master is in flight
        self._idle.set()
        self._input = link_input if clock is not None else None
        #: the advance started by :meth:`ahead` and not completed by :meth:`advance` yet: its span (s), its task
        self._ahead: tuple[float, asyncio.Task[None]] | None = None
        self._reading = asyncio.Event()  # set while the link takes its input in (cleared by ahead)
        self._reading.set()

    def now(self) -> float:
        return self._now if self.clock is None else self.clock.now()

    async def advance(self, seconds: float) -> None:
        """Let ``seconds`` pass: returns once the fleet has stepped through them and all it reported is in. An
        advance started by :meth:`ahead` is completed instead (it must be of the same span)."""
        if self._ahead is not None:
            started, step = self._ahead
            self._ahead = None
            self._resume_input()
            await step
            if abs(seconds - started) > 1e-9:  # (refused once that step is in: the driver goes on)
                raise InvalidArgumentError("seconds", f"the span of the advance started ahead ({started} s)", seconds)
            return
        if seconds <= 0:
            return
        async with self._lock:
            await self._advance(seconds)

    async def ahead(self, seconds: float) -> bool:
        """Start the next advance of ``seconds`` now, and return as soon as its request is out: the fleet steps
        through them while the station handles what it heard before (on the other core). ``now()`` is already
        the time after the span. The link takes nothing in until the next :meth:`advance` (which completes this
        one), barrier or paced call, so what the station reads until then is what the fleet said before the span,
        whatever the fleet's speed; and whatever the station sends meanwhile reaches the fleet after the span.

        So the station acts at each step on the fleet's report of the step before — a reaction time of one step,
        the same at every speed. Nothing happens (the next advance makes the step) without a clock and a link
        input to pause, or while another request to the fleet is in flight; returns whether the step started."""
        if self._input is None or self.clock is None or seconds <= 0 or self._ahead is not None or self._lock.locked():
            return False
        if not self.order:
            raise LockstepError(self.failed_masters)
        await self._lock.acquire()
        self._input.pause_reading()
        self._reading.clear()
        span = self._span(seconds)
        self.clock.advance(seconds)
        await self._settle()
        self._idle.clear()
        request = asyncio.ensure_future(self.link.command(self.order[0], MAV_CMD_ADVANCE, span, float(self.steps + 1)))
        request.add_done_callback(_retrieved)  # its failure is the step's (below), not an unhandled one
        step = asyncio.create_task(self._step_ahead(request, span), name="lockstep ahead")
        step.add_done_callback(_retrieved)  # a run that ends by another error never takes this step in
        self._ahead = (seconds, step)
        self.steps_ahead += 1
        await self._settle()  # the request goes out; its acknowledgement waits with the rest of the input
        return True

    async def _step_ahead(self, request: asyncio.Future[Any], span: float) -> None:
        """The advance :meth:`ahead` started (it holds the lock): once the link reads again, the master's
        acknowledgement — or, from a master that died meanwhile, none, and the next master is asked."""
        try:
            try:
                await self._reading.wait()
                await asyncio.wait_for(asyncio.shield(request), MASTER_WALL_TIMEOUT_S)
            except (TimeoutError, LinkError):
                self.failed_masters.append(self.order.pop(0))
                await self._request(MAV_CMD_ADVANCE, span, float(self.steps + 1))
            self.steps += 1
        finally:
            request.cancel()  # (done by now, unless the run is being cancelled)
            self._idle.set()
            self._lock.release()

    def _resume_input(self) -> None:
        if self._input is not None and not self._reading.is_set():
            self._input.resume_reading()
            self._reading.set()

    async def sync(self) -> None:
        """A barrier: returns once the fleet has answered everything sent before it (no virtual time passes)."""
        self._resume_input()
        async with self._lock:
            await self._to_master(MAV_CMD_SYNC)
            self.barriers += 1

    def _span(self, seconds: float) -> float:
        """param1 of the next advance request (module docstring: :data:`SPAN_BUMP`)."""
        return float(seconds) * (1.0 + (SPAN_BUMP if self.steps % 2 else 0.0))

    async def _advance(self, seconds: float) -> None:
        span = self._span(seconds)
        if self.clock is not None:
            # the clock moves first, and what its timers set off is sent before the request: whatever the station
            # sends while the fleet steps reads the new time and reaches the fleet after the span, however the
            # answers and the acknowledgement interleave with the station's tasks
            self.clock.advance(seconds)
            await self._settle()
        await self._to_master(MAV_CMD_ADVANCE, span, float(self.steps + 1))
        self.steps += 1
        if self.clock is None:
            self._now += seconds

    async def _to_master(self, command: int, *params: float) -> None:
        self._idle.clear()
        try:
            await self._request(command, *params)
        finally:
            self._idle.set()

    async def _request(self, command: int, *params: float) -> None:
        while self.order:
            master = self.order[0]
            try:
                if self.clock is None:
                    await self.link.command(master, command, *params)
                else:
                    await asyncio.wait_for(self.link.command(master, command, *params), MASTER_WALL_TIMEOUT_S)
            except (TimeoutError, LinkError):  # a timeout (dead, blacked out) or a refusal (not lockstep)
                self.failed_masters.append(self.order.pop(0))
                continue
            return
        raise LockstepError(self.failed_masters)

    # -- virtual time while link calls wait ----------------------------------------------------------------

    async def paced(self, call: Awaitable[_T]) -> _T:
        """Await a link call; while it and the other paced calls wait, virtual time passes in steps of
        :data:`WAIT_STEP_S` — once a barrier shows that the fleet and the station have nothing more to say.
        Without a clock: just ``await call``. Raises what the call raises (or ``LockstepError``)."""
        if self.clock is None:
            return await call
        self._resume_input()  # its answers come after the step started ahead, if one is
        task = asyncio.ensure_future(call)
        self._waiting.add(task)
        try:
            while not task.done():
                if self._pump is None or self._pump.done():
                    if self._pump is not None and not self._pump.cancelled():
                        self._pump.result()  # re-raises what stopped it (no master left)
                    self._pump = asyncio.create_task(self._let_time_pass(), name="lockstep waits")
                await asyncio.wait({task, self._pump}, return_when=asyncio.FIRST_COMPLETED)
            # an answer that came amid an advance's burst: the caller goes on once the whole burst is in (so
            # what it reads of the link's telemetry next does not depend on how fast the burst arrives)
            await self._idle.wait()
            return task.result()
        except BaseException:
            task.cancel()
            raise
        finally:
            self._waiting.discard(task)

    async def _let_time_pass(self) -> None:
        """While paced calls wait: barriers until a whole one passes with nothing sent by the station, then one
        step of virtual time (the link's timers due in it run: its re-sends go out), and again."""
        while self._still_waiting():
            before = self._packets_out()
            await self.sync()
            await self._settle()
            if not self._still_waiting():
                return
            if self._packets_out() != before + 1:  # more than the barrier was sent: the exchange goes on
                continue
            async with self._lock:
                await self._advance(WAIT_STEP_S)
            self.wait_steps += 1
            await self._settle()

    def _still_waiting(self) -> bool:
        return any(not task.done() for task in self._waiting)

    @staticmethod
    async def _settle() -> None:
        """Let every task that can run, run (until the event loop has nothing ready, at most SETTLE_TURNS turns):
        what the answers just received set off is sent before the driver looks."""
        ready = getattr(asyncio.get_running_loop(), "_ready", None)  # CPython's queue of callbacks to run
        for _ in range(SETTLE_TURNS):
            await asyncio.sleep(0)
            if ready is not None and not ready:
                return


def _retrieved(future: asyncio.Future[Any]) -> None:
    """Mark a future's exception as seen (what it raised is handled where it is awaited)."""
    if not future.cancelled():
        future.exception()


class PacedLink:
    """The station's view of a replay's ``GroundLink``: every call that waits for the fleet goes through
    :meth:`LockstepDriver.paced` (virtual time passes while it waits); the rest is the link's own."""

    def __init__(self, link: Any, driver: LockstepDriver) -> None:
        self.link = link
        self.driver = driver

    async def command(self, sysid: int, command_id: int, *params: float) -> Any:
        return await self.driver.paced(self.link.command(sysid, command_id, *params))

    async def upload_mission(self, sysid: int, items: Sequence[Any], mission_type: int = 0) -> Any:
        return await self.driver.paced(self.link.upload_mission(sysid, items, mission_type))

    async def start_mission(self, sysid: int) -> Any:
        return await self.driver.paced(self.link.start_mission(sysid))

    async def arm(self, sysid: int) -> Any:
        return await self.driver.paced(self.link.arm(sysid))

    async def set_mode(self, sysid: int, mode: str) -> Any:
        return await self.driver.paced(self.link.set_mode(sysid, mode))

    async def takeoff(self, sysid: int, rel_alt_m: float) -> Any:
        return await self.driver.paced(self.link.takeoff(sysid, rel_alt_m))

    async def set_current_item(self, sysid: int, seq: int) -> Any:
        return await self.driver.paced(self.link.set_current_item(sysid, seq))

    def telemetry(self, sysid: int) -> Any:
        return self.link.telemetry(sysid)

    def __getattr__(self, name: str) -> Any:
        attribute = getattr(self.link, name)
        if not asyncio.iscoroutinefunction(attribute):
            return attribute

        async def paced(*args: Any, **kwargs: Any) -> Any:
            return await self.driver.paced(attribute(*args, **kwargs))

        return paced
