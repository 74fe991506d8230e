"""The von Mises–Fisher helpers stay finite in high dimension (a 4 × 50 fleet has d = 147)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import ive

from swarm_alloc import make_estimator
from swarm_alloc.learning.estimators.directions import log_bessel_i, vmf_concentration, vmf_mean_cosine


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
