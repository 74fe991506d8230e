"""Random draws of the learning benchmark protocol (DESIGN §5): true matrices, priors, situations.

Every function takes a numpy ``Generator``; nothing here keeps state.
"""

from __future__ import annotations

import numpy as np

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp.arrays import Floats, Ints, SupplyDemand


def true_matrix(rng: np.random.Generator, m: int, n: int) -> Floats:
    """C* (m, n) with entries i.i.d. uniform on [0, 10]."""
    return rng.uniform(0.0, 10.0, size=(m, n))


def noisy_prior(rng: np.random.Generator, true: Floats, sigma: float | None) -> Floats | None:
    """C0 = C* + N(0, (10σ)²) entrywise, or None for σ = None (no prior: a random direction)."""
    if sigma is None:
        return None
    return true + rng.normal(0.0, 10.0 * sigma, size=true.shape)


def situation(rng: np.random.Generator, m: int, n: int) -> SupplyDemand:
    """One situation {a, b}: a_i uniform on {1, …, 9}, redrawn until T = Σa ≥ n; b a uniform composition of T.

    The composition takes n − 1 distinct cut points from {1, …, T − 1}, so every b_j ≥ 1 and Σb = Σa.
    """
    if m < 1 or n < 1:
        raise InvalidProblemError(f"shape: expected m, n ≥ 1, got ({m}, {n})")
    if 9 * m < n:
        raise InvalidProblemError(f"shape: no situation with a_i ≤ 9 covers n = {n} drones with m = {m} classes")
    while True:
        a = rng.integers(1, 10, size=m).astype(np.int64)
        total = int(a.sum())
        if total >= n:
            break
    cuts = np.sort(rng.choice(np.arange(1, total), size=n - 1, replace=False)) if n > 1 else np.zeros(0, np.int64)
    b = np.diff(np.concatenate([[0], cuts, [total]])).astype(np.int64)
    return a, b


def situations(rng: np.random.Generator, m: int, n: int, count: int) -> list[SupplyDemand]:
    """``count`` independent situations."""
    return [situation(rng, m, n) for _ in range(count)]


def perturb_situation(rng: np.random.Generator, a: Ints, b: Ints, noise: float) -> SupplyDemand:
    """A *perceived* situation: each a_i and b_j off by a rounded N(0, noise²), kept ≥ 1, then rebalanced.

    Rebalancing moves the excess of the larger side, one unit at a time, off randomly chosen entries > 1, so the
    perceived situation is again a valid balanced one.
    """
    pa = np.maximum(1, a + np.rint(rng.normal(0.0, noise, size=a.shape)).astype(np.int64))
    pb = np.maximum(1, b + np.rint(rng.normal(0.0, noise, size=b.shape)).astype(np.int64))
    while pa.sum() != pb.sum():
        big, small = (pa, pb) if pa.sum() > pb.sum() else (pb, pa)
        movable = np.flatnonzero(big > 1)
        if movable.size:
            big[rng.choice(movable)] -= 1
        else:
            small[rng.integers(small.size)] += 1
    return pa, pb
