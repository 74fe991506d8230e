"""The a-priori value model: the game matrix C0 from distance, energy and capability, and the simulated
operator's true matrix (C0 with the operator's own weights and hidden preferences).

For task class i (row) and drone j (column), with d_ij the distance in m from the drone's position (its home
for C0) to the centre of class i's area, r_i the area's radius and K the units of one sortie
(``situation.max_units_per_drone``, or 1 if uncapped)::

    s_ij = 2·d_ij / K + r_i                                                   # m flown per unit
    E_ij = wh_per_m_j · s_ij + wh_per_hover_s_j · (s_ij / speed_j + hold_i)   # Wh one unit costs
    c0_ij = reward_i − distance_weight · d_ij / 1000 − energy_weight · E_ij  # if j can serve i
    c0_ij = incapable_value                                                  # otherwise

A unit's flight is its share of the round trip to the area (the commute split over the sortie's K units) and a
hop inside the area (about its radius); the drone draws its hover power all the time it is airborne (flying and
holding), as ``sitl_mock``'s vehicles do. The operator's truth (``[operator.truth]``) is either an
explicit matrix or this model recomputed with the operator's own ``weights`` and ``rewards``, plus per-cell
deltas and seeded Gaussian noise; each ``[[operator.drift]]`` entry gives the matrix from its cycle on.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from swarm_alloc.mission import Drone, GeoPoint, Mission, TaskClass, TruthSpec, ValueModelSpec


def sortie_units(mission: Mission) -> int:
    """K: the work units one sortie is planned for (the per-drone cap, or 1 when uncapped)."""
    cap = mission.situation.max_units_per_drone
    return cap if cap > 0 else 1


def unit_energy_wh(drone: Drone, task_class: TaskClass, position: GeoPoint, units_per_sortie: int) -> float:
    """E_ij: the energy in Wh drone ``drone`` at ``position`` spends on one unit of ``task_class``."""
    distance = position.distance_to(task_class.area.center)
    travel = 2.0 * distance / max(1, units_per_sortie) + task_class.area.radius_m
    return drone.wh_per_m * travel + drone.wh_per_hover_s * (travel / drone.speed_mps + task_class.hold_s)


def energy_matrix(mission: Mission, positions: list[GeoPoint] | None = None) -> NDArray[np.float64]:
    """E (m, n) in Wh per unit, from each drone's ``positions`` (default: its home)."""
    k = sortie_units(mission)
    where = positions if positions is not None else [d.home for d in mission.drones]
    return np.array(
        [[unit_energy_wh(d, c, p, k) for d, p in zip(mission.drones, where, strict=True)] for c in mission.classes],
        dtype=np.float64,
    ).reshape(mission.m, mission.n)


def distance_matrix_m(mission: Mission, positions: list[GeoPoint] | None = None) -> NDArray[np.float64]:
    """d (m, n) in m from each drone's ``positions`` (default: home) to each class's area centre."""
    where = positions if positions is not None else [d.home for d in mission.drones]
    return np.array(
        [[p.distance_to(c.area.center) for p in where] for c in mission.classes], dtype=np.float64
    ).reshape(mission.m, mission.n)


def capability_mask(mission: Mission) -> NDArray[np.bool_]:
    """(m, n) True where drone j can serve class i."""
    return np.array(
        [[i in d.capabilities for d in mission.drones] for i in range(mission.m)], dtype=np.bool_
    ).reshape(mission.m, mission.n)


def value_matrix(
    mission: Mission, spec: ValueModelSpec | None = None, rewards: dict[int, float] | None = None
) -> NDArray[np.float64]:
    """C0 (m, n) by the module's formula, with ``spec`` (default: the mission's ``[value_model]``) and
    per-class ``rewards`` overriding the classes' own."""
    weights = spec or mission.value_model
    reward = np.array(
        [(rewards or {}).get(i, c.reward) for i, c in enumerate(mission.classes)], dtype=np.float64
    )
    c0 = (
        reward[:, None]
        - weights.distance_weight * distance_matrix_m(mission) / 1000.0
        - weights.energy_weight * energy_matrix(mission)
    )
    result: NDArray[np.float64] = np.where(capability_mask(mission), c0, weights.incapable_value)
    return result


def prior_matrix(mission: Mission) -> NDArray[np.float64] | None:
    """The estimator's prior: C0 when ``[learning] prior = "value-model"``, ``None`` for ``"none"``."""
    return value_matrix(mission) if mission.learning.prior == "value-model" else None


@dataclass(frozen=True)
class OperatorTruth:
    """The simulated operator's true matrix (m, n) and its drift schedule: (cycle, matrix from then on)."""

    matrix: NDArray[np.float64]
    drift: tuple[tuple[int, NDArray[np.float64]], ...]

    def at_cycle(self, cycle: int) -> NDArray[np.float64]:
        """The true matrix in force at decision cycle ``cycle`` (0-based)."""
        current = self.matrix
        for start, matrix in self.drift:
            if cycle >= start:
                current = matrix
        return current


def truth_matrix(mission: Mission, spec: TruthSpec, rng: np.random.Generator) -> NDArray[np.float64]:
    """One true matrix from a ``TruthSpec``: explicit, or C0 with the spec's weights, rewards, cell deltas and
    N(0, perturbation_sigma²) noise drawn from ``rng``."""
    if spec.matrix is not None:
        return np.array(spec.matrix, dtype=np.float64)
    weights = replace(mission.value_model, **dict(spec.weights))
    matrix = value_matrix(mission, weights, dict(spec.rewards))
    for (i, j), delta in spec.cells.items():
        matrix[i, j] += delta
    if spec.perturbation_sigma > 0:
        matrix = matrix + rng.normal(0.0, spec.perturbation_sigma, size=matrix.shape)
    return matrix


def operator_truth(mission: Mission, seed: int | None = None) -> OperatorTruth:
    """The operator's truth and drift for the mission; the noise is seeded by ``seed`` (default: the
    ``[operator] seed``), one generator per entry so that adding a drift leaves the first matrix alone."""
    base = mission.operator.seed if seed is None else seed
    first = truth_matrix(mission, mission.operator.truth, np.random.default_rng([base, 0]))
    drift = tuple(
        (d.at_cycle, truth_matrix(mission, d.truth, np.random.default_rng([base, k + 1])))
        for k, d in enumerate(mission.operator.drift)
    )
    return OperatorTruth(first, drift)
