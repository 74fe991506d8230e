"""The station's clocks: real time at a fleet's speedup, and the lockstep driver's choice of clock master."""

from __future__ import annotations

import numpy as np
import pytest

from link import LinkTimeout
from swarm_alloc.errors import InvalidArgumentError, StationError
from swarm_alloc.station.clock import MAV_CMD_ADVANCE, LockstepDriver, LockstepError, RealTimeDriver


def test_real_time_runs_at_the_fleets_speedup() -> None:
    wall = [100.0]
    driver = RealTimeDriver(speedup=20.0, monotonic=lambda: wall[0])
    wall[0] += 1.5
    assert driver.now() == pytest.approx(30.0)
    with pytest.raises(InvalidArgumentError, match=r"speedup: expected > 0, got 0\.0") as refused:
        RealTimeDriver(speedup=0.0)
    assert isinstance(refused.value, ValueError) and refused.value.got == 0.0


def test_the_advance_command_is_the_dialects_user_1() -> None:
    from pymavlink.dialects.v20 import ardupilotmega

    assert ardupilotmega.enums["MAV_CMD"][MAV_CMD_ADVANCE].name == "MAV_CMD_USER_1"


class _Fleet:
    """Answers MAV_CMD_USER_1 like a lockstep fleet: a dead vehicle never acknowledges."""

    def __init__(self, dead: set[int]) -> None:
        self.dead = dead
        self.requests: list[tuple[int, float]] = []
        self.virtual = 0.0

    async def command(self, sysid: int, command_id: int, *params: float) -> None:
        assert command_id == MAV_CMD_ADVANCE
        self.requests.append((sysid, params[0]))
        if sysid in self.dead:
            raise LinkTimeout("command 31010", sysid, 6, 9.0)
        self.virtual += params[0]


async def test_lockstep_addresses_one_master_and_moves_on_when_it_dies() -> None:
    fleet = _Fleet(dead=set())
    driver = LockstepDriver(fleet, [1, 2, 3], avoid=[1])
    await driver.advance(1.0)
    await driver.advance(1.0)
    assert [s for s, _ in fleet.requests] == [2, 2]  # one request per step, not one per vehicle
    # consecutive equal spans differ in their last bits, so the fleet never takes one for a retransmission
    assert np.float32(fleet.requests[0][1]) != np.float32(fleet.requests[1][1])  # COMMAND_LONG params are float32
    assert fleet.virtual == pytest.approx(2.0) and driver.now() == 2.0
    fleet.dead.add(2)
    await driver.advance(0.5)
    assert fleet.requests[-1][0] == 3 and driver.failed_masters == [2]
    assert driver.now() == pytest.approx(2.5) and fleet.virtual == pytest.approx(2.5)


async def test_lockstep_with_no_live_vehicle_is_a_clear_error() -> None:
    driver = LockstepDriver(_Fleet(dead={1, 2}), [1, 2])
    with pytest.raises(LockstepError, match=r"tried \[1, 2\]") as stopped:
        await driver.advance(1.0)
    assert isinstance(stopped.value, StationError) and stopped.value.tried == (1, 2)
