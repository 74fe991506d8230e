"""The ArduPilot start sequence (station/autopilot.py) against a scripted vehicle: a refused arm is retried and
its reason told, a disarm before takeoff is noticed and the sequence starts over, an airborne vehicle is sent
straight to its first item, a vehicle without GUIDED is started as PX4 is, and patience runs out."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pytest

from link import CommandRejected, mavlink
from swarm_alloc.errors import StartFailed
from swarm_alloc.station.autopilot import StartSettings, start_ardupilot

FAST = StartSettings(patience_s=5.0, retry_s=0.02, climb_s=0.5, poll_s=0.001)


@dataclass
class View:
    armed: bool = False
    rel_alt_m: float | None = 0.0
    warning_text: str | None = None


@dataclass
class ScriptedVehicle:
    """Refuses ``refusals`` arms (saying ``reason``), disarms ``disarms`` times after a takeoff command, has
    GUIDED unless ``no_guided``; climbs at once otherwise."""

    refusals: int = 0
    disarms: int = 0
    no_guided: bool = False
    reason: str = "PreArm: Need Position Estimate"
    view: View = field(default_factory=View)
    calls: list[str] = field(default_factory=list)
    t: float = 0.0

    def now(self) -> float:
        self.t += 0.001
        return self.t

    def _refuse(self, command: int) -> None:
        raise CommandRejected(command, mavlink.MAV_RESULT_FAILED, 1)

    async def set_mode(self, sysid: int, mode: str) -> Any:
        self.calls.append(f"mode {mode}")
        if self.no_guided and mode == "GUIDED":
            self._refuse(mavlink.MAV_CMD_DO_SET_MODE)

    async def arm(self, sysid: int) -> Any:
        self.calls.append("arm")
        if self.refusals:
            self.refusals -= 1
            self.view.warning_text = self.reason
            self._refuse(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
        self.view.armed = True

    async def takeoff(self, sysid: int, rel_alt_m: float) -> Any:
        self.calls.append(f"takeoff {rel_alt_m:g}")
        if self.disarms:
            self.disarms -= 1
            self.view.armed = False
        else:
            self.view.rel_alt_m = 5.0

    async def set_current_item(self, sysid: int, seq: int) -> Any:
        self.calls.append(f"current {seq}")

    async def start_mission(self, sysid: int) -> Any:
        self.calls.append("start")


async def start(vehicle: ScriptedVehicle, told: list[tuple[str, dict[str, Any]]]) -> str:
    return await start_ardupilot(vehicle, 1, takeoff_alt_m=30.0, view=lambda: vehicle.view, now=vehicle.now,
                                 say=lambda kind, detail: told.append((kind, detail)), settings=FAST)


async def test_a_refused_arm_is_retried_and_its_reason_told_once() -> None:
    vehicle, told = ScriptedVehicle(refusals=3), []
    assert await start(vehicle, told) == "took off"
    assert vehicle.calls == ["mode GUIDED", "arm", "arm", "arm", "arm", "takeoff 30", "current 1", "start"]
    assert told == [("arm_refused", {"reason": "PreArm: Need Position Estimate"})]


async def test_a_disarm_before_takeoff_is_noticed_and_the_sequence_starts_over() -> None:
    vehicle, told = ScriptedVehicle(disarms=1), []

    async def takeoff(sysid: int, rel_alt_m: float) -> Any:  # armed is seen, then the vehicle disarms
        vehicle.calls.append("takeoff")
        if vehicle.disarms:
            vehicle.disarms -= 1
            return
        vehicle.view.rel_alt_m = 5.0

    vehicle.takeoff = takeoff  # type: ignore[method-assign]
    original_view = vehicle.view

    class Disarming:
        seen = 0

        def __call__(self) -> View:
            self.seen += 1
            if vehicle.calls.count("takeoff") == 1 and self.seen > 3 and original_view.rel_alt_m == 0.0:
                original_view.armed = False
            return original_view

    view = Disarming()
    result = await start_ardupilot(vehicle, 1, takeoff_alt_m=30.0, view=view, now=vehicle.now,
                                   say=lambda kind, detail: told.append((kind, detail)), settings=FAST)
    assert result == "took off"
    assert [kind for kind, _ in told] == ["disarmed_before_takeoff"]
    assert vehicle.calls.count("arm") == 2 and vehicle.calls[-2:] == ["current 1", "start"]


async def test_an_airborne_vehicle_goes_straight_to_its_first_item() -> None:
    vehicle, told = ScriptedVehicle(view=View(armed=True, rel_alt_m=25.0)), []
    assert await start(vehicle, told) == "in the air"
    assert vehicle.calls == ["current 1", "start"] and told == []


async def test_a_vehicle_without_guided_is_armed_and_started_as_px4_is() -> None:
    vehicle, told = ScriptedVehicle(no_guided=True), []
    assert await start(vehicle, told) == "armed and started"
    assert vehicle.calls == ["mode GUIDED", "arm", "start"]


async def test_patience_runs_out_with_the_vehicles_reason() -> None:
    vehicle, told = ScriptedVehicle(refusals=10**6, reason="PreArm: Battery below minimum"), []
    with pytest.raises(StartFailed, match="Battery below minimum") as failure:
        await start(vehicle, told)
    assert failure.value.sysid == 1
