"""The ArduPilot start sequence (station/autopilot.py) against a scripted vehicle, stepped as the station steps
it: a refused arm is retried and its reason told once, a disarm before takeoff is noticed and the arm tried
again, an airborne vehicle is sent straight to its first item, a vehicle without GUIDED is started as PX4 is,
and patience runs out with the vehicle's reason."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pytest

from link import CommandRejected, mavlink
from swarm_alloc.errors import StartFailed
from swarm_alloc.station.autopilot import ArduPilotStart, StartSettings

SETTINGS = StartSettings(patience_s=60.0, retry_s=2.0, climb_s=10.0)


@dataclass
class View:
    armed: bool = False
    rel_alt_m: float | None = 0.0
    warning_text: str | None = None


@dataclass
class ScriptedVehicle:
    """Refuses ``refusals`` arms (saying ``reason``); after a takeoff command disarms on the ground the first
    ``disarms`` times, else climbs; has GUIDED unless ``no_guided``. Records the commands it gets."""

    refusals: int = 0
    disarms: int = 0
    no_guided: bool = False
    reason: str = "PreArm: Need Position Estimate"
    view: View = field(default_factory=View)
    calls: list[str] = field(default_factory=list)
    pending: str | None = None  # what the vehicle does by the next look

    def look(self) -> None:
        """The vehicle's next telemetry: what its last command led to."""
        if self.pending == "disarm":
            self.view.armed = False
        elif self.pending == "climb":
            self.view.rel_alt_m = 5.0
        self.pending = None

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
            self.pending = "disarm"
        else:
            self.pending = "climb"

    async def set_current_item(self, sysid: int, seq: int) -> Any:
        self.calls.append(f"current {seq}")

    async def start_mission(self, sysid: int) -> Any:
        self.calls.append("start")


async def fly(vehicle: ScriptedVehicle, told: list[tuple[str, dict[str, Any]]], steps: int = 100) -> str | None:
    """Step the sequence once a station second until it is done; its ``how``."""
    start = ArduPilotStart(vehicle, 1, takeoff_alt_m=30.0, view=lambda: vehicle.view,
                           say=lambda kind, detail: told.append((kind, detail)), settings=SETTINGS)
    for t in range(steps):
        await start.step(float(t))
        if start.done:
            return start.how
        vehicle.look()
    return None


async def test_a_refused_arm_is_retried_every_retry_s_and_its_reason_told_once() -> None:
    vehicle, told = ScriptedVehicle(refusals=3), []
    assert await fly(vehicle, told) == "took off"
    assert vehicle.calls == ["mode GUIDED", "arm", "arm", "arm", "arm", "takeoff 30", "current 1", "start"]
    assert told == [("arm_refused", {"reason": "PreArm: Need Position Estimate"})]


async def test_a_disarm_before_takeoff_is_noticed_and_the_arm_tried_again() -> None:
    vehicle, told = ScriptedVehicle(disarms=1), []
    assert await fly(vehicle, told) == "took off"
    assert [kind for kind, _ in told] == ["disarmed_before_takeoff"]
    assert vehicle.calls == ["mode GUIDED", "arm", "takeoff 30", "arm", "takeoff 30", "current 1", "start"]


async def test_an_airborne_vehicle_goes_straight_to_its_first_item() -> None:
    vehicle, told = ScriptedVehicle(view=View(armed=True, rel_alt_m=25.0)), []
    assert await fly(vehicle, told) == "in the air"
    assert vehicle.calls == ["current 1", "start"] and told == []


async def test_a_vehicle_without_guided_is_armed_and_started_as_px4_is() -> None:
    vehicle, told = ScriptedVehicle(no_guided=True), []
    assert await fly(vehicle, told) == "armed and started"
    assert vehicle.calls == ["mode GUIDED", "arm", "start"]


async def test_patience_runs_out_with_the_vehicles_reason() -> None:
    vehicle, told = ScriptedVehicle(refusals=10**6, reason="PreArm: Battery below minimum"), []
    with pytest.raises(StartFailed, match="Battery below minimum") as failure:
        await fly(vehicle, told)
    assert failure.value.sysid == 1
    assert vehicle.calls.count("arm") == 31  # t = 0, 2, …, 60: one try per retry_s until patience_s
