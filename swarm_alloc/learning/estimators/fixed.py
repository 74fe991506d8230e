"""A value matrix that learns nothing: what the station plans with when the fleet is too small to learn.

The inverse TP identifies C only through its reduced vector, of (m − 1)(n − 1) components (DESIGN §2): with one
task class or one drone there is nothing a rating could teach — every feasible plan of a 1 × n or m × 1 problem
is the only one. :class:`FixedEstimator` keeps the prior matrix, plans with it, counts the ratings it was given
and ignores them — comparisons and corrections too (``observe_comparison``, ``observe_correction``: counted in
``ignored``, never raised on). It has the estimator protocol's methods (``observe``, ``observe_comparison``,
``observe_correction``, ``matrix``, ``sample_matrices``, ``direction``, ``choose``, ``choose_comparison``,
``state``, ``from_state``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators.base import Floats, Ints
from swarm_alloc.tp import solve_transport


class FixedEstimator:
    """The prior C (m, n), kept as it is (module docstring)."""

    name = "fixed"

    def __init__(self, m: int, n: int, *, prior: ArrayLike, seed: int = 0) -> None:
        matrix = np.array(prior, dtype=np.float64)
        if matrix.shape != (m, n):
            raise InvalidProblemError(f"prior: expected shape ({m}, {n}), got {matrix.shape}")
        self.m, self.n = m, n
        self._matrix = matrix
        self.seed = seed
        #: ratings given and ignored
        self.ignored = 0

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None:
        self.ignored += 1

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike, other: ArrayLike) -> None:
        self.ignored += 1

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike, corrected: ArrayLike) -> None:
        self.ignored += 1

    def matrix(self) -> Floats:
        return self._matrix.copy()

    def sample_matrices(self, count: int) -> Floats:
        """The kept matrix repeated ``count`` times, (count, m, n)."""
        if count < 0:
            raise InvalidProblemError(f"count: expected a non-negative number of samples, got {count!r}")
        return np.repeat(self._matrix[None], int(count), axis=0)

    def direction(self) -> Floats:
        return np.zeros((self.m - 1) * (self.n - 1), dtype=np.float64)

    def choose(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints]:
        supply, demand = candidates[0]
        return 0, np.asarray(solve_transport(self._matrix, supply, demand).flows, dtype=np.int64)

    def choose_comparison(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints, Ints]:
        """The first candidate and its plan, twice: with one class or one drone it is the only feasible plan."""
        index, plan = self.choose(candidates)
        return index, plan, plan.copy()

    def state(self) -> dict[str, Any]:
        return {"name": self.name, "m": self.m, "n": self.n, "matrix": self._matrix.tolist(), "seed": self.seed,
                "ignored": self.ignored}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> FixedEstimator:
        estimator = cls(int(state["m"]), int(state["n"]), prior=state["matrix"], seed=int(state.get("seed", 0)))
        estimator.ignored = int(state.get("ignored", 0))
        return estimator


def learnable(m: int, n: int) -> bool:
    """Whether ratings can teach anything about an m × n value matrix (m, n ≥ 2)."""
    return m >= 2 and n >= 2


__all__ = ["FixedEstimator", "learnable"]
