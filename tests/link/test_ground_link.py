"""GroundLink over real UDP on 127.0.0.1 against independent peers: MAVSDK as the autopilot, pymavlink sockets.

Whatever waits on time (heartbeats, liveness, transfer deadlines, ``wait_vehicle``) runs on a ``FakeClock`` that
the test moves: the packets are real, the seconds are not waited for.
"""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import (
    DuplicateSystemId,
    EventsDropped,
    FakeClock,
    GroundLink,
    LinkClosed,
    LinkTimeout,
    MissionItemReached,
    StatusText,
    TransferCancelled,
    UnknownVehicle,
    VehicleFound,
    VehicleLost,
)
from link.mission_transfer import HANDSHAKE_RETRIES, HANDSHAKE_TIMEOUT_S, MAX_RETRIES, TIMEOUT_S

pytestmark = pytest.mark.timeout(120)


async def test_a_200_item_upload_to_mavsdk_arrives_identical(mavsdk_vehicle: Any, make_waypoints: Any) -> None:
    items = make_waypoints(200)
    async with GroundLink("udpin:127.0.0.1:0") as gl:
        assert gl.local_port
        async with mavsdk_vehicle(gl.local_port, 7) as (_, incoming):
            await gl.wait_vehicle(7, timeout=10)
            result = await gl.upload_mission(7, items)
            assert result.count == 200 and not result.skipped
            _, plan = await asyncio.wait_for(incoming.get(), 10)
            got = plan.mission_items
            assert len(got) == 200
            for ours, theirs in zip(items, got, strict=True):
                assert (theirs.seq, theirs.frame, theirs.command, theirs.current, theirs.autocontinue) == (
                    ours.seq, ours.frame, ours.command, ours.current, ours.autocontinue)
                assert (theirs.x, theirs.y, theirs.z, theirs.param1) == (ours.x, ours.y, ours.z, ours.param1)
            downloaded = await gl.download_mission(7)
            assert downloaded == items


async def test_uploads_to_several_vehicles_run_concurrently(mavsdk_vehicle: Any, make_waypoints: Any) -> None:
    async with GroundLink("udpin:127.0.0.1:0") as gl:
        port = gl.local_port
        assert port
        async with mavsdk_vehicle(port, 11) as (_, q11), mavsdk_vehicle(port, 12) as (_, q12), \
                mavsdk_vehicle(port, 13) as (_, q13):
            await asyncio.gather(*(gl.wait_vehicle(s, 10) for s in (11, 12, 13)))
            missions = {s: make_waypoints(50 + s, lat=40.0 + s) for s in (11, 12, 13)}
            results = await asyncio.gather(*(gl.upload_mission(s, missions[s]) for s in missions))
            assert [r.count for r in results] == [61, 62, 63]
            for sysid, queue in ((11, q11), (12, q12), (13, q13)):
                _, plan = await asyncio.wait_for(queue.get(), 10)
                assert [i.x for i in plan.mission_items] == [i.x for i in missions[sysid]]
            # two transfers for one vehicle queue up instead of colliding
            first, second = await asyncio.gather(
                gl.upload_mission(11, missions[12], skip_unchanged=False), gl.download_mission(11)
            )
            assert first.count == 62 and len(second) == 62


