"""A replay's link calls on the lockstep fleet's virtual time: while they wait for an answer that was lost,
the driver lets virtual time pass (after a barrier shows nothing more is coming), so the link's timeouts fire
at once in wall time and at their own virtual time."""

from __future__ import annotations

import asyncio
import time

import pytest

from link import LinkTimeout
from link.clock import FakeClock
from swarm_alloc.errors import LockstepError
from swarm_alloc.station.clock import MAV_CMD_ADVANCE, MAV_CMD_SYNC, WAIT_STEP_S, LockstepDriver, PacedLink


class _Link:
    """A link to a lockstep fleet on ``clock``: advances and barriers are answered at once; other commands are
    lost (no answer) and time out after ``timeout`` s of the clock, or answered after ``answer_after`` barriers."""

    def __init__(self, clock: FakeClock, timeout: float = 1.5, answer_after: int | None = None) -> None:
        self.clock = clock
        self.timeout = timeout
        self.answer_after = answer_after
        self.sent: list[tuple[int, float]] = []  # (command, clock time)
        self.advanced = 0.0
        self._answers: list[asyncio.Future[None]] = []

    def packets_out(self) -> int:
        return len(self.sent)

    async def command(self, sysid: int, command_id: int, *params: float) -> None:
        self.sent.append((command_id, self.clock.now()))
        if command_id == MAV_CMD_ADVANCE:
            self.advanced += params[0]
            return
        if command_id == MAV_CMD_SYNC:
            if self.answer_after is not None and self._answers:
                self.answer_after -= 1
                if self.answer_after <= 0:
                    self._answers.pop().set_result(None)  # the answer came back before this barrier's ACK
                    self.sent.append((0, self.clock.now()))  # … and the station said something in return
            return
        future: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._answers.append(future)
        self.clock.call_at(
            self.clock.now() + self.timeout,
            lambda: future.done() or future.set_exception(LinkTimeout(f"command {command_id}", sysid, 1, self.timeout)),
        )
        await future


def driver_for(link: _Link, clock: FakeClock) -> LockstepDriver:
    return LockstepDriver(link, [1, 2], clock=clock, packets_out=link.packets_out)


async def test_a_lost_answer_times_out_on_virtual_time_without_waiting_for_it() -> None:
    clock = FakeClock()
    link = _Link(clock)
    driver = driver_for(link, clock)
    started = time.perf_counter()
    with pytest.raises(LinkTimeout):
        await PacedLink(link, driver).command(1, 400, 1.0)
    assert time.perf_counter() - started < 1.0  # well under the 1.5 s the timeout is worth
    await asyncio.sleep(0.05)  # the step under way when the call failed is acknowledged
    steps = round(1.5 / WAIT_STEP_S + 0.5)  # the first step at or past the deadline
    assert driver.wait_steps == steps and driver.now() == pytest.approx(steps * WAIT_STEP_S)
    assert link.advanced == pytest.approx(driver.now(), rel=1e-5)  # the fleet went through the same time
    # before every step a barrier, and no step while something was still being said
    kinds = [command for command, _ in link.sent]
    assert kinds[:3] == [400, MAV_CMD_SYNC, MAV_CMD_ADVANCE]


async def test_an_answer_that_comes_lets_no_time_pass() -> None:
    clock = FakeClock()
    link = _Link(clock, answer_after=1)
    driver = driver_for(link, clock)
    await driver.paced(link.command(1, 400, 1.0))
    assert driver.now() == 0.0 and driver.wait_steps == 0 and driver.barriers >= 1


async def test_paced_calls_fail_with_the_driver_when_no_master_answers() -> None:
    clock = FakeClock()

    class _Dead(_Link):
        async def command(self, sysid: int, command_id: int, *params: float) -> None:
            if command_id in (MAV_CMD_SYNC, MAV_CMD_ADVANCE):
                raise LinkTimeout("lockstep", sysid, 1, 1.5)
            await super().command(sysid, command_id, *params)

    link = _Dead(clock)
    with pytest.raises(LockstepError):
        await PacedLink(link, driver_for(link, clock)).command(1, 400)
