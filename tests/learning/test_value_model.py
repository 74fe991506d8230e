"""The a-priori value model C0 and the simulated operator's truth."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.learning.value_model import (
    energy_matrix,
    operator_truth,
    prior_matrix,
    unit_energy_wh,
    value_matrix,
)
from swarm_alloc.mission import parse_mission

BASE = """
schema = "swarm-alloc/mission"
version = 1
name = "vm"
[origin]
lat = 47.0
lon = 8.0
[situation]
max_units_per_drone = 2
[value_model]
distance_weight = 2.0
energy_weight = 0.5
incapable_value = -7.0
[fleet.defaults]
wh_per_km = 10.0
hover_w = 360.0
[[fleet.drones]]
sysid = 1
home = { east_m = 0.0, north_m = 0.0 }
[[fleet.drones]]
sysid = 2
home = { east_m = -1000.0, north_m = 0.0 }
capabilities = ["near"]
[[classes]]
name = "near"
area = { east_m = 1000.0, north_m = 0.0, radius_m = 100.0 }
hold_s = 10.0
reward = 10.0
[[classes]]
name = "far"
area = { east_m = 0.0, north_m = 3000.0, radius_m = 0.0 }
hold_s = 0.0
reward = 20.0
"""


def test_c0_follows_the_documented_formula() -> None:
    mission = parse_mission(BASE, "vm.toml")
    # drone 1 → "near": 1 km, s = 2·1000/2 + 100 = 1100 m at 10 m/s; E = 0.01 · 1100 + 0.1 · (110 + 10) = 23 Wh
    drone = mission.drones[0]
    assert unit_energy_wh(drone, mission.classes[0], drone.home, 2) == pytest.approx(23.0, rel=1e-4)
    c0 = value_matrix(mission)
    assert c0.shape == (2, 2)
    assert c0[0, 0] == pytest.approx(10.0 - 2.0 * 1.0 - 0.5 * 23.0, rel=1e-3)
    # drone 2 is 2 km from "near": s = 2100 m; E = 0.01 · 2100 + 0.1 · 210 + 1 = 43 Wh
    assert c0[0, 1] == pytest.approx(10.0 - 2.0 * 2.0 - 0.5 * 43.0, rel=1e-3)
    # "far" is 3 km away, no hold: s = 3000 m; E = 30 + 0.1 · 300 = 60 Wh
    assert c0[1, 0] == pytest.approx(20.0 - 2.0 * 3.0 - 0.5 * 60.0, rel=1e-3)
    assert c0[1, 1] == -7.0  # drone 2 cannot serve "far"
    assert np.all(energy_matrix(mission) > 0)


def test_prior_is_c0_or_none() -> None:
    mission = parse_mission(BASE, "vm.toml")
    prior = prior_matrix(mission)
    assert prior is not None and np.array_equal(prior, value_matrix(mission))
    assert prior_matrix(parse_mission(BASE + '[learning]\nprior = "none"\n', "vm.toml")) is None


def test_truth_uses_the_operators_weights_rewards_and_cells() -> None:
    text = BASE + (
        "[operator.truth]\nweights = { energy_weight = 0.0 }\nrewards = { far = 5.0 }\n"
        'cells = [{ class = "near", drone = 2, delta = 4.0 }]\n'
    )
    mission = parse_mission(text, "vm.toml")
    truth = operator_truth(mission).matrix
    assert truth[0, 0] == pytest.approx(10.0 - 2.0 * 1.0, rel=1e-3)
    assert truth[0, 1] == pytest.approx(10.0 - 2.0 * 2.0 + 4.0, rel=1e-3)
    assert truth[1, 0] == pytest.approx(5.0 - 2.0 * 3.0, rel=1e-3)
    assert truth[1, 1] == -7.0


def test_perturbation_is_seeded_and_drift_switches_at_its_cycle() -> None:
    text = BASE + (
        "[operator]\nseed = 3\n[operator.truth]\nperturbation_sigma = 1.0\n"
        "[[operator.drift]]\nat_cycle = 10\nmatrix = [[1.0, 2.0], [3.0, 4.0]]\n"
    )
    mission = parse_mission(text, "vm.toml")
    truth = operator_truth(mission)
    assert np.array_equal(truth.matrix, operator_truth(mission).matrix)
    assert not np.array_equal(truth.matrix, operator_truth(mission, seed=4).matrix)
    assert not np.allclose(truth.matrix, value_matrix(mission))
    assert np.array_equal(truth.at_cycle(9), truth.matrix)
    assert np.array_equal(truth.at_cycle(10), np.array([[1.0, 2.0], [3.0, 4.0]]))
