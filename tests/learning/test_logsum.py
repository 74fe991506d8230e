"""The estimators' log-sum-exp is scipy's, to within rounding, on every axis and with −inf entries."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp as scipy_logsumexp

from swarm_alloc.learning.estimators.logsum import logsumexp


@pytest.mark.parametrize("axis", [0, 1, -1])
def test_logsumexp_matches_scipy_with_large_and_minus_infinite_values(axis: int) -> None:
    rng = np.random.default_rng(5)
    x = rng.normal(scale=300.0, size=(7, 5, 4))  # exp would overflow without the shift
    x[0, 1, :] = -np.inf
    x[2, :, 3] = -np.inf
    x[:, 0, 0] = -np.inf
    with np.errstate(divide="ignore"):
        want = scipy_logsumexp(x, axis=axis)
    got = logsumexp(x, axis=axis)
    assert got.shape == want.shape
    finite = np.isfinite(want)
    assert np.array_equal(finite, np.isfinite(got))
    assert np.allclose(got[finite], want[finite], rtol=0.0, atol=1e-12 * np.abs(want[finite]).max())
    assert np.all(got[~finite] == -np.inf)
