"""log Σ exp along one axis, shifted by the maximum: the estimators' hot marginalizations (error rates, tolerances,
prior scales) call it thousands of times a replay on small arrays, where scipy's general ``logsumexp`` costs 4–5×
as much (its argument checks and dtype handling). Same values to within a few ulps."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Floats = NDArray[np.float64]


def logsumexp(values: Floats, axis: int) -> Floats:
    """log Σ_axis exp(values): the array without that axis (−inf where every value along it is −inf)."""
    top = np.max(values, axis=axis, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        out: Floats = np.log(np.sum(np.exp(values - top), axis=axis)) + np.squeeze(top, axis=axis)
    return out
