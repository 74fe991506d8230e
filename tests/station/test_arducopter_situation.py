"""What a fleet of real autopilots changes in the situation: the mission's sites are the demand of classes no
vehicle senses (sensed demand refines it where one does), a vehicle that is not ready gets no work and says why,
"nothing can be planned" names each class's and drone's reason, and a one-drone, one-class mission plans."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from swarm_alloc.learning.estimators.fixed import FixedEstimator, learnable
from swarm_alloc.learning.value_model import prior_matrix
from swarm_alloc.mission import load_mission
from swarm_alloc.planning.blockers import why_nothing
from swarm_alloc.planning.decision import DecisionCore
from swarm_alloc.planning.situation import (
    DemandReading,
    DroneSnapshot,
    FleetSnapshot,
    SituationBuilder,
)

from .arducopter_support import ardupilot_demo

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def fleet(mission: object, *, battery: float = 90.0, not_ready: str = "", demand: tuple[DemandReading, ...] = (),
          t: float = 10.0) -> FleetSnapshot:
    drones = mission.drones  # type: ignore[attr-defined]
    return FleetSnapshot(t, tuple(
        DroneSnapshot(d.sysid, d.home.lat, d.home.lon, 0.0, battery, not_ready=not_ready,
                      demand=demand if j == 0 else ()) for j, d in enumerate(drones)))


def test_known_sites_are_the_demand_of_classes_never_sensed() -> None:
    mission = load_mission(MISSIONS / "demo.toml")
    builder = SituationBuilder(mission)
    situation = builder.situation(fleet(mission), known=[6, 5, 4])
    assert situation.supply.tolist() == [6, 5, 4]
    assert SituationBuilder(mission).situation(fleet(mission)).supply.tolist() == [0, 0, 0]  # none known: none


def test_sensed_demand_refines_the_known_sites_where_a_class_is_sensed() -> None:
    mission = load_mission(MISSIONS / "demo.toml")
    builder = SituationBuilder(mission)
    readings = tuple(DemandReading(1, 9.0, 10.0 + k) for k in range(1))
    situation = builder.situation(fleet(mission, demand=readings), known=[6, 5, 4])
    assert situation.supply[0] == 6 and situation.supply[2] == 4
    assert situation.supply[1] == round(situation.smoothed[1]) and math.isfinite(situation.smoothed[1])
    assert situation.supply[1] != 5


def test_a_vehicle_that_is_not_ready_gets_no_work_and_its_reason_is_told(tmp_path: Path) -> None:
    mission = load_mission(ardupilot_demo(tmp_path, 3))
    builder = SituationBuilder(mission)
    situation = builder.situation(fleet(mission, not_ready="PreArm: Need Position Estimate"), known=[3, 2, 1])
    assert situation.demand.tolist() == [0, 0, 0]
    assert set(situation.reasons) == {"not ready: PreArm: Need Position Estimate"}
    blockers = why_nothing(mission, situation, sensed=[False, False, False])
    assert blockers is not None
    assert blockers.drones == {1: "not ready: PreArm: Need Position Estimate",
                               2: "not ready: PreArm: Need Position Estimate",
                               3: "not ready: PreArm: Need Position Estimate"}
    assert "no drone that can do them has room" in blockers.classes["inspect"]
    assert "not ready: PreArm: Need Position Estimate" in blockers.line()


def test_nothing_to_plan_names_each_class_and_drone() -> None:
    mission = load_mission(MISSIONS / "demo.toml")
    builder = SituationBuilder(mission)
    snapshot = fleet(mission, battery=math.nan)
    situation = builder.situation(snapshot, known=[0, 0, 0])
    blockers = why_nothing(mission, situation, sensed=[False, False, False])
    assert blockers is not None
    assert set(blockers.classes.values()) == {"no demand (never sensed, no open site)"}
    assert set(blockers.drones.values()) == {"no battery data"}
    ok = builder.situation(fleet(mission), known=[2, 0, 0])
    assert why_nothing(mission, ok, sensed=[False, False, False]) is None


def test_one_drone_and_one_class_plan_without_learning(tmp_path: Path) -> None:
    text = (MISSIONS / "demo.toml").read_text()
    head, _, rest = text.partition("[[fleet.drones]]")
    first_drone = rest.split("[[fleet.drones]]")[0].split("[[classes]]")[0]
    classes = rest.split("[[classes]]")
    first_class = classes[1].split("[operator]")[0]
    tail = "[operator]" + classes[-1].split("[operator]", 1)[1]
    tail = "\n".join(line for line in tail.splitlines() if not line.startswith(("cells", "rewards")))
    path = tmp_path / "solo.toml"
    path.write_text(head + "[[fleet.drones]]" + first_drone + "[[classes]]" + first_class + tail + "\n")
    mission = load_mission(path)
    assert (mission.m, mission.n) == (1, 1) and not learnable(1, 1)
    prior = prior_matrix(mission)
    assert prior is not None
    core = DecisionCore(FixedEstimator(1, 1, prior=prior), mode="experiment", candidates=5,
                        rng=np.random.default_rng(1))
    decision = core.decide([3], [2], t=0.0, trigger="start")
    assert decision.flows.tolist() == [[2]] and decision.units == 2
    assert core.learn(decision, "good") and core.estimate().tolist() == prior.tolist()
