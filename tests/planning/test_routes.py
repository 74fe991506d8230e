"""Plan → per-drone missions: nearest units, short routes, valid items, QGC WPL 110 and .plan export."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavwp

import link
from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.mission import GeoPoint, WorkUnit, find_mission, load_mission, parse_mission, work_units
from swarm_alloc.mission.export import to_qgc_plan, to_qgc_wpl, write_mission_files
from swarm_alloc.mission.model import MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT
from swarm_alloc.planning.routes import assign_units, order_route, plan_missions, route_cost, validate_items

MISSION = """
schema = "swarm-alloc/mission"
version = 1
name = "routes"
[origin]
lat = 47.0
lon = 8.0
alt = 400.0
[fleet.defaults]
wh_per_km = 10.0
hover_w = 360.0
speed_mps = 10.0
[[fleet.drones]]
sysid = 1
home = { east_m = 0.0, north_m = 0.0 }
[[fleet.drones]]
sysid = 2
home = { east_m = 1000.0, north_m = 0.0 }
flavor = "ardupilot"
[[classes]]
name = "a"
area = { east_m = 500.0, north_m = 0.0, radius_m = 600.0 }
hold_s = 10.0
altitude_m = 25.0
acceptance_m = 3.0
"""


def unit(uid: int, origin: GeoPoint, east: float, north: float, class_index: int = 0) -> WorkUnit:
    return WorkUnit(uid, class_index, origin.offset(east, north), 0.0, 10.0, 25.0, 3.0)


@pytest.fixture
def mission():  # type: ignore[no-untyped-def]
    return parse_mission(MISSION, "routes.toml")


def test_each_drone_gets_its_nearest_units(mission) -> None:  # type: ignore[no-untyped-def]
    o = mission.origin
    units = [unit(0, o, 100, 0), unit(1, o, 900, 0), unit(2, o, 200, 0), unit(3, o, 800, 50), unit(4, o, 500, 0)]
    chosen, shortfall = assign_units(np.array([[2, 2]]), units, [d.home for d in mission.drones])
    assert sorted(u.uid for u in chosen[0]) == [0, 2]
    assert sorted(u.uid for u in chosen[1]) == [1, 3]
    assert shortfall == [0]
    chosen, shortfall = assign_units(np.array([[4, 3]]), units, [d.home for d in mission.drones], taken={4})
    assert sum(len(c) for c in chosen) == 4 and shortfall == [3]
    assert all(u.uid != 4 for c in chosen for u in c)


def test_the_route_is_as_short_as_the_best_permutation_on_small_sets() -> None:
    origin = GeoPoint(47.0, 8.0, 0.0)
    rng = np.random.default_rng(5)
    for _trial in range(20):
        points = rng.uniform(-800, 800, size=(6, 2))
        units = [unit(k, origin, float(e), float(n)) for k, (e, n) in enumerate(points)]

        def length(order: list[WorkUnit]) -> float:
            path = [origin, *(u.position for u in order), origin]
            return sum(path[k].distance_to(path[k + 1]) for k in range(len(path) - 1))

        best = min(length(list(p)) for p in itertools.permutations(units))
        got = order_route(origin, units, origin)
        assert sorted(u.uid for u in got) == list(range(6))
        assert length(got) <= best * 1.05  # 2-opt is within a few % of the optimum on 6 points


def test_px4_and_ardupilot_items_have_the_documented_shape(mission) -> None:  # type: ignore[no-untyped-def]
    o = mission.origin
    units = [unit(0, o, 100, 0), unit(1, o, 200, 0), unit(2, o, 900, 0), unit(3, o, 950, 100)]
    plan = plan_missions(mission, np.array([[2, 2]]), units)
    px4, ardupilot = plan.by_sysid()[1], plan.by_sysid()[2]
    assert [i.command for i in px4.items] == [
        MAV_CMD_NAV_TAKEOFF,
        MAV_CMD_NAV_WAYPOINT,
        MAV_CMD_NAV_WAYPOINT,
        MAV_CMD_NAV_RETURN_TO_LAUNCH,
    ]
    home = ardupilot.items[0]
    assert home.command == MAV_CMD_NAV_WAYPOINT and home.frame == 0 and home.z == pytest.approx(400.0)
    assert (home.x, home.y) == (round(mission.drones[1].home.lat * 1e7), round(mission.drones[1].home.lon * 1e7))
    assert [i.command for i in ardupilot.items[1:]] == [i.command for i in px4.items]
    for dm in (px4, ardupilot):
        assert [i.seq for i in dm.items] == list(range(len(dm.items)))
        assert [i.current for i in dm.items] == [1] + [0] * (len(dm.items) - 1)
        for seq, uid in dm.seq_units.items():
            item, target = dm.items[seq], next(u for u in units if u.uid == uid)
            assert (item.param1, item.param2, item.z) == (10.0, 3.0, 25.0)
            assert (item.x, item.y) == (round(target.position.lat * 1e7), round(target.position.lon * 1e7))
            assert item.frame == 6 and math.isnan(item.param4)
    assert sorted(px4.seq_units.values()) == [0, 1] and sorted(ardupilot.seq_units.values()) == [2, 3]
    assert plan.shortfall == (0,)


def test_an_airborne_drone_gets_no_takeoff_and_starts_where_it_is(mission) -> None:  # type: ignore[no-untyped-def]
    o = mission.origin
    units = [unit(0, o, 100, 0), unit(1, o, 900, 0)]
    here = o.offset(300, 300)
    plan = plan_missions(
        mission, np.array([[1, 1]]), units, positions=[here, mission.drones[1].home], airborne=[True, False]
    )
    first = plan.by_sysid()[1]
    assert first.items[0].command == MAV_CMD_NAV_WAYPOINT and first.start == here
    assert MAV_CMD_NAV_TAKEOFF not in [i.command for i in first.items]


def test_units_are_dropped_until_the_route_fits_the_energy(mission) -> None:  # type: ignore[no-untyped-def]
    o = mission.origin
    units = [unit(0, o, 100, 0), unit(1, o, 150, 50), unit(2, o, 0, 1500)]
    full = plan_missions(mission, np.array([[3, 0]]), units).missions[0]
    budget = full.energy_wh - 1.0
    fitted = plan_missions(mission, np.array([[3, 0]]), units, available_wh=[budget, 0.0])
    kept = fitted.missions[0]
    assert [u.uid for u in fitted.dropped] == [2]  # the far unit saves the most
    assert kept.energy_wh <= budget and sorted(u.uid for u in kept.units) == [0, 1]
    assert kept.energy_wh == pytest.approx(
        route_cost(mission.drones[0], o.offset(0, 0), kept.units, airborne=False)[1], rel=1e-3
    )


def test_items_build_link_mission_items_that_link_accepts() -> None:
    mission = load_mission(find_mission("demo"))
    open_units = [u for u in work_units(mission) if u.appear_s == 0]
    flows = np.zeros((mission.m, mission.n), dtype=np.int64)
    flows[0, :] = 1
    flows[1, 4] = 2
    plan = plan_missions(mission, flows, open_units)
    assert len(plan.missions) == mission.n
    for dm in plan.missions:
        wire = [link.MissionItem(**asdict(item)) for item in dm.items]
        link.validate_mission(wire)


def test_validation_names_the_bad_item(mission) -> None:  # type: ignore[no-untyped-def]
    o = mission.origin
    items = plan_missions(mission, np.array([[1, 0]]), [unit(0, o, 100, 0)]).missions[0].items
    validate_items(items)
    with pytest.raises(InvalidProblemError, match=r"items\[1\]\.seq: expected 1"):
        validate_items([items[0], items[2]])
    with pytest.raises(InvalidProblemError, match="exactly one item with current=1"):
        validate_items([items[0], items[1].__class__(**{**asdict(items[1]), "current": 1}), items[2]])
    with pytest.raises(InvalidProblemError, match="expected the last item to return to launch"):
        validate_items(items[:2])
    with pytest.raises(InvalidProblemError, match=r"flows: expected shape \(1, 2\)"):
        plan_missions(mission, np.array([[1, 0, 0]]), [])


def test_wpl_export_reads_back_with_pymavlink(mission, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    o = mission.origin
    units = [unit(0, o, 100, 0), unit(1, o, 200, 40), unit(2, o, 900, 0)]
    plan = plan_missions(mission, np.array([[2, 1]]), units)
    for dm in plan.missions:
        path = tmp_path / f"{dm.sysid}.waypoints"
        path.write_text(to_qgc_wpl(dm))
        loader = mavwp.MAVWPLoader()
        count = loader.load(str(path))
        offset = 0 if dm.flavor == "ardupilot" else 1  # a PX4 mission gets home prepended
        assert count == len(dm.items) + offset
        home = loader.wp(0)
        assert (home.x, home.y, home.z) == pytest.approx((dm.home.lat, dm.home.lon, dm.home.alt), abs=1e-6)
        for item in dm.items:
            back = loader.wp(item.seq + offset)
            assert back.command == item.command
            assert back.frame == {6: 3}.get(item.frame, item.frame)
            if item.command != MAV_CMD_NAV_RETURN_TO_LAUNCH:
                assert back.x == pytest.approx(item.x / 1e7, abs=2e-7)
                assert back.y == pytest.approx(item.y / 1e7, abs=2e-7)
                assert back.z == pytest.approx(item.z)
            assert back.param1 == pytest.approx(item.param1)


def test_plan_export_is_strict_json_with_home_outside_the_items(mission, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    o = mission.origin
    plan = plan_missions(mission, np.array([[1, 1]]), [unit(0, o, 100, 0), unit(1, o, 900, 0)])
    ardupilot = plan.by_sysid()[2]
    document = to_qgc_plan(ardupilot, cruise_speed=10.0)
    text = json.dumps(document, allow_nan=False)
    assert json.loads(text)["fileType"] == "Plan"
    items = document["mission"]["items"]
    assert len(items) == len(ardupilot.items) - 1  # the home item became plannedHomePosition
    assert document["mission"]["plannedHomePosition"] == pytest.approx([ardupilot.home.lat, ardupilot.home.lon, 400.0])
    assert document["mission"]["firmwareType"] == 3
    assert [i["command"] for i in items] == [22, 16, 20]
    assert items[1]["params"][3] is None and items[1]["params"][0] == 10.0
    written = write_mission_files(mission, plan, tmp_path / "out", prefix="cycle-1-")
    assert sorted(p.name for p in written) == [
        "cycle-1-drone-1.plan",
        "cycle-1-drone-1.waypoints",
        "cycle-1-drone-2.plan",
        "cycle-1-drone-2.waypoints",
    ]
    assert all(p.read_text().strip() for p in written)


def test_any_plan_gives_valid_missions_using_each_unit_once() -> None:
    from hypothesis import given, settings
    from hypothesis import strategies as st

    mission = load_mission(find_mission("demo"))
    units = work_units(mission)

    @settings(max_examples=40, deadline=None)
    @given(
        st.lists(st.integers(0, 4), min_size=mission.m * mission.n, max_size=mission.m * mission.n),
        st.integers(0, len(units) - 1),
    )
    def check(cells: list[int], cut: int) -> None:
        flows = np.array(cells, dtype=np.int64).reshape(mission.m, mission.n)
        open_units = units[cut : cut + 40]
        plan = plan_missions(mission, flows, open_units, available_wh=[200.0] * mission.n)
        used = [u.uid for dm in plan.missions for u in dm.units]
        assert len(used) == len(set(used))
        assert all(u.uid in {o.uid for o in open_units} for dm in plan.missions for u in dm.units)
        for dm in plan.missions:
            validate_items(dm.items)
            link.validate_mission([link.MissionItem(**asdict(item)) for item in dm.items])
            assert dm.energy_wh <= 200.0 + 1e-9
            j = mission.drone_index(dm.sysid)
            for i in range(mission.m):
                assert sum(1 for u in dm.units if u.class_index == i) <= flows[i, j]
        flown = sum(len(dm.units) for dm in plan.missions) + len(plan.dropped)
        assert flown + sum(plan.shortfall) + sum(plan.incapable) == int(flows.sum())
        for dm in plan.missions:
            drone = mission.drones[mission.drone_index(dm.sysid)]
            assert all(u.class_index in drone.capabilities for u in dm.units)

    check()


def test_distances_are_the_geodesys_bit_for_bit() -> None:
    from swarm_alloc.mission.geodesy import haversine_m
    from swarm_alloc.planning.routes import distances_m

    rng = np.random.default_rng(5)
    lat1, lon1, lat2, lon2 = (47.4 + rng.normal(0, 0.03, 2000) for _ in range(4))
    lat2[:10] = lat1[:10]  # zero distances too
    expected = [haversine_m(*p) for p in zip(lat1.tolist(), lon1.tolist(), lat2.tolist(), lon2.tolist(), strict=True)]
    assert distances_m(lat1, lon1, lat2, lon2).tolist() == expected
    assert distances_m(lat1[:3, None], lon1[:3, None], lat2[None, :4], lon2[None, :4]).shape == (3, 4)


def _greedy_reference(
    flows: np.ndarray, open_units: list[WorkUnit], positions: list[GeoPoint], taken: set[int]
) -> tuple[list[list[WorkUnit]], list[int]]:
    """assign_units as its docstring says it, the slow way: per class every (distance, drone, uid, unit order)
    pair from geodesy's distance, sorted, taken while the drone wants units and the uid is free."""
    m, n = flows.shape
    chosen: list[list[WorkUnit]] = [[] for _ in range(n)]
    shortfall = []
    for i in range(m):
        free = [u for u in open_units if u.class_index == i and u.uid not in taken]
        quota = {j: int(flows[i, j]) for j in range(n) if flows[i, j] > 0}
        pairs = sorted((positions[j].distance_to(u.position), j, u.uid, k) for j in quota for k, u in enumerate(free))
        used: set[int] = set()
        for _d, j, uid, k in pairs:
            if quota[j] > 0 and uid not in used:
                chosen[j].append(free[k])
                used.add(uid)
                quota[j] -= 1
        shortfall.append(sum(quota.values()))
    return chosen, shortfall


