"""Two senders with one system id on an unsigned link: the station notices, and neither its view of the vehicle
nor where its commands go follows the second sender.

A vehicle is bound to the address its first HEARTBEAT came from; it moves only once that address has been
silent for the lost timeout. Real UDP on 127.0.0.1, pymavlink peers; time on a ``FakeClock``.
"""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import DuplicateSystemId, FakeClock, GroundLink, VehicleFound, VehicleLost

pytestmark = pytest.mark.timeout(60)


def position(lat_deg: float) -> Any:
    return mavlink.MAVLink_global_position_int_message(1000, int(lat_deg * 1e7), 85_000_000, 500_000, 20_000,
                                                       0, 0, 0, 0xFFFF)


def address_of(peer: Any) -> tuple[str, int]:
    host, port = peer.transport.get_extra_info("sockname")[:2]
    return (str(host), int(port))


def duplicates(events: list[Any]) -> list[DuplicateSystemId]:
    return [e for e in events if isinstance(e, DuplicateSystemId)]


async def test_a_spoofed_position_never_reaches_the_view_and_the_second_source_is_reported_once(
    udp_peer: Any, wait_until: Any
) -> None:
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 5) as real, \
            udp_peer(gl.local_port, 5) as spoofer:
        events = gl.events()
        real.heartbeat()
        await gl.wait_vehicle(5, 5)
        sent = 1
        for sample in range(20):
            clock.advance(0.5)
            real.send(position(47.0 + sample * 1e-4))
            spoofer.send(position(10.0))  # the later one, as a spoofer would time it
            sent += 2
            if sample % 2:
                real.heartbeat()
                sent += 1
            await wait_until(lambda: gl.stats().packets_in == sent)  # noqa: B023 - awaited in this iteration
            assert gl.telemetry(5).lat_deg == pytest.approx(47.0 + sample * 1e-4)
        assert gl.rival_packets == 20
        reported = duplicates(events.pending())
        assert len(reported) == 1  # once, not once per packet
        assert set(reported[0].addresses) == {f"{h}:{p}" for h, p in (address_of(real), address_of(spoofer))}
        assert gl.telemetry(5).address == address_of(real) and gl.telemetry(5).connected


async def test_spoofed_heartbeats_do_not_move_commands_to_the_spoofer_nor_do_its_acks_count(
    udp_peer: Any, wait_until: Any
) -> None:
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 5) as real, \
            udp_peer(gl.local_port, 5) as spoofer:
        events = gl.events()
        real.heartbeat()
        await gl.wait_vehicle(5, 5)
        for _ in range(3):  # both keep sending heartbeats
            clock.advance(1.0)
            spoofer.heartbeat(base_mode=mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            real.heartbeat()
            await wait_until(lambda: gl.telemetry(5).last_heartbeat == clock.now())
        await wait_until(lambda: gl.stats().packets_in == 7)
        assert not gl.telemetry(5).armed  # the spoofer's heartbeat is not the vehicle's
        assert gl.telemetry(5).address == address_of(real) and gl.rival_packets == 3
        assert len(duplicates(events.pending())) == 1
        task = asyncio.create_task(gl.return_to_launch(5))
        await wait_until(lambda: bool(real.of_type("COMMAND_LONG")))
        assert not spoofer.of_type("COMMAND_LONG")
        spoofer.send(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0))
        await wait_until(lambda: gl.rival_packets == 4)
        assert not task.done()  # an ack from the other address does not finish the command
        real.send(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0))
        await asyncio.wait_for(task, 5)
        gl.send(mavlink.MAVLink_set_mode_message(5, 1, 4), sysid=5)
        await wait_until(lambda: bool(real.of_type("SET_MODE")))
        assert not spoofer.of_type("SET_MODE") and not spoofer.of_type("COMMAND_LONG")


async def test_a_vehicle_silent_for_the_lost_timeout_moves_to_the_address_it_is_heard_from_now(
    udp_peer: Any, wait_until: Any
) -> None:
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 5) as old, \
            udp_peer(gl.local_port, 5) as new:
        events = gl.events()
        old.heartbeat()
        await gl.wait_vehicle(5, 5)
        heard = 1
        for second in range(1, 7):  # the vehicle rebooted on a new port: only the new address sends
            clock.advance(1.0)
            new.heartbeat()
            heard += 1
            await wait_until(lambda: gl.stats().packets_in == heard)  # noqa: B023 - awaited in this iteration
            telemetry = gl.telemetry(5)
            if second < 5:  # the old address is not silent for lost_after_s (5 s) yet: it keeps the vehicle
                assert telemetry.address == address_of(old)
            else:
                assert telemetry.address == address_of(new) and telemetry.connected
        seen = events.pending()
        assert not duplicates(seen)  # one sender at a time is no duplicate
        lost = [e for e in seen if isinstance(e, VehicleLost)]
        found = [e for e in seen if isinstance(e, VehicleFound)]
        assert len(lost) == 1 and [e.address for e in found] == [address_of(old), address_of(new)]
        gl.send(mavlink.MAVLink_set_mode_message(5, 1, 4), sysid=5)
        await wait_until(lambda: bool(new.of_type("SET_MODE")))
        assert not old.of_type("SET_MODE")


async def test_a_third_address_is_a_new_duplicate_report(udp_peer: Any, wait_until: Any) -> None:
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 5) as real, \
            udp_peer(gl.local_port, 5) as second, udp_peer(gl.local_port, 5) as third:
        events = gl.events()
        real.heartbeat()
        await gl.wait_vehicle(5, 5)
        for rivals in ((second,), (second,), (second, third), (second, third)):
            clock.advance(1.0)
            for rival in rivals:
                rival.heartbeat()
            real.heartbeat()
            await wait_until(lambda: gl.telemetry(5).last_heartbeat == clock.now())
        await wait_until(lambda: gl.rival_packets == 6)
        reported = duplicates(events.pending())
        assert [len(d.addresses) for d in reported] == [2, 3]
        # the others fall silent: no duplicate any more; one appearing again is reported again
        for _ in range(6):
            clock.advance(1.0)
            real.heartbeat()
            await wait_until(lambda: gl.telemetry(5).last_heartbeat == clock.now())
        second.heartbeat()
        clock.advance(1.0)
        real.heartbeat()
        await wait_until(lambda: len(duplicates(events.pending())) == 1, timeout=5)


async def test_another_component_of_the_vehicle_on_a_socket_of_its_own_is_no_duplicate_and_not_taken_in(
    udp_peer: Any, wait_until: Any
) -> None:
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 5) as autopilot, \
            udp_peer(gl.local_port, 5, compid=mavlink.MAV_COMP_ID_CAMERA) as camera:
        events = gl.events()
        autopilot.heartbeat()
        await gl.wait_vehicle(5, 5)
        for second in range(1, 4):
            clock.advance(1.0)
            camera.heartbeat(autopilot=mavlink.MAV_AUTOPILOT_INVALID)
            camera.send(position(10.0))
            autopilot.heartbeat()
            await wait_until(lambda: gl.stats().packets_in == 1 + 3 * second)  # noqa: B023 - awaited here
        assert not duplicates(events.pending())
        assert gl.rival_packets == 3 and gl.telemetry(5).lat_deg is None