async def test_garbage_datagrams_during_an_upload_crash_nothing(mavsdk_vehicle: Any, make_waypoints: Any,
                                                                 udp_peer: Any) -> None:
    rng = np.random.default_rng(5)
    items = make_waypoints(200)
    async with GroundLink("udpin:127.0.0.1:0") as gl:
        port = gl.local_port
        async with mavsdk_vehicle(port, 7) as (_, incoming), udp_peer(port, 7) as attacker:
            await gl.wait_vehicle(7, 10)
            valid = attacker.wire(mavlink.MAVLink_mission_request_int_message(255, 190, 3, 0))
            bad_crc = bytearray(valid)
            bad_crc[-1] ^= 0xFF
            junk = [bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8)) for _ in range(100)]
            junk += [bytes([0xFD]) + bytes(rng.integers(0, 256, 40, dtype=np.uint8)) for _ in range(50)]
            junk += [valid[: int(rng.integers(1, len(valid)))] for _ in range(50)] + [bytes(bad_crc)] * 50

            async def fire() -> None:
                for datagram in junk:
                    attacker.send_bytes(datagram)
                    await asyncio.sleep(0)

            upload = asyncio.create_task(gl.upload_mission(7, items))
            await asyncio.gather(fire(), upload)
            _, plan = await asyncio.wait_for(incoming.get(), 10)
            assert len(plan.mission_items) == 200
            stats = gl.stats()
            assert stats.bad_packets >= 100 and stats.bad_bytes > 0
            assert await gl.download_mission(7) == items


async def test_wait_vehicle_times_out_on_the_link_clock_and_unknown_vehicles_are_refused(
        make_waypoints: Any) -> None:
    clock = FakeClock(7.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl:
        waiting = asyncio.create_task(gl.wait_vehicle(42, timeout=3.0))
        await asyncio.sleep(0)  # the wait arms its timer
        clock.advance(2.99)
        await asyncio.sleep(0)
        assert not waiting.done()
        clock.advance(0.01)
        with pytest.raises(LinkTimeout, match="system 42") as caught:
            await waiting
        assert caught.value.waited_s == 3.0 and caught.value.sysid == 42
        with pytest.raises(UnknownVehicle, match="42"):
            await gl.upload_mission(42, make_waypoints(2))
        with pytest.raises(UnknownVehicle):
            gl.telemetry(42)


async def test_wait_vehicle_ends_with_link_closed_when_the_link_closes() -> None:
    gl = GroundLink("udpin:127.0.0.1:0", clock=FakeClock())
    await gl.open()
    waiting = asyncio.create_task(gl.wait_vehicle(9, timeout=60))
    await asyncio.sleep(0)
    await gl.close()
    with pytest.raises(LinkClosed, match=r"closed while waiting for its HEARTBEAT \(system 9\)") as caught:
        await waiting
    assert caught.value.sysid == 9


async def test_telemetry_view_and_events_from_a_vehicle(udp_peer: Any, wait_until: Any) -> None:
    clock = FakeClock(100.0)
    async with GroundLink("udpin:127.0.0.1:0", lost_after_s=0.5, clock=clock) as gl:
        events = gl.events()
        async with udp_peer(gl.local_port, 3) as peer:
            armed_auto = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            peer.send(mavlink.MAVLink_heartbeat_message(2, 3, armed_auto, 3, 4, 3))
            peer.send(mavlink.MAVLink_global_position_int_message(1000, 473977000, 85456000, 510000, 20500, 300, 400,
                                                                  0, 9000))
            peer.send(mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 15800, 100, 73, 0, 0, 0, 0, 0, 0))
            peer.send(mavlink.MAVLink_named_value_float_message(1200, b"demand.0", 4.5))
            peer.send(mavlink.MAVLink_named_value_float_message(1300, b"demand.2", 1.25))
            peer.send(mavlink.MAVLink_mission_current_message(2, 5, 2, 1))
            peer.send(mavlink.MAVLink_mission_item_reached_message(1))
            peer.send(mavlink.MAVLink_mission_item_reached_message(1))  # repeated: one event
            peer.send(mavlink.MAVLink_statustext_message(4, b"Low battery", 0, 0))
            await wait_until(lambda: 3 in gl.vehicles() and gl.telemetry(3).named_values.get("demand.2") is not None)
            t = gl.telemetry(3)
            assert t.connected and t.armed and t.mode == "AUTO" and t.system_status == 4
            assert t.lat_deg == pytest.approx(47.3977) and t.lon_deg == pytest.approx(8.5456)
            assert t.rel_alt_m == pytest.approx(20.5) and t.alt_msl_m == pytest.approx(510.0)
            assert t.heading_deg == pytest.approx(90.0) and t.ground_speed_m_s == pytest.approx(5.0)
            assert t.battery_remaining_pct == 73 and t.battery_voltage_v == pytest.approx(15.8)
            assert t.mission_seq == 2 and t.mission_total == 5 and t.items_reached == (1,)
            assert t.named_values["demand.0"].value == pytest.approx(4.5)
            assert t.named_values["demand.0"].time_boot_ms == 1200
            # the station's heartbeat reaches the vehicle
            await wait_until(lambda: bool(peer.of_type("HEARTBEAT")))
            assert peer.of_type("HEARTBEAT")[0].type == mavlink.MAV_TYPE_GCS
            # silence: lost (by the link's own liveness tick); heard again: found
            clock.advance(0.45)
            assert gl.telemetry(3).connected
            clock.advance(0.15)
            assert not gl.telemetry(3).connected
            peer.heartbeat()
            await wait_until(lambda: gl.telemetry(3).connected)
        seen = events.pending()
        kinds = [type(e) for e in seen]
        assert kinds.count(VehicleFound) == 2 and kinds.count(VehicleLost) == 1
        assert [e.reconnected for e in seen if isinstance(e, VehicleFound)] == [False, True]
        assert kinds.count(MissionItemReached) == 1 and StatusText in kinds


