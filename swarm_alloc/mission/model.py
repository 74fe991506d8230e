"""The flyable mission: the fleet, the task classes and their work units, timing, sensing, smoothing, situation,
value model and learner — what the ground station needs to fly a mission, real or simulated.

A :class:`Mission` is what :func:`~swarm_alloc.mission.parser.parse_mission` makes of a mission file (the file's
schema: :mod:`swarm_alloc.mission.schema`); what only a simulated run uses (the simulated operator, the faults) is
``Mission.simulation`` (:mod:`swarm_alloc.mission.simulation`). :func:`work_units` places the concrete work units;
:class:`MissionItem` is one item of what a drone flies (planned by :mod:`swarm_alloc.planning.routes`).

Rows of every matrix are task classes (index = order of ``[[classes]]``), columns are drones (order of
``[[fleet.drones]]``). Positions are :class:`~swarm_alloc.mission.geodesy.GeoPoint`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm_alloc.mission.geodesy import GeoPoint
from swarm_alloc.mission.simulation import Faults, OperatorSpec, SimulationSpec


@dataclass(frozen=True)
class Timing:
    """Decision period (s of mission time between planned cycles), duration (s), replay speedup (×)."""

    decision_period_s: float = 60.0
    duration_s: float = 1800.0
    speedup: float = 60.0

    @property
    def cycles(self) -> int:
        """The number of periodic decision cycles in the mission (re-plan triggers may add more)."""
        return max(1, math.floor(self.duration_s / self.decision_period_s))


@dataclass(frozen=True)
class Sensing:
    """How the drones sense demand: Gaussian noise σ (units), dropout probability per reading, period (s)."""

    noise_sigma: float = 1.0
    dropout: float = 0.1
    period_s: float = 1.0


@dataclass(frozen=True)
class SmoothingSpec:
    """Kalman smoothing of sensed demand (see :mod:`swarm_alloc.planning.smoothing`).

    ``process_sigma`` is the random-walk intensity of the true demand in units/√s; readings farther than
    ``gate_sigma`` standard deviations of the innovation are rejected as outliers (0 = no gating).
    """

    model: str = "level"
    process_sigma: float = 0.05
    gate_sigma: float = 5.0


@dataclass(frozen=True)
class SituationSpec:
    """How the situation {a, b} is built (see :mod:`swarm_alloc.planning.situation`).

    A drone below ``low_battery_pct`` takes no work; a new cycle starts when smoothed demand of a class moves
    by more than ``demand_threshold`` units; ``max_units_per_drone`` caps b_j per sortie (0 = no cap).
    """

    low_battery_pct: float = 25.0
    demand_threshold: float = 2.0
    max_units_per_drone: int = 0


@dataclass(frozen=True)
class ValueModelSpec:
    """The a-priori value model (see :mod:`swarm_alloc.learning.value_model`): weights of distance and energy.

    c0_ij = reward_i − distance_weight · d_ij/km − energy_weight · E_ij/Wh for a capable pair, and
    ``incapable_value`` where drone j cannot do class i.
    """

    distance_weight: float = 1.0
    energy_weight: float = 0.1
    incapable_value: float = -10.0


@dataclass(frozen=True)
class Drone:
    """One vehicle of the fleet.

    Energy (as ``sitl_mock`` flies it): ``hover_w`` W for every second airborne, plus ``wh_per_km`` Wh per km
    flown (horizontal and vertical); ``reserve_pct`` of the battery is never planned (reaching it while flying
    sends the drone home). Speeds: ``speed_mps`` cruise, ``climb_mps`` vertical. ``capabilities`` are the
    class indices it can serve, ``senses`` those whose demand it reports; ``flavor`` is its autopilot ("px4" or
    "ardupilot"), which changes mission numbering.
    """

    sysid: int
    name: str
    home: GeoPoint
    speed_mps: float
    battery_wh: float
    wh_per_km: float
    hover_w: float
    reserve_pct: float
    capabilities: tuple[int, ...]
    senses: tuple[int, ...]
    flavor: str = "px4"
    climb_mps: float = 3.0

    @property
    def wh_per_m(self) -> float:
        """Energy per metre of flight, Wh."""
        return self.wh_per_km / 1000.0

    @property
    def wh_per_hover_s(self) -> float:
        """Energy per second of hovering, Wh."""
        return self.hover_w / 3600.0


@dataclass(frozen=True)
class Area:
    """A circular task area: centre and radius in m."""

    center: GeoPoint
    radius_m: float


@dataclass(frozen=True)
class Arrival:
    """``units`` new work units of a class appear at mission time ``t_s``."""

    t_s: float
    units: int


@dataclass(frozen=True)
class UnitSpec:
    """One explicitly placed work unit of a class: a position and the time it appears (s)."""

    position: GeoPoint
    t_s: float = 0.0


@dataclass(frozen=True)
class TaskClass:
    """A task class: its area, what one work unit is (a visit holding ``hold_s`` s within ``acceptance_m``
    at ``altitude_m`` above home), its a-priori reward per unit, and how its work appears over time:
    ``initial_units`` at t = 0, scheduled ``arrivals``, a Poisson stream of ``arrival_rate_per_min`` units per
    minute over the mission's duration (all placed uniformly at random in the area), plus explicit ``units``.
    """

    name: str
    area: Area
    hold_s: float
    altitude_m: float
    acceptance_m: float
    reward: float
    initial_units: int
    arrivals: tuple[Arrival, ...] = ()
    units: tuple[UnitSpec, ...] = ()
    arrival_rate_per_min: float = 0.0


@dataclass(frozen=True)
class LearningSpec:
    """The estimator (``make_estimator(estimator, m, n, **options)``), the mode, the prior and, in experiment
    mode, how many candidate plans the estimator may choose among per cycle; ``experiment_budget``: the expected
    regret (a share) up to which an experiment is flown, beyond it the experiment is asked about, not flown;
    ``questions_per_hour``: the operator-time budget for questions about plans not flown (station clock);
    ``questions``: their kinds, asked in turn (``"rating"``, ``"comparison"``; None: the station's default —
    comparisons when the estimator takes them, else ratings); ``corrections``: the operator
    may reject a new plan and give their own, which is flown (the simulated operator does when it rates it bad)."""

    estimator: str = "bayes"
    mode: str = "normal"
    prior: str = "value-model"
    candidates: int = 20
    experiment_budget: float = 0.02
    questions_per_hour: float = 60.0
    questions: tuple[str, ...] | None = None
    corrections: bool = False
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Mission:
    """A validated mission file. ``classes`` are the rows (m), ``drones`` the columns (n) of every matrix;
    ``simulation`` holds what only a simulated run uses (``operator`` and ``faults`` read it)."""

    path: str
    version: int
    name: str
    description: str
    seed: int
    origin: GeoPoint
    timing: Timing
    sensing: Sensing
    smoothing: SmoothingSpec
    situation: SituationSpec
    value_model: ValueModelSpec
    drones: tuple[Drone, ...]
    classes: tuple[TaskClass, ...]
    learning: LearningSpec
    simulation: SimulationSpec = field(default_factory=SimulationSpec)

    @property
    def operator(self) -> OperatorSpec:
        """The simulated operator (``simulation.operator``)."""
        return self.simulation.operator

    @property
    def faults(self) -> Faults:
        """The simulated fleet's faults (``simulation.faults``)."""
        return self.simulation.faults

    @property
    def m(self) -> int:
        """The number of task classes (rows)."""
        return len(self.classes)

    @property
    def n(self) -> int:
        """The number of drones (columns)."""
        return len(self.drones)

    def class_index(self, name: str) -> int:
        """The row of the class called ``name``; KeyError if none."""
        for i, task_class in enumerate(self.classes):
            if task_class.name == name:
                return i
        raise KeyError(name)

    def drone_index(self, sysid: int) -> int:
        """The column of the drone with system id ``sysid``; KeyError if none."""
        for j, drone in enumerate(self.drones):
            if drone.sysid == sysid:
                return j
        raise KeyError(sysid)


