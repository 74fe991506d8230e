"""Time behind an interface: the link, its timers and its state machines read monotonic seconds from a ``Clock``.

A ``Clock`` tells the time (``now()``) and runs a callback at a time of its own (``call_at(when, callback)``,
returning a ``Timer`` to ``cancel()``). ``GroundLink`` takes every time it needs from its clock: the 1 Hz
heartbeat, liveness, the deadlines of mission transfers and commands, ``wait_vehicle``'s timeout.
``MonotonicClock`` (the default) is the system's monotonic clock with the running asyncio loop's timers;
``FakeClock`` stands still until a test moves it, and then runs every timer that fell due on the way, in order,
each at its own time — so a test checks 5 s of heartbeats and timeouts without waiting 5 s.
"""

from __future__ import annotations

import asyncio
import heapq
import time
from collections.abc import Callable
from typing import Protocol

from link.errors import TimeWentBack

__all__ = ["Clock", "FakeClock", "MonotonicClock", "Timer"]


class Timer(Protocol):
    """A callback a ``Clock`` will run; ``cancel()`` before it ran means it never runs."""

    def cancel(self) -> None: ...


class Clock(Protocol):
    """A source of monotonic time in seconds (any origin; only differences matter), and timers on it."""

    def now(self) -> float:
        """The current monotonic time, s."""
        ...

    def call_at(self, when: float, callback: Callable[[], None]) -> Timer:
        """Run ``callback()`` once, when this clock reaches ``when`` (s; a time already past: as soon as it can)."""
        ...


class MonotonicClock:
    """The system's monotonic clock (``time.monotonic``); its timers are the running asyncio loop's."""

    #: the current monotonic time, s: ``time.monotonic`` itself (no wrapper call on the receive path)
    now = staticmethod(time.monotonic)

    def call_at(self, when: float, callback: Callable[[], None]) -> asyncio.TimerHandle:
        """``loop.call_later`` to ``when`` on this clock (needs a running loop)."""
        return asyncio.get_running_loop().call_later(max(when - time.monotonic(), 0.0), callback)


class FakeTimer:
    """A timer of a ``FakeClock``: ``when`` it is due, s."""

    __slots__ = ("_callback", "cancelled", "when")

    def __init__(self, when: float, callback: Callable[[], None]) -> None:
        self.when = when
        self._callback = callback
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True

    def fire(self) -> None:
        if not self.cancelled:
            self.cancelled = True  # a timer runs once
            self._callback()


class FakeClock:
    """A clock that moves only when told to: for tests that drive timeouts without waiting.

    ``advance`` and ``set`` run, before they return, every timer due by the new time, in the order of their
    times (ties: in the order they were made), with the clock reading each timer's own time while it runs;
    timers that those callbacks make run too if they fall due in the same move. A callback's exception goes
    to the caller of ``advance``/``set``, the clock stopped at that timer's time. A timer made for a time
    already reached runs at the next move (``advance(0)`` will do).

    >>> clock = FakeClock(10.0)
    >>> fired = []
    >>> timer = clock.call_at(11.0, lambda: fired.append(clock.now()))
    >>> clock.advance(1.5), fired
    (11.5, [11.0])
    """

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)
        self._timers: list[tuple[float, int, FakeTimer]] = []
        self._made = 0

    def now(self) -> float:
        return self._now

    def call_at(self, when: float, callback: Callable[[], None]) -> FakeTimer:
        timer = FakeTimer(float(when), callback)
        heapq.heappush(self._timers, (timer.when, self._made, timer))
        self._made += 1
        return timer

    def next_timer(self) -> float | None:
        """When the earliest timer not cancelled is due (s), or None if there is none."""
        while self._timers and self._timers[0][2].cancelled:
            heapq.heappop(self._timers)
        return self._timers[0][0] if self._timers else None

    def advance(self, seconds: float) -> float:
        """Move the clock forward by ``seconds`` (≥ 0), running the timers due, and return the new time, s."""
        if seconds < 0:
            raise TimeWentBack(self._now, self._now + seconds)
        self._run_until(self._now + seconds)
        return self._now

    def set(self, now: float) -> None:
        """Jump to ``now`` (not earlier than the current time), running the timers due, s."""
        if now < self._now:
            raise TimeWentBack(self._now, now)
        self._run_until(float(now))

    def _run_until(self, end: float) -> None:
        timers = self._timers
        while timers and timers[0][0] <= end:
            when, _, timer = heapq.heappop(timers)
            if timer.cancelled:
                continue
            self._now = max(self._now, when)
            timer.fire()
        self._now = end