async def test_two_vehicles_with_one_system_id_are_reported(udp_peer: Any, wait_until: Any) -> None:
    async with GroundLink("udpin:127.0.0.1:0") as gl:
        events = gl.events()
        async with udp_peer(gl.local_port, 5) as a, udp_peer(gl.local_port, 5) as b, \
                udp_peer(gl.local_port, 6) as c, udp_peer(gl.local_port, 6) as c_rebooted:
            c.heartbeat()  # a vehicle that comes back from another port is not a duplicate
            await gl.wait_vehicle(6, 5)
            c_rebooted.heartbeat()
            c_rebooted.heartbeat()
            a.heartbeat()
            await gl.wait_vehicle(5, 5)
            b.heartbeat()
            a.heartbeat()  # both keep sending
            seen: list[Any] = []

            def duplicate_reported() -> bool:
                seen.extend(events.pending())
                return any(isinstance(e, DuplicateSystemId) for e in seen)

            await wait_until(duplicate_reported)
            duplicates = [e for e in seen + events.pending() if isinstance(e, DuplicateSystemId)]
            assert [d.sysid for d in duplicates] == [5] and len(duplicates[0].addresses) == 2


async def test_an_upload_to_a_silent_vehicle_can_be_cancelled(udp_peer: Any, make_waypoints: Any,
                                                               wait_until: Any) -> None:
    async with GroundLink("udpin:127.0.0.1:0") as gl, udp_peer(gl.local_port, 4) as peer:
        peer.heartbeat()
        await gl.wait_vehicle(4, 5)
        task = asyncio.create_task(gl.upload_mission(4, make_waypoints(3)))
        await wait_until(lambda: bool(peer.of_type("MISSION_COUNT")))
        peer.send(mavlink.MAVLink_mission_request_int_message(255, 190, 0, 0))
        await wait_until(lambda: bool(peer.of_type("MISSION_ITEM_INT")))
        assert gl.cancel_transfer(4)
        with pytest.raises(TransferCancelled):
            await task
        await wait_until(lambda: bool(peer.of_type("MISSION_ACK")))
        assert peer.of_type("MISSION_ACK")[-1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
        # cancelling the awaiting task tells the vehicle too
        task = asyncio.create_task(gl.download_mission(4))
        await wait_until(lambda: bool(peer.of_type("MISSION_REQUEST_LIST")))
        peer.send(mavlink.MAVLink_mission_count_message(255, 190, 4, 0))
        await wait_until(lambda: bool(peer.of_type("MISSION_REQUEST_INT")))
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        await wait_until(lambda: len(peer.of_type("MISSION_ACK")) == 2)


async def test_signed_link_rejects_unsigned_wrong_key_and_replayed_packets(udp_peer: Any, wait_until: Any) -> None:
    key = bytes(range(32))
    async with GroundLink("udpin:127.0.0.1:0", sign_key=key) as gl:
        port = gl.local_port
        async with udp_peer(port, 8) as unsigned, udp_peer(port, 9, sign_key=bytes(32)) as wrong, \
                udp_peer(port, 10, sign_key=key) as good:
            unsigned.heartbeat()
            wrong.heartbeat()
            first = good.heartbeat()
            await gl.wait_vehicle(10, 5)
            await wait_until(lambda: gl.stats().bad_signatures >= 2)
            assert set(gl.vehicles()) == {10}
            good.heartbeat()
            await wait_until(lambda: gl.stats().packets_in >= 2)
            before = gl.stats().bad_signatures
            good.send_bytes(first)  # a replay: its timestamp is not newer than the last one seen
            await wait_until(lambda: gl.stats().bad_signatures == before + 1)
            # what the station sends is signed with the key
            await wait_until(lambda: bool(good.of_type("HEARTBEAT")))
            assert good.of_type("HEARTBEAT")[0].get_signed()
            assert not unsigned.of_type("HEARTBEAT")


async def test_tlog_records_all_traffic_readably_by_mavlogdump(mavsdk_vehicle: Any, make_waypoints: Any,
                                                                 tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    async with GroundLink("udpin:127.0.0.1:0", tlog=path) as gl, mavsdk_vehicle(gl.local_port, 7):
        await gl.wait_vehicle(7, 10)
        await gl.upload_mission(7, make_waypoints(5))
    script = Path(sys.executable).with_name("mavlogdump.py")
    env = {**os.environ, "MAVLINK20": "1"}
    out = subprocess.run([sys.executable, str(script), "--types", "MISSION_ITEM_INT,MISSION_COUNT,HEARTBEAT",
                          str(path)], capture_output=True, text=True, env=env, timeout=60, check=True).stdout
    lines = out.splitlines()
    assert sum("MISSION_ITEM_INT" in line for line in lines) == 5
    assert sum("MISSION_COUNT" in line for line in lines) == 1
    assert any("HEARTBEAT" in line and "type : 6," in line for line in lines)  # ours (MAV_TYPE_GCS)
    assert any("HEARTBEAT" in line and "type : 6," not in line for line in lines)  # the vehicle's


async def test_liveness_runs_on_the_injected_clock(udp_peer: Any, wait_until: Any) -> None:
    clock = FakeClock(50.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 2) as peer:
        events = gl.events()
        peer.heartbeat()
        await gl.wait_vehicle(2, 5)
        assert gl.telemetry(2).last_heartbeat == 50.0
        for _ in range(4):  # a vehicle heard every second stays connected however long it goes on
            clock.advance(1.0)
            peer.heartbeat()
            await wait_until(lambda: gl.telemetry(2).last_heartbeat == clock.now())
            assert gl.telemetry(2).connected
        silent_from = clock.now()
        clock.advance(4.9)
        assert gl.telemetry(2).connected  # 5 s is the default
        clock.advance(0.2)
        assert not gl.telemetry(2).connected  # the link's own 0.1 s tick saw it, with no real time passing
        lost = [e for e in events.pending() if isinstance(e, VehicleLost)]
        assert len(lost) == 1 and 5.0 <= lost[0].silent_s <= 5.1 + 1e-9
        assert lost[0].time == pytest.approx(silent_from + lost[0].silent_s)


async def test_the_station_heartbeat_is_1_hz(udp_peer: Any, wait_until: Any) -> None:
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 2) as peer:
        peer.heartbeat()
        await gl.wait_vehicle(2, 5)
        await wait_until(lambda: len(peer.of_type("HEARTBEAT")) == 1)  # one at once on discovery
        sent = gl.stats().packets_out
        for second in range(1, 6):  # then one a second of the link's clock
            clock.advance(0.5)
            assert gl.stats().packets_out == sent + second - 1
            clock.advance(0.5)
            assert gl.stats().packets_out == sent + second
        await wait_until(lambda: len(peer.of_type("HEARTBEAT")) == 6)
        assert {m.type for m in peer.of_type("HEARTBEAT")} == {mavlink.MAV_TYPE_GCS}


async def test_an_upload_to_a_silent_vehicle_resends_count_on_the_link_clock_then_times_out(
        udp_peer: Any, make_waypoints: Any, wait_until: Any) -> None:
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 4) as peer:
        peer.heartbeat()
        await gl.wait_vehicle(4, 5)
        upload = asyncio.create_task(gl.upload_mission(4, make_waypoints(3)))
        await wait_until(lambda: len(peer.of_type("MISSION_COUNT")) == 1)
        sent = gl.stats().packets_out
        clock.advance(HANDSHAKE_TIMEOUT_S * 0.9)
        assert gl.stats().packets_out == sent and not upload.done()
        clock.advance(HANDSHAKE_TIMEOUT_S * 0.1)
        assert gl.stats().packets_out == sent + 1  # the COUNT again, at its deadline
        clock.advance(HANDSHAKE_TIMEOUT_S * (1 + HANDSHAKE_RETRIES))
        with pytest.raises(LinkTimeout, match="mission upload") as caught:
            await upload
        assert caught.value.attempts == 1 + HANDSHAKE_RETRIES
        assert caught.value.waited_s == pytest.approx(HANDSHAKE_TIMEOUT_S * (1 + HANDSHAKE_RETRIES))
        await wait_until(lambda: len(peer.of_type("MISSION_COUNT")) == 1 + HANDSHAKE_RETRIES)


