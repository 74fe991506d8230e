"""A subscriber's events: the link's end (:class:`Subscription`, which ``GroundLink`` feeds) and the
subscriber's (:class:`EventStream`, an async iterator)."""

from __future__ import annotations

import asyncio
import collections
from collections.abc import Callable

from link.clock import Clock
from link.events import (
    Event,
    EventsDropped,
)

__all__ = ["EventStream", "Subscription"]


class Subscription:
    """The link's end of one subscriber's queue: ``GroundLink`` puts events in, its ``EventStream`` takes them.

    Holds at most ``maxlen`` events; beyond that the oldest go and ``dropped`` counts them.
    """

    __slots__ = ("closed", "dropped", "events", "maxlen", "wakeup")

    def __init__(self, maxlen: int) -> None:
        self.events: collections.deque[Event] = collections.deque()
        self.maxlen = maxlen
        self.dropped = 0
        self.wakeup = asyncio.Event()
        self.closed = False

    def put(self, event: Event) -> None:
        events = self.events
        if len(events) >= self.maxlen:
            events.popleft()
            self.dropped += 1
        events.append(event)
        self.wakeup.set()

    def end(self) -> None:
        """No more events: the stream ends once its queue is empty."""
        self.closed = True
        self.wakeup.set()


class EventStream:
    """An async iterator over the link's events from the moment it was made; ends when the link closes.

    A subscriber that falls more than ``maxlen`` events behind loses the oldest ones and gets one
    ``EventsDropped`` saying how many. Made by ``GroundLink.events()``.
    """

    def __init__(self, subscription: Subscription, clock: Clock, unsubscribe: Callable[[], None]) -> None:
        self._subscription = subscription
        self._clock = clock
        self._unsubscribe = unsubscribe

    def __aiter__(self) -> EventStream:
        return self

    async def __anext__(self) -> Event:
        sub = self._subscription
        while True:
            if sub.dropped:
                count, sub.dropped = sub.dropped, 0
                return EventsDropped(0, self._clock.now(), count)
            if sub.events:
                return sub.events.popleft()
            if sub.closed:
                raise StopAsyncIteration
            sub.wakeup.clear()
            await sub.wakeup.wait()

    def pending(self) -> list[Event]:
        """Take every event already queued, without waiting."""
        events = list(self._subscription.events)
        self._subscription.events.clear()
        return events

    def close(self) -> None:
        """Unsubscribe."""
        self._unsubscribe()
        self._subscription.end()

    def __enter__(self) -> EventStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
