"""The seed's ITP estimator, eq. (14), exactly as DESIGN §3 makes it precise.

For a plan X rated good, the observation vector v^t is the sum of the outward unit normals of the reduced LPP's
constraints active at X (one per zero cell of X, :func:`~swarm_alloc.tp.optimality.plan_normals`); its length
β^t = ||v^t|| is the observation's informativeness and e^t = v^t / β^t its NVUL.  The estimate after k
observations is

    ĉ^k = Σ_t β^t e^t / ||Σ_t β^t e^t||.

The printed eq. (14) divides by the *sum of squares* of Σ β e; we read it as the normalization to unit length that
its own text describes ("scaled (reduced to the unit length)").  A plan rated bad is discarded.  A prior C0, when
given, enters as the first observation: e^0 = unit(c̃0), β^0 = ``prior_weight``; without a prior the first
observation is a random unit direction drawn from ``seed`` (with the same weight).

Experiment mode (:meth:`SeedEstimator.choose`) — our reading of the paper, which only says that situations are
generated "which detect the current preferences as quickly as possible" and refers to [5]: the estimator learns
only from plans rated good, and a plan it already makes teaches it little (DESIGN §4), so it shows plans made for
an *exploratory* direction — the estimate turned in a random plane by ``explore`` radians (a constant search radius:
a shrinking one froze the estimate in a wrong cone in our runs) — and, among the candidate situations, the one
whose exploratory plan has the largest informativeness β (the narrowest cone).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators.base import (
    Floats,
    Ints,
    Situation,
    check_candidates,
    check_plan,
    check_situation,
    dtp_plan,
    rng_from_state,
    rng_state,
)
from swarm_alloc.tp.optimality import matrix_from_reduced, plan_normals, reduced_dimension, reduced_vector

#: the one error for a comparison given to eq. (14)
COMPARISONS_UNSUPPORTED = (
    "estimator 'seed': eq. (14) learns from plans rated good only, not from comparisons of two plans; "
    "use estimator 'bayes'"
)


class SeedEstimator:
    """Eq. (14): the normalized, β-weighted sum of the NVULs of plans rated good.

    Args:
        m, n: task classes × drones (both ≥ 2).
        prior: an (m, n) a-priori matrix C0, or None.
        seed: seeds the random first direction (no prior) and the exploration of :meth:`choose`.
        prior_weight: β^0 of the prior observation.
        explore: the angle, in radians, by which :meth:`choose` turns the estimate.
    """

    name = "seed"
    #: eq. (14) has no use for a comparison (:data:`COMPARISONS_UNSUPPORTED`)
    takes_comparisons = False

    def __init__(
        self,
        m: int,
        n: int,
        *,
        prior: ArrayLike | None = None,
        seed: int = 0,
        prior_weight: float = 1.0,
        explore: float = 1.2,
    ) -> None:
        if m < 2 or n < 2:
            raise InvalidProblemError(f"shape: expected m, n ≥ 2, got ({m}, {n})")
        if not prior_weight > 0.0:
            raise InvalidProblemError(f"prior_weight: expected a positive number, got {prior_weight!r}")
        if not explore >= 0.0:
            raise InvalidProblemError(f"explore: expected a non-negative angle in radians, got {explore!r}")
        self.m, self.n = m, n
        self.d = reduced_dimension(m, n)
        self.prior_weight = float(prior_weight)
        self.explore = float(explore)
        self._rng = np.random.default_rng(seed)
        self._base: Floats | None = None
        if prior is not None:
            c0 = np.asarray(prior, dtype=np.float64)
            if c0.shape != (m, n) or not np.all(np.isfinite(c0)):
                raise InvalidProblemError(f"prior: expected a finite ({m}, {n}) matrix, got shape {c0.shape}")
            self._base = c0
            first = reduced_vector(c0)
            if not np.linalg.norm(first) > 0.0:
                first = self._rng.normal(size=self.d)
        else:
            first = self._rng.normal(size=self.d)
        # Σ_t β^t e^t, starting with the prior observation β^0 e^0
        self._sum: Floats = self.prior_weight * first / np.linalg.norm(first)
        self.observations = 0
        self.used = 0

    # -- eq. (14) ------------------------------------------------------------------------------------------------

    @staticmethod
    def observation_vector(plan: ArrayLike) -> Floats:
        """v^t = Σ of the unit normals active at ``plan`` (d,); β^t = ||v^t||, e^t = v^t / β^t."""
        out: Floats = plan_normals(plan).sum(axis=0)
        return out

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None:
        """Add the plan's β e to the sum if it was rated good; discard it if bad."""
        check_situation(self.m, self.n, supply, demand)
        x = check_plan(self.m, self.n, plan)
        self.observations += 1
        if not good:
            return
        # β^t e^t = v^t
        self._sum = self._sum + self.observation_vector(x)
        self.used += 1

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike, corrected: ArrayLike) -> None:
        """The operator's own plan ``corrected`` instead of ``shown``: eq. (14) takes it as one more good plan (the
        seed's rule, DESIGN §5); ``shown`` teaches nothing (a bad plan is discarded)."""
        check_plan(self.m, self.n, shown)
        self.observe(supply, demand, corrected, True)

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike, other: ArrayLike) -> None:
        """Eq. (14) has no use for comparisons: raises :class:`~swarm_alloc.errors.InvalidProblemError`."""
        raise InvalidProblemError(COMPARISONS_UNSUPPORTED)

    def choose_comparison(self, candidates: Sequence[Situation]) -> tuple[int, Ints, Ints]:
        """Eq. (14) has no use for comparisons: raises :class:`~swarm_alloc.errors.InvalidProblemError`."""
        raise InvalidProblemError(COMPARISONS_UNSUPPORTED)

    def direction(self) -> Floats:
        """ĉ^k = Σ β e / ||Σ β e|| (unit length)."""
        norm = float(np.linalg.norm(self._sum))
        if norm == 0.0:
            return np.full(self.d, 1.0 / np.sqrt(self.d))
        return self._sum / norm

    def sample_matrices(self, count: int) -> Floats:
        """The estimate :meth:`matrix` repeated ``count`` times, (count, m, n): eq. (14) has no posterior."""
        if count < 0:
            raise InvalidProblemError(f"count: expected a non-negative number of samples, got {count!r}")
        return np.repeat(self.matrix()[None], int(count), axis=0)

    def matrix(self) -> Floats:
        """A representative of ĉ: the prior's first row and column and units when there is a prior."""
        return matrix_from_reduced(self.direction(), self.m, self.n, self._base)

    # -- experiment mode -----------------------------------------------------------------------------------------

    def choose(self, candidates: Sequence[Situation]) -> tuple[int, Ints]:
        """Show the candidate whose plan for an exploratory direction has the largest β (module docstring)."""
        checked = check_candidates(self.m, self.n, candidates)
        c = self.direction()
        # turn ĉ by `explore` radians in a random plane
        step = self._rng.normal(size=self.d)
        step -= (step @ c) * c
        norm = float(np.linalg.norm(step))
        angle = self.explore
        turned = c if norm == 0.0 else np.cos(angle) * c + np.sin(angle) * step / norm
        value = matrix_from_reduced(turned, self.m, self.n, self._base)
        best, best_beta, best_plan = 0, -1.0, np.zeros((self.m, self.n), dtype=np.int64)
        for k, (a, b) in enumerate(checked):
            x = dtp_plan(value, a, b)
            beta = float(np.linalg.norm(self.observation_vector(x)))
            if beta > best_beta:
                best, best_beta, best_plan = k, beta, x
        return best, best_plan

    # -- persistence ---------------------------------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """JSON-serializable state; :meth:`from_state` restores it exactly."""
        return {
            "name": self.name,
            "version": 1,
            "m": self.m,
            "n": self.n,
            "prior_weight": self.prior_weight,
            "explore": self.explore,
            "base": None if self._base is None else self._base.tolist(),
            "sum": self._sum.tolist(),
            "observations": self.observations,
            "used": self.used,
            "rng": rng_state(self._rng),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> SeedEstimator:
        """The estimator :meth:`state` described."""
        est = cls(int(state["m"]), int(state["n"]), prior_weight=state["prior_weight"], explore=state["explore"])
        est._base = None if state["base"] is None else np.array(state["base"], dtype=np.float64)
        est._sum = np.array(state["sum"], dtype=np.float64)
        est.observations = int(state["observations"])
        est.used = int(state["used"])
        est._rng = rng_from_state(state["rng"])
        return est
