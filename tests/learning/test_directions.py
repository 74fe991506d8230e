"""The von Mises–Fisher helpers stay finite in high dimension (a 4 × 50 fleet has d = 147)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import ive

from swarm_alloc import make_estimator
from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators.directions import (
    PRIOR_ANGLES,
    DirectionPrior,
    log_bessel_i,
    log_sphere_area,
    vmf_concentration,
    vmf_mean_cosine,
)


@pytest.mark.parametrize("d", [6, 50, 147, 400])
def test_the_concentration_of_a_prior_angle_is_finite_and_falls_with_the_angle(d: int) -> None:
    kappas = [vmf_concentration(d, angle) for angle in (10.0, 20.0, 45.0)]
    assert all(math.isfinite(k) and k > 0 for k in kappas)
    assert kappas[0] > kappas[1] > kappas[2]
    assert vmf_mean_cosine(d, kappas[1]) == pytest.approx(math.cos(math.radians(20.0)), abs=1e-6)


@pytest.mark.parametrize("x", [1.0, 10.0, 100.0])
def test_the_underflow_fallbacks_agree_with_the_direct_formulas(x: float) -> None:
    nu = 60.0
    assert log_bessel_i(nu, x) == pytest.approx(math.log(ive(nu, x)) + x, abs=5e-3)
    assert vmf_mean_cosine(2 * nu + 2, x) == pytest.approx(ive(nu + 1, x) / ive(nu, x), rel=1e-9)


def test_a_bayes_estimator_with_a_prior_works_for_fifty_drones() -> None:
    rng = np.random.default_rng(3)
    prior = rng.uniform(0, 10, size=(4, 50))
    estimator = make_estimator("bayes", 4, 50, prior=prior, seed=0)
    assert np.isfinite(estimator.matrix()).all()


def _angles_deg(x: np.ndarray, mu: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(x @ mu, -1.0, 1.0)))


def test_the_ladder_prior_puts_mass_at_every_scale_where_one_wide_vmf_has_none() -> None:
    # d = 40 (4 classes × 10 drones, extended): a prior 9° off the truth is typical of a value model
    d, rng = 40, np.random.default_rng(5)
    mu = np.zeros(d)
    mu[0] = 1.0
    ladder = DirectionPrior(d, mu, PRIOR_ANGLES, trust=0.8)
    wide = DirectionPrior(d, mu, 60.0, trust=0.8)
    near_ladder = float((_angles_deg(ladder.sample(rng, 4000), mu) < 12.0).mean())
    near_wide = float((_angles_deg(wide.sample(rng, 4000), mu) < 12.0).mean())
    assert near_ladder > 0.2
    assert near_wide < 0.01
    near, far = mu.copy(), np.roll(mu, 1)
    assert ladder.log_density(near[None, :])[0] > ladder.log_density(far[None, :])[0]


def test_the_ladder_prior_density_integrates_to_one() -> None:
    # on S² a uniform sample covers even the 4° component: E_uniform[p] · area = 1
    d, rng = 3, np.random.default_rng(6)
    ladder = DirectionPrior(d, np.array([0.0, 0.6, 0.8]), PRIOR_ANGLES, trust=0.8)
    u = rng.normal(size=(400_000, d))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert float(np.mean(np.exp(ladder.log_density(u) + log_sphere_area(d)))) == pytest.approx(1.0, rel=0.05)


def test_the_estimator_learns_the_prior_scale_unless_told_and_refuses_a_bad_angle() -> None:
    prior = np.random.default_rng(1).uniform(0, 10, size=(3, 4))
    assert make_estimator("bayes", 3, 4, prior=prior, seed=0).options["prior_angle"] == "learn"
    assert make_estimator("bayes", 3, 4, prior=prior, seed=0, prior_angle=10).options["prior_angle"] == 10.0
    for bad in ("wide", 0.0, 95.0):
        with pytest.raises(InvalidProblemError, match="prior_angle"):
            make_estimator("bayes", 3, 4, prior=prior, seed=0, prior_angle=bad)
