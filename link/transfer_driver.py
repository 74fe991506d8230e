"""One transfer's driver: runs a no-I/O state machine (:mod:`link.mission_transfer`) on the link's clock, sends
what it asks through the link, and resolves a future when it is done. ``GroundLink`` owns the drivers."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Protocol

from link.clock import Clock, Timer
from link.codec import Message
from link.errors import (
    LinkError,
)
from link.mission_transfer import (
    Step,
)

__all__ = ["MIN_TIMER_S", "TransferDriver", "TransferMachine"]


#: the shortest timer a driver arms (s): a deadline already due fires this soon instead of at once
MIN_TIMER_S = 0.005


class TransferMachine(Protocol):
    """What :class:`TransferDriver` runs: one of :mod:`link.mission_transfer`'s state machines. A machine that is
    ``done`` asks for no deadline (its Steps have ``deadline`` None): the driver asks ``done`` only then."""

    error: LinkError | None

    @property
    def done(self) -> bool: ...

    def start(self, now: float) -> Step: ...

    def handle(self, message: Message, now: float) -> Step: ...

    def poll(self, now: float) -> Step: ...

    def cancel(self, now: float) -> Step: ...


class TransferDriver:
    """Runs one state machine: sends what it asks (``send(sysid, message)``), wakes it at its deadline on
    ``clock``, resolves ``future`` when done. Its owner, ``GroundLink``, hands it those two."""

    def __init__(
        self, machine: TransferMachine, sysid: int, clock: Clock, send: Callable[[int, Message], None]
    ) -> None:
        self.machine = machine
        self.sysid = sysid
        self.clock = clock
        self._send = send
        self.future: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._timer: Timer | None = None
        self._deadline: float | None = None

    def apply(self, step: Step) -> None:
        send, sysid = self._send, self.sysid
        for message in step.send:
            send(sysid, message)
        deadline = step.deadline
        if deadline is None:  # a finished machine asks for no deadline: only then can it be done
            self.stop()
            self._deadline = None
            if self.machine.done and not self.future.done():
                self.future.set_result(None)
        elif self._timer is None or self._deadline is None or deadline < self._deadline:
            # a later deadline keeps the armed timer: it fires early, polls, and re-arms (no churn per packet)
            if self._timer is not None:
                self._timer.cancel()
            self._deadline = deadline
            self._timer = self.clock.call_at(max(deadline, self.clock.now() + MIN_TIMER_S), self._on_timer)

    def _on_timer(self) -> None:
        self._timer = None
        self._deadline = None
        self.apply(self.machine.poll(self.clock.now()))

    def feed(self, message: Message, now: float) -> None:
        self.apply(self.machine.handle(message, now))

    def cancel(self) -> None:
        if not self.machine.done:
            self.apply(self.machine.cancel(self.clock.now()))

    def fail(self, error: LinkError) -> None:
        self.stop()
        if not self.future.done():
            self.future.set_exception(error)

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
