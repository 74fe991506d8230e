"""The situation {a, b} from fleet snapshots: smoothed demand in whole units, capacity from battery and health."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.value_model import unit_energy_wh
from swarm_alloc.mission import parse_mission
from swarm_alloc.planning.situation import (
    DemandReading,
    DroneSnapshot,
    FleetSnapshot,
    SituationBuilder,
    demand_name,
    parse_demand_name,
    snapshot_of_homes,
)

MISSION = """
schema = "swarm-alloc/mission"
version = 1
name = "s"
[origin]
lat = 47.0
lon = 8.0
[sensing]
noise_sigma = 0.5
[situation]
low_battery_pct = 30.0
demand_threshold = 1.5
max_units_per_drone = 6
[fleet.defaults]
battery_wh = 300.0
wh_per_km = 20.0
hover_w = 360.0
reserve_pct = 20.0
[[fleet.drones]]
sysid = 1
home = { east_m = 0.0, north_m = 0.0 }
[[fleet.drones]]
sysid = 2
home = { east_m = 0.0, north_m = 0.0 }
capabilities = ["b"]
[[fleet.drones]]
sysid = 3
home = { east_m = 0.0, north_m = 0.0 }
[[classes]]
name = "a"
area = { east_m = 1000.0, north_m = 0.0, radius_m = 100.0 }
hold_s = 30.0
[[classes]]
name = "b"
area = { east_m = 0.0, north_m = 2000.0, radius_m = 0.0 }
hold_s = 10.0
"""


def snapshot(time_s: float, levels: list[float], **per_drone: dict[str, object]) -> FleetSnapshot:
    drones = []
    for sysid in (1, 2, 3):
        fields: dict[str, object] = {"lat": 47.0, "lon": 8.0, "alt": 0.0, "battery_pct": 100.0}
        fields.update(per_drone.get(f"d{sysid}", {}))
        readings = tuple(DemandReading(k, v, time_s) for k, v in enumerate(levels))
        drones.append(DroneSnapshot(sysid, demand=readings, **fields))  # type: ignore[arg-type]
    return FleetSnapshot(time_s, tuple(drones))


def test_demand_names_follow_the_shared_convention() -> None:
    assert demand_name(3) == "demand.3" and len(demand_name(999)) <= 10
    assert parse_demand_name("demand.3") == 3 and parse_demand_name("demand.3\x00") == 3
    assert parse_demand_name("demandx") is None and parse_demand_name("batt.1") is None
    drone = DroneSnapshot.from_named_values(
        4, 47.0, 8.0, 10.0, 80.0, {"demand.1": (2.5, 9.0), "wind": (3.0, 9.0), "demand.0": (1.0, 8.0)}
    )
    assert drone.demand == (DemandReading(0, 1.0, 8.0), DemandReading(1, 2.5, 9.0))


def test_supply_is_smoothed_demand_in_whole_units_minus_work_in_flight() -> None:
    builder = SituationBuilder(parse_mission(MISSION, "s.toml"))
    for t in range(10):
        builder.observe(snapshot(float(t), [4.2, 6.8]))
    situation = builder.situation(snapshot(10.0, [4.2, 6.8]), committed=[1, 0])
    assert situation.supply.dtype == np.int64
    assert situation.supply.tolist() == [3, 7]
    assert situation.smoothed == pytest.approx([4.2, 6.8], abs=0.05)
    assert situation.raw == pytest.approx([4.2, 6.8])
    assert situation.committed.tolist() == [1, 0]


def test_capacity_follows_battery_reserve_and_unit_energy() -> None:
    mission = parse_mission(MISSION, "s.toml")
    builder = SituationBuilder(mission)
    situation = builder.situation(snapshot(0.0, [3.0, 0.0], d1={"battery_pct": 35.0}))
    # drone 1: W = 300 Wh · (35 − 20) / 100 = 45 Wh; only class a has work, so Ē = E_a
    energy = unit_energy_wh(mission.drones[0], mission.classes[0], mission.drones[0].home, 6)
    assert situation.available_wh[0] == pytest.approx(45.0)
    assert situation.unit_energy_wh[0] == pytest.approx(energy, rel=1e-3)
    assert situation.demand[0] == math.floor(45.0 / energy) < 3  # energy binds, not the work
    # drone 2 serves only class b, which has no work
    assert situation.demand[1] == 0 and situation.reasons[1] == "no work it can do"


def test_capacity_is_capped_per_sortie_and_by_the_work_a_drone_can_do() -> None:
    builder = SituationBuilder(parse_mission(MISSION, "s.toml"))
    situation = builder.situation(snapshot(0.0, [20.0, 2.0]))
    assert situation.demand[0] == 6  # the sortie cap
    assert situation.demand[1] == 2  # all the class-b work there is
    assert situation.reasons == ("ok", "ok", "ok")


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        ({"lost": True}, "lost"),
        ({"busy": True}, "busy"),
        ({"battery_pct": 29.0}, "low battery"),
        ({"battery_pct": math.nan}, "no battery data"),
    ],
)
def test_an_unhealthy_or_busy_drone_takes_no_work(fields: dict[str, object], reason: str) -> None:
    builder = SituationBuilder(parse_mission(MISSION, "s.toml"))
    situation = builder.situation(snapshot(0.0, [5.0, 5.0], d3=fields))
    assert situation.demand[2] == 0 and situation.reasons[2] == reason
    assert situation.demand[0] > 0


def test_a_drone_missing_from_the_snapshot_counts_as_lost_and_a_stranger_is_refused() -> None:
    builder = SituationBuilder(parse_mission(MISSION, "s.toml"))
    full = snapshot(0.0, [5.0, 5.0])
    situation = builder.situation(FleetSnapshot(0.0, full.drones[:2]))
    assert situation.reasons[2] == "lost"
    stranger = FleetSnapshot(1.0, (DroneSnapshot(9, 47.0, 8.0, 0.0, 90.0),))
    with pytest.raises(InvalidProblemError, match="system id 9 is not in the mission's fleet"):
        builder.situation(stranger)


def test_before_any_reading_there_is_no_demand() -> None:
    mission = parse_mission(MISSION, "s.toml")
    situation = SituationBuilder(mission).situation(snapshot_of_homes(mission))
    assert situation.supply.tolist() == [0, 0]
    assert np.all(np.isnan(situation.smoothed))


def test_the_fleet_at_once_has_every_drones_numbers_bit_for_bit() -> None:
    from swarm_alloc.bench.station import widened_mission_text
    from swarm_alloc.mission import find_mission
    from swarm_alloc.planning.situation import drone_capacity, fleet_capacity, unit_energies

    # ten classes: a general drone's mean energy over ten of them is a pairwise sum, a scout's over five is not
    mission = parse_mission(widened_mission_text(find_mission("survey-10").read_text(), 30, 10), "wide.toml")
    rng = np.random.default_rng(12)
    snaps: list[DroneSnapshot | None] = []
    for d in mission.drones:
        lat = math.nan if rng.uniform() < 0.2 else d.home.lat + rng.normal(0, 2e-3)
        pct = float(rng.choice([math.nan, rng.uniform(0, 100), 24.0, 100.0]))
        why = "PreArm: Need Position Estimate" if rng.uniform() < 0.1 else ""
        snaps.append(None if rng.uniform() < 0.1 else DroneSnapshot(d.sysid, lat, d.home.lon, 30.0, pct,
                                                                   lost=bool(rng.uniform() < 0.05),
                                                                   busy=bool(rng.uniform() < 0.2), not_ready=why))
    supply = rng.integers(0, 12, mission.m)
    supply[3] = 0
    b, w, e, reasons = fleet_capacity(mission, snaps, supply)
    for j, snap in enumerate(snaps):
        one = (0, 0.0, math.nan, "lost") if snap is None else drone_capacity(mission, j, snap, supply)
        assert (int(b[j]), reasons[j]) == (one[0], one[3])
        assert float(w[j]) == one[1] and (float(e[j]) == one[2] or (math.isnan(one[2]) and math.isnan(e[j])))
    assert {"ok", "lost", "busy", "no battery data", "not ready: PreArm: Need Position Estimate"} <= set(reasons)
    lat = np.array([d.home.lat for d in mission.drones])
    lon = np.array([d.home.lon for d in mission.drones])
    energies = unit_energies(mission, lat, lon)
    assert energies.tolist() == [[unit_energy_wh(d, c, d.home, 5) for c in mission.classes] for d in mission.drones]
