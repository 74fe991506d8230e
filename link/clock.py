"""Time behind an interface: the link and its state machines read monotonic seconds from a ``Clock``."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """A source of monotonic time in seconds (any origin; only differences matter)."""

    def now(self) -> float:
        """The current monotonic time, s."""
        ...


class MonotonicClock:
    """The system's monotonic clock (``time.monotonic``)."""

    def now(self) -> float:
        return time.monotonic()


class FakeClock:
    """A clock that moves only when told to: for tests that drive timeouts without waiting.

    >>> clock = FakeClock(10.0)
    >>> clock.advance(1.5)
    11.5
    """

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)

    def now(self) -> float:
        return self._now

    def advance(self, seconds: float) -> float:
        """Move the clock forward by ``seconds`` (≥ 0) and return the new time, s."""
        if seconds < 0:
            raise ValueError(f"a clock cannot go back: advance({seconds})")
        self._now += seconds
        return self._now

    def set(self, now: float) -> None:
        """Jump to ``now`` (not earlier than the current time), s."""
        if now < self._now:
            raise ValueError(f"a clock cannot go back: set({now}) < {self._now}")
        self._now = float(now)