def test_units_are_assigned_as_the_plain_greedy_assigns_them() -> None:
    origin = GeoPoint(47.0, 8.0, 0.0)
    rng = np.random.default_rng(14)
    for _trial in range(200):
        m, n = int(rng.integers(1, 4)), int(rng.integers(1, 8))
        grid = lambda: (float(rng.integers(-4, 5)) * 100, float(rng.integers(-4, 5)) * 100)  # noqa: E731  ties
        units = [
            unit(int(rng.integers(0, 25)), origin, *grid(), int(rng.integers(0, m + 1)))  # some uids twice
            for _ in range(int(rng.integers(0, 30)))
        ]
        positions = [origin.offset(*grid()) for _ in range(n)]
        flows = rng.integers(0, 4, size=(m, n))
        taken = set(rng.integers(0, 25, size=3).tolist())
        got = assign_units(flows, units, positions, taken=taken)
        assert got == _greedy_reference(flows, units, positions, taken)


def test_the_plan_flies_the_routes_order_route_fit_energy_and_route_cost_give_drone_by_drone() -> None:
    from swarm_alloc.planning.routes import fit_energy

    mission = load_mission(find_mission("demo"))
    units = work_units(mission)
    rng = np.random.default_rng(3)
    for _trial in range(30):
        flows = rng.integers(0, 4, size=(mission.m, mission.n))
        wh = rng.uniform(20.0, 400.0, size=mission.n).tolist()
        airborne = (rng.uniform(size=mission.n) < 0.3).tolist()
        where = [d.home.offset(float(rng.uniform(-300, 300)), float(rng.uniform(-300, 300))) for d in mission.drones]
        plan = plan_missions(mission, flows, units, positions=where, airborne=airborne, available_wh=wh)
        capable = np.array([[i in d.capabilities for d in mission.drones] for i in range(mission.m)])
        chosen, _ = assign_units(np.where(capable, flows, 0), units, where)
        expected = {}
        for j, drone in enumerate(mission.drones):
            route = order_route(where[j], chosen[j], drone.home)
            route, _dropped = fit_energy(drone, where[j], route, wh[j], airborne=airborne[j])
            if route:
                expected[drone.sysid] = (route, route_cost(drone, where[j], route, airborne=airborne[j]))
        got = {dm.sysid: (list(dm.units), (dm.length_m, dm.energy_wh, dm.duration_s)) for dm in plan.missions}
        assert got == expected  # the same units in the same order, the same floats bit for bit