async def test_a_command_to_a_silent_vehicle_is_resent_on_the_link_clock_then_times_out(
        udp_peer: Any, wait_until: Any) -> None:
    clock = FakeClock(0.0)
    async with GroundLink("udpin:127.0.0.1:0", clock=clock) as gl, udp_peer(gl.local_port, 4) as peer:
        peer.heartbeat()
        await gl.wait_vehicle(4, 5)
        command = asyncio.create_task(gl.return_to_launch(4))
        await wait_until(lambda: len(peer.of_type("COMMAND_LONG")) == 1)
        clock.advance(TIMEOUT_S * (1 + MAX_RETRIES))
        with pytest.raises(LinkTimeout, match=f"command {mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH}"):
            await command
        await wait_until(lambda: len(peer.of_type("COMMAND_LONG")) == 1 + MAX_RETRIES)
        longs = peer.of_type("COMMAND_LONG")
        assert [m.confirmation for m in longs] == list(range(1 + MAX_RETRIES))
        assert {m.command for m in longs} == {mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH}


async def test_a_subscriber_that_falls_behind_gets_one_events_dropped(vehicle: Any) -> None:
    clock = FakeClock(3.0)
    gl = GroundLink("udpin:127.0.0.1:0", clock=clock, event_queue_size=2)  # not opened: fed by hand
    events = gl.events()
    heartbeat = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, mavlink.MAV_STATE_STANDBY, 3)
    for sysid in range(1, 6):
        gl.on_datagram(vehicle(sysid).wire(heartbeat), ("127.0.0.1", 5000 + sysid))
    clock.advance(1.0)
    got = []
    async for event in events:
        got.append(event)
        if len(got) == 3:
            events.close()
    assert isinstance(got[0], EventsDropped) and got[0].count == 3 and got[0].time == 4.0
    assert [type(e) for e in got[1:]] == [VehicleFound, VehicleFound] and [e.sysid for e in got[1:]] == [4, 5]
    await gl.close()
    async for _ in gl.events():  # a link closed: its streams end at once
        raise AssertionError("a closed link has no events")
