"""What only a simulated run of a mission uses: the simulated operator (its truth and drift) and the faults.

A real flight has neither: its operator is a person, its faults are the radio's. The mission file's
``[operator]`` and ``[faults]`` tables give them (:class:`SimulationSpec`, ``Mission.simulation``); the replay
writes the faults into the simulated fleet's scenario (:mod:`swarm_alloc.mission.scenario_export`) and builds the
simulated operator from the truth (:mod:`swarm_alloc.learning.value_model`). Rows of a matrix are task classes,
columns drones, as everywhere in the mission.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True)
class TruthSpec:
    """The simulated operator's true matrix: explicit, or C0 recomputed with other ``weights``/``rewards``,
    plus per-cell ``cells`` deltas ((class index, drone index) → delta) and seeded Gaussian noise of
    ``perturbation_sigma``.
    """

    matrix: tuple[tuple[float, ...], ...] | None = None
    weights: Mapping[str, float] = field(default_factory=dict)
    rewards: Mapping[int, float] = field(default_factory=dict)
    cells: Mapping[tuple[int, int], float] = field(default_factory=dict)
    perturbation_sigma: float = 0.0


@dataclass(frozen=True)
class DriftSpec:
    """At decision cycle ``at_cycle`` the operator's true matrix becomes ``truth``."""

    at_cycle: int
    truth: TruthSpec


@dataclass(frozen=True)
class OperatorSpec:
    """The simulated operator (DESIGN §5): indifference tolerance (share of L*), type-I (bad rated good) and
    type-II (good rated bad) error rates, the probability a rating is lost, its seed, truth and drift."""

    tolerance: float = 0.0
    type_i: float = 0.0
    type_ii: float = 0.0
    lost_rating: float = 0.0
    seed: int = 0
    truth: TruthSpec = field(default_factory=TruthSpec)
    drift: tuple[DriftSpec, ...] = ()


@dataclass(frozen=True)
class VehicleLost:
    """Vehicle ``sysid`` dies (stops sending anything) at mission time ``at_s``."""

    sysid: int
    at_s: float


@dataclass(frozen=True)
class Blackout:
    """No link traffic with ``sysids`` (empty = every vehicle) from ``start_s`` for ``duration_s``."""

    start_s: float
    duration_s: float
    sysids: tuple[int, ...] = ()


@dataclass(frozen=True)
class SensorFailure:
    """Vehicle ``sysid`` stops sensing ``classes`` (empty = all) at ``at_s``."""

    sysid: int
    at_s: float
    classes: tuple[int, ...] = ()


@dataclass(frozen=True)
class Faults:
    """Link faults per direction (probabilities, delay in ms) and scheduled failures."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    vehicle_lost: tuple[VehicleLost, ...] = ()
    blackouts: tuple[Blackout, ...] = ()
    sensor_failures: tuple[SensorFailure, ...] = ()


@dataclass(frozen=True)
class SimulationSpec:
    """The simulation-only part of a mission: the simulated operator and the faults of the simulated fleet."""

    operator: OperatorSpec = field(default_factory=OperatorSpec)
    faults: Faults = field(default_factory=Faults)
