"""The link's clocks: the fake one runs its timers in time order as it is moved; the real one on the loop."""

from __future__ import annotations

import asyncio

import pytest

from link import FakeClock, MonotonicClock


def test_a_fake_clock_runs_due_timers_in_order_each_at_its_own_time() -> None:
    clock = FakeClock(10.0)
    fired: list[tuple[str, float]] = []
    clock.call_at(12.0, lambda: fired.append(("b", clock.now())))
    clock.call_at(11.0, lambda: fired.append(("a", clock.now())))
    clock.call_at(12.0, lambda: fired.append(("c", clock.now())))  # a tie runs in the order made
    clock.call_at(13.0, lambda: fired.append(("late", clock.now())))
    assert clock.next_timer() == 11.0
    assert clock.advance(2.5) == 12.5
    assert fired == [("a", 11.0), ("b", 12.0), ("c", 12.0)]
    clock.set(13.0)
    assert fired[-1] == ("late", 13.0) and clock.next_timer() is None


def test_a_fake_timer_made_by_a_timer_runs_in_the_same_move_if_due() -> None:
    clock = FakeClock()
    ticks: list[float] = []

    def tick() -> None:
        ticks.append(clock.now())
        clock.call_at(clock.now() + 1.0, tick)

    clock.call_at(1.0, tick)
    clock.advance(3.5)
    assert ticks == [1.0, 2.0, 3.0] and clock.now() == 3.5


def test_a_cancelled_fake_timer_never_runs_and_a_past_one_runs_at_the_next_move() -> None:
    clock = FakeClock(5.0)
    fired: list[str] = []
    clock.call_at(6.0, lambda: fired.append("cancelled")).cancel()
    clock.call_at(4.0, lambda: fired.append("past"))
    assert fired == []
    clock.advance(0)
    assert fired == ["past"]
    clock.advance(2.0)
    assert fired == ["past"]


def test_a_fake_timer_that_raises_stops_the_clock_at_its_time() -> None:
    clock = FakeClock()

    def boom() -> None:
        raise RuntimeError("boom")

    clock.call_at(1.0, boom)
    with pytest.raises(RuntimeError, match="boom"):
        clock.advance(5.0)
    assert clock.now() == 1.0


async def test_the_monotonic_clock_runs_its_timers_on_the_running_loop() -> None:
    clock = MonotonicClock()
    fired = asyncio.get_running_loop().create_future()
    cancelled: list[float] = []
    start = clock.now()
    clock.call_at(start + 0.02, lambda: fired.set_result(clock.now()))
    clock.call_at(start + 0.01, lambda: cancelled.append(clock.now())).cancel()
    assert await asyncio.wait_for(fired, 5) >= start + 0.02 - 1e-3  # (the loop may run a timer 1 ns early)
    assert cancelled == []
