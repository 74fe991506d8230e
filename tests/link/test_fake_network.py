"""Our mission-transfer machines against sitl_mock's vehicle-side machine, over a seeded fake network in
virtual time: every packet's fate (drop, duplicate, delay, reorder) comes from a numpy Generator, so hundreds
of lossy transfers run in a second and any failure replays exactly from its seed."""

from __future__ import annotations

import heapq
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as vehicle_dialect

from link import FakeClock, MissionItem, items_equivalent
from link.codec import MavCodec
from link.mission_transfer import MissionDownload, MissionUpload
from sitl_mock.mission_items import MissionItem as VehicleItem
from sitl_mock.mission_protocol import MissionServer

HOME = VehicleItem(0, vehicle_dialect.MAV_FRAME_GLOBAL, vehicle_dialect.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                   473977420, 85455940, 488.0)


class FakeNetwork:
    """Two endpoints, ``gcs`` and ``vehicle``; each datagram is lost, duplicated or delayed by the Generator."""

    def __init__(self, rng: np.random.Generator, loss: float, dup: float, reorder: float) -> None:
        self.rng, self.loss, self.dup, self.reorder = rng, loss, dup, reorder
        self.queue: list[tuple[float, int, str, bytes]] = []
        self.count = 0

    def send(self, now: float, to: str, data: bytes) -> None:
        copies = 0 if self.rng.random() < self.loss else 1 + int(self.rng.random() < self.dup)
        for _ in range(copies):
            delay = float(self.rng.uniform(0.001, 0.01))
            if self.rng.random() < self.reorder:
                delay += float(self.rng.uniform(0.02, 0.3))  # held back: later packets overtake it
            self.count += 1
            heapq.heappush(self.queue, (now + delay, self.count, to, data))

    def next_time(self) -> float | None:
        return self.queue[0][0] if self.queue else None


class Harness:
    def __init__(self, seed: int, *, ardupilot: bool, loss: float = 0.2, dup: float = 0.05, reorder: float = 0.05):
        self.clock = FakeClock(1000.0)
        self.net = FakeNetwork(np.random.default_rng(seed), loss, dup, reorder)
        self.codec = MavCodec(255, 190)
        self.server = MissionServer(1, ardupilot=ardupilot, home_item=lambda: HOME)
        self.vehicle_mav = vehicle_dialect.MAVLink(None, srcSystem=1, srcComponent=1)
        self.vehicle_parser = vehicle_dialect.MAVLink(None)
        self.vehicle_parser.robust_parsing = True

    def _to_vehicle(self, messages: Any) -> None:
        for message in messages:
            self.net.send(self.clock.now(), "vehicle", self.codec.encode(message))

    def _from_vehicle(self, messages: Any) -> None:
        for message in messages:
            data = message.pack(self.vehicle_mav)
            self.vehicle_mav.seq = (self.vehicle_mav.seq + 1) % 256
            self.net.send(self.clock.now(), "gcs", data)

    def run(self, machine: Any, limit_s: float = 120.0) -> Any:
        step = machine.start(self.clock.now())
        self._to_vehicle(step.send)
        end = self.clock.now() + limit_s
        while not machine.done:
            times = [t for t in (machine.deadline, self.server.deadline(), self.net.next_time()) if t is not None]
            now = min(times)
            assert now <= end, "the transfer neither finished nor gave up"
            self.clock.set(max(now, self.clock.now()))
            if self.net.queue and self.net.queue[0][0] <= self.clock.now():
                _, _, to, data = heapq.heappop(self.net.queue)
                if to == "vehicle":
                    for message in self.vehicle_parser.parse_buffer(data) or []:
                        self._from_vehicle(self.server.handle(message, self.clock.now()))
                else:
                    for message in self.codec.decode_datagram(data):
                        self._to_vehicle(machine.handle(message, self.clock.now()).send)
            self._from_vehicle(self.server.poll(self.clock.now()))
            self._to_vehicle(machine.poll(self.clock.now()).send)
        self.settle()
        return machine

    def settle(self) -> None:
        """Let the network drain (late duplicates land in the next transfer, as on a real link)."""
        if self.net.queue and self.net.rng.random() < 0.5:
            return
        while self.net.queue:
            when, _, to, data = heapq.heappop(self.net.queue)
            self.clock.set(max(when, self.clock.now()))
            if to == "vehicle":
                for message in self.vehicle_parser.parse_buffer(data) or []:
                    self._from_vehicle(self.server.handle(message, self.clock.now()))


def mission(rng: np.random.Generator) -> list[MissionItem]:
    n = int(rng.integers(1, 25))
    return [MissionItem.waypoint(i, 47.0 + float(rng.normal(0, 1e-3)), 8.0 + float(rng.normal(0, 1e-3)),
                                 float(rng.integers(5, 100)), current=int(i == 0)) for i in range(n)]


GCS = {"own_system": 255, "own_component": 190, "target_system": 1, "target_component": 1}


@pytest.mark.parametrize("ardupilot", [False, True], ids=["px4", "ardupilot"])
def test_lossy_transfers_with_duplicates_and_reordering_all_succeed(ardupilot: bool) -> None:
    harness = Harness(2026 + ardupilot, ardupilot=ardupilot)
    rng = np.random.default_rng(99)
    for round_ in range(150):
        items = mission(rng)
        upload = harness.run(MissionUpload(items, **GCS))
        assert upload.error is None, f"round {round_}: {upload.error}"
        download = harness.run(MissionDownload(**GCS))
        assert download.error is None, f"round {round_}: {download.error}"
        got = list(download.result.items)
        first = 1 if ardupilot else 0
        assert len(got) == len(items)
        assert all(items_equivalent(a, b) for a, b in zip(items[first:], got[first:], strict=True)), round_


def test_a_dead_link_ends_in_a_timeout_not_a_hang() -> None:
    harness = Harness(1, ardupilot=False, loss=1.0)
    machine = harness.run(MissionUpload(mission(np.random.default_rng(1)), **GCS))
    assert machine.error is not None and "no answer" in str(machine.error)
