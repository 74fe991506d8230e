"""The vehicle model as a pure step(dt): modes, mission flight, battery, landing."""

from __future__ import annotations

import dataclasses

from pymavlink.dialects.v20 import common as M

from sitl_mock.geo import distance_m, offset
from sitl_mock.mission_items import MissionItem
from sitl_mock.scenario import VehicleSpec
from sitl_mock.vehicle import ItemReached, Mode, StatusText, Vehicle

HOME = (47.397742, 8.545594, 488.0)
SPEC = VehicleSpec(1, *HOME, speed=10.0, climb_rate=3.0, battery_wh=80.0, energy_per_m=0.01,
                   energy_per_hover_s=0.04, reserve=0.2)
DT = 0.05


def waypoint(seq: int, north: float, east: float, height: float, hold: float = 0.0,
             command: int = M.MAV_CMD_NAV_WAYPOINT) -> MissionItem:
    lat, lon = offset(HOME[0], HOME[1], north, east)
    return MissionItem(seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 1, hold, 0.0, 0.0, 0.0,
                       round(lat * 1e7), round(lon * 1e7), height)


def run(vehicle: Vehicle, seconds: float) -> list[object]:
    events: list[object] = []
    for _ in range(round(seconds / DT)):
        events.extend(vehicle.step(DT))
    return events


def test_takeoff_climbs_to_the_asked_altitude_then_holds() -> None:
    vehicle = Vehicle(SPEC)
    assert vehicle.takeoff(HOME[2] + 10) == M.MAV_RESULT_DENIED  # not armed
    assert vehicle.arm() == M.MAV_RESULT_ACCEPTED
    assert vehicle.takeoff(HOME[2] + 10) == M.MAV_RESULT_ACCEPTED
    run(vehicle, 2.0)
    assert 5.0 < vehicle.rel_alt < 7.0 and not vehicle.landed  # 3 m/s
    run(vehicle, 3.0)
    assert vehicle.mode is Mode.HOLD and abs(vehicle.rel_alt - 10.0) < 0.6
    assert distance_m(HOME[0], HOME[1], vehicle.lat, vehicle.lon) < 0.01


def test_mission_reaches_every_item_in_order_with_hold_times() -> None:
    vehicle = Vehicle(SPEC)
    vehicle.load_mission([waypoint(0, 0, 0, 10), waypoint(1, 100, 0, 10, hold=3.0), waypoint(2, 100, 50, 10),
                          waypoint(3, 0, 0, 0, command=M.MAV_CMD_NAV_LAND)])
    vehicle.arm()
    assert vehicle.set_mode(Mode.MISSION) == M.MAV_RESULT_ACCEPTED
    events = run(vehicle, 60.0)
    reached = [e.seq for e in events if isinstance(e, ItemReached)]
    assert reached == [0, 1, 2, 3]
    assert vehicle.landed and not vehicle.armed and vehicle.mission_complete
    assert vehicle.mission_state == M.MISSION_STATE_COMPLETE
    # 100 m north + 50 m east + back ≈ 262 m, plus climbs and the descent
    assert 270 < vehicle.distance_m < 300


def test_waypoint_hold_time_delays_the_next_item() -> None:
    vehicle = Vehicle(SPEC)
    vehicle.load_mission([waypoint(0, 0, 0, 5, hold=4.0), waypoint(1, 0, 0, 6)])
    vehicle.arm()
    vehicle.set_mode(Mode.MISSION)
    times = {}
    for i in range(400):
        for event in vehicle.step(DT):
            if isinstance(event, ItemReached):
                times[event.seq] = (i + 1) * DT
    assert times[1] - times[0] > 4.0


def test_battery_drains_with_distance_and_hover_and_reserve_triggers_rtl() -> None:
    spec = dataclasses.replace(SPEC, battery_wh=4.0, energy_per_hover_s=0.01, energy_per_m=0.002, reserve=0.6)
    vehicle = Vehicle(spec)
    vehicle.load_mission([waypoint(0, 2000, 0, 20)])
    vehicle.arm()
    vehicle.set_mode(Mode.MISSION)
    events = run(vehicle, 60.0)
    texts = [e.text for e in events if isinstance(e, StatusText)]
    assert "Battery reserve reached: returning" in texts
    assert vehicle.mode in (Mode.RTL,) or vehicle.landed
    run(vehicle, 120.0)
    assert vehicle.landed and not vehicle.armed
    assert distance_m(HOME[0], HOME[1], vehicle.lat, vehicle.lon) < SPEC.acceptance_radius_m
    assert 0.0 < vehicle.battery_fraction < 0.6


def test_arming_is_denied_at_the_reserve_and_disarm_in_the_air_needs_force() -> None:
    vehicle = Vehicle(SPEC)
    vehicle.arm()
    vehicle.takeoff(None)
    run(vehicle, 3.0)
    assert vehicle.disarm() == M.MAV_RESULT_DENIED
    assert vehicle.disarm(force=True) == M.MAV_RESULT_ACCEPTED and vehicle.landed
    vehicle.energy_wh = 0.1 * SPEC.battery_wh
    assert vehicle.arm() == M.MAV_RESULT_DENIED


def test_rtl_climbs_flies_home_and_lands() -> None:
    vehicle = Vehicle(SPEC)
    vehicle.load_mission([waypoint(0, 200, 200, 5)])
    vehicle.arm()
    vehicle.set_mode(Mode.MISSION)
    run(vehicle, 15.0)
    assert distance_m(HOME[0], HOME[1], vehicle.lat, vehicle.lon) > 50
    vehicle.set_mode(Mode.RTL)
    max_alt = 0.0
    for _ in range(round(40 / DT)):
        vehicle.step(DT)
        max_alt = max(max_alt, vehicle.rel_alt)
    assert max_alt >= 14.9 and vehicle.landed
    assert vehicle.mission_state == M.MISSION_STATE_PAUSED


def test_do_jump_repeats_and_change_speed_applies() -> None:
    vehicle = Vehicle(SPEC)
    jump = MissionItem(2, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_JUMP, 0, 1, 1.0, 2.0, 0, 0, 0, 0, 0.0)
    speed = MissionItem(0, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1.0, 4.0, -1, 0, 0, 0, 0.0)
    vehicle.load_mission([speed, waypoint(1, 20, 0, 5), jump, waypoint(3, 0, 0, 5)])
    vehicle.arm()
    vehicle.set_mode(Mode.MISSION)
    events = run(vehicle, 60.0)
    reached = [e.seq for e in events if isinstance(e, ItemReached)]
    assert reached == [0, 1, 2, 1, 2, 1, 2, 3]
    assert vehicle.speed == 4.0


def test_dead_vehicle_does_not_move() -> None:
    vehicle = Vehicle(SPEC)
    vehicle.arm()
    vehicle.takeoff(HOME[2] + 5)
    run(vehicle, 1.0)
    alt = vehicle.alt
    vehicle.kill()
    assert run(vehicle, 1.0) == [] and vehicle.alt == alt
    assert vehicle.arm() == M.MAV_RESULT_FAILED


def test_takeoff_below_the_minimum_height_goes_to_the_minimum_as_px4_does() -> None:
    vehicle = Vehicle(SPEC)
    vehicle.arm()
    assert vehicle.takeoff(10.0) == M.MAV_RESULT_ACCEPTED  # 10 m AMSL is below home: a relative height was meant
    events = run(vehicle, 3.0)
    assert any(isinstance(e, StatusText) and "below" in e.text for e in events)
    assert vehicle.mode is Mode.HOLD and abs(vehicle.rel_alt - 2.5) < 0.6
