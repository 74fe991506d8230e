"""A seeded fault model for one direction of one vehicle's link: each packet's fate (drop, duplicate, hold
back, delay) is decided by the link's own numpy Generator, three draws per packet whatever happens.

Two streams per link: wall-paced traffic (``periodic``: a ground station's HEARTBEAT and TIMESYNC, and the
answers to them) draws from its own Generator, so it cannot shift the fate of the requests and telemetry that
matter for a deterministic lockstep replay: the fate of the n-th non-periodic packet depends only on the seed,
the vehicle, the direction and n.

Delays are wall time (the link is real UDP); a reordered packet is held ``REORDER_HOLD_S`` (or twice the
delay, whichever is longer) so that the packets after it overtake it. On virtual time (``virtual``, a lockstep
fleet with virtual timers) the same times order the held packets, and all of them leave at the next advance or
barrier.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl_mock.scenario import LinkFaults

#: minimum hold of a reordered packet, wall s
REORDER_HOLD_S = 0.02
#: stream ids of the link Generators (third element of their seed); periodic traffic uses id + 10
STREAM_UPLINK = 2
STREAM_DOWNLINK = 3
PERIODIC_OFFSET = 10


@dataclass
class LinkCounters:
    passed: int = 0
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0
    blackout: int = 0


class FaultyLink:
    """Decides the fate of packets; :meth:`submit` returns what goes through now, :meth:`due` what is released."""

    def __init__(self, faults: LinkFaults, seed: int, sysid: int, stream: int, *, virtual: bool = False) -> None:
        """``virtual``: a lockstep fleet's link on virtual time — every packet that passes is held until the next
        advance or barrier takes everything out (:meth:`release_all`), whatever its delay."""
        self.faults = faults
        self.virtual = virtual
        self.rng = np.random.default_rng([seed, sysid, stream])
        self.rng_periodic = np.random.default_rng([seed, sysid, stream + PERIODIC_OFFSET])
        self.counters = LinkCounters()
        self.periodic_counters = LinkCounters()
        self._queue: list[tuple[float, int, Any]] = []
        self._order = 0

    def submit(self, packet: Any, now: float, periodic: bool = False) -> list[Any]:
        """Pass one packet through the link at wall time ``now``; the packets to deliver right away, in order."""
        faults = self.faults
        counters = self.periodic_counters if periodic else self.counters
        if faults.clean:
            counters.passed += 1
            return [*self.due(now), packet] if self._queue else [packet]
        lose, duplicate, reorder = (self.rng_periodic if periodic else self.rng).random(3)
        if lose < faults.loss:
            counters.lost += 1
            return [] if self.virtual else self.due(now)
        copies = 2 if duplicate < faults.dup else 1
        counters.passed += 1
        counters.duplicated += copies - 1
        delay = faults.delay_ms / 1000.0
        if reorder < faults.reorder:
            counters.reordered += 1
            delay = max(REORDER_HOLD_S, 2 * delay)
        for _ in range(copies):
            self._order += 1
            heapq.heappush(self._queue, (now + delay, self._order, packet))
        return [] if self.virtual else self.due(now)

    def submit_in_order(self, packet: Any, now: float) -> list[Any]:
        """Pass a packet that must not be lost (simulation control): no loss or duplicate, and it never overtakes
        what was sent before it — every packet still held goes first, in release order, at once.

        (Holding the control packet until the last of them was due instead costs a lockstep fleet one delay of
        wall time per step — 20–40 ms at ``delay_ms`` 20 with reordering — and changes nothing the receiver
        sees: the same packets in the same order, since no virtual time passes in between.)"""
        held = self.release_all()
        held.append(packet)
        return held

    def release_all(self) -> list[Any]:
        """Every packet still held, in release order, now (the link is empty after)."""
        queue = self._queue
        return [heapq.heappop(queue)[2] for _ in range(len(queue))]

    def due(self, now: float) -> list[Any]:
        """The held packets whose release time has come, in release order."""
        out = []
        while self._queue and self._queue[0][0] <= now:
            out.append(heapq.heappop(self._queue)[2])
        return out

    def deadline(self) -> float | None:
        return self._queue[0][0] if self._queue else None