# MAVLink numbers (common.xml) of the items a drone flies, written out so that the core does not import pymavlink
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_TAKEOFF = 22
MAV_MISSION_TYPE_MISSION = 0


@dataclass(frozen=True)
class MissionItem:
    """One mission item of a drone, with exactly the fields of MISSION_ITEM_INT (so that
    ``link.MissionItem(**vars(item))`` builds the wire form): x, y = latitude, longitude × 1e7 (ints) in global
    frames; z in m."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MAV_MISSION_TYPE_MISSION

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7


@dataclass(frozen=True)
class WorkUnit:
    """One concrete work unit: a visit of ``hold_s`` s at ``position`` (``altitude_m`` above home), appearing
    at mission time ``appear_s``. ``uid`` is unique in the mission and stable for a seed."""

    uid: int
    class_index: int
    position: GeoPoint
    appear_s: float
    hold_s: float
    altitude_m: float
    acceptance_m: float


def work_units(mission: Mission, seed: int | None = None) -> tuple[WorkUnit, ...]:
    """Every work unit of the mission, placed deterministically for ``seed`` (default: the mission's seed).

    Randomly placed units are uniform over their class's disc (one generator per class, so adding a class
    does not move the others). Explicit units come first in each class, then initial, then scheduled and
    Poisson arrivals in time order.
    """
    base = mission.seed if seed is None else seed
    units: list[WorkUnit] = []
    for i, task_class in enumerate(mission.classes):
        rng = np.random.default_rng([base, i])
        placed: list[tuple[GeoPoint, float]] = [(u.position, u.t_s) for u in task_class.units]
        times = [0.0] * task_class.initial_units
        arrivals = [a.t_s for a in task_class.arrivals for _ in range(a.units)]
        if task_class.arrival_rate_per_min > 0:
            # a Poisson process: exponential gaps of mean 60/rate s, up to the mission's end
            t = float(rng.exponential(60.0 / task_class.arrival_rate_per_min))
            while t < mission.timing.duration_s:
                arrivals.append(t)
                t += float(rng.exponential(60.0 / task_class.arrival_rate_per_min))
        times += sorted(arrivals)
        for t in times:
            radius = task_class.area.radius_m * math.sqrt(float(rng.random()))
            angle = 2 * math.pi * float(rng.random())
            point = task_class.area.center.offset(radius * math.sin(angle), radius * math.cos(angle))
            placed.append((point, t))
        for position, t in placed:
            units.append(
                WorkUnit(
                    uid=len(units),
                    class_index=i,
                    position=position,
                    appear_s=t,
                    hold_s=task_class.hold_s,
                    altitude_m=task_class.altitude_m,
                    acceptance_m=task_class.acceptance_m,
                )
            )
    return tuple(units)


