"""The supervisor's audit (seed paper, source 6): do the operator's ratings fit the supervisor's target?

The supervisor rates every rated plan with its own matrix (acceptable or not, as
:class:`~swarm_alloc.learning.simulated_operator.SimulatedOperator` does without errors)
and compares with the operator's rating.  An
honest operator disagrees at most at rate ``honest_error`` (its type I/II errors); a careless one (random
ratings) about half the time, a corrupt one (inverted ratings) nearly always.  A CUSUM of the log-likelihood
ratio of "disagreement rate ``suspect_error``" against "``honest_error``" watches the stream::

    S_k = max(0, S_{k−1} + log(ε₁/ε₀))           on a disagreement
    S_k = max(0, S_{k−1} + log((1 − ε₁)/(1 − ε₀)))   on an agreement
    flag when S_k ≥ threshold

so a corruption that starts late is caught as well as one from the start.  :func:`audit_power` measures, by
simulation, how often an honest, a careless and a corrupt operator are flagged within k ratings.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.protocol import situation, true_matrix
from swarm_alloc.learning.simulated_operator import SimulatedOperator
from swarm_alloc.tp import solve_transport

Floats = NDArray[np.float64]


@dataclass(frozen=True)
class AuditVerdict:
    """The audit so far: ``flagged`` at rating ``at`` (1-based; None if not flagged)."""

    flagged: bool
    at: int | None
    ratings: int
    disagreements: int
    statistic: float

    @property
    def disagreement_rate(self) -> float:
        return self.disagreements / self.ratings if self.ratings else 0.0


class Audit:
    """A CUSUM audit of one operator's ratings against the supervisor's ``target`` matrix (module docstring).

    Args:
        target: the supervisor's (m, n) matrix.
        tolerance: the supervisor's relative indifference band (as the operator's).
        honest_error: the disagreement rate an honest operator may have (ε₀).
        suspect_error: the disagreement rate to detect (ε₁ > ε₀).
        threshold: the CUSUM level that flags (nats; default log 100).
    """

    def __init__(
        self,
        target: ArrayLike,
        *,
        tolerance: float = 0.0,
        honest_error: float = 0.1,
        suspect_error: float = 0.35,
        threshold: float = math.log(100.0),
    ) -> None:
        if not 0.0 < honest_error < suspect_error < 1.0:
            raise InvalidProblemError(
                f"honest_error, suspect_error: expected 0 < ε₀ < ε₁ < 1, got {honest_error!r}, {suspect_error!r}"
            )
        if not threshold > 0.0:
            raise InvalidProblemError(f"threshold: expected a positive number, got {threshold!r}")
        self._judge = SimulatedOperator(target, tolerance=tolerance)
        self._up = math.log(suspect_error / honest_error)
        self._down = math.log((1.0 - suspect_error) / (1.0 - honest_error))
        self.threshold = threshold
        self.statistic = 0.0
        self.ratings = 0
        self.disagreements = 0
        self.flagged_at: int | None = None

    def add(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, rating: bool) -> bool:
        """Take one rating; True if the operator is flagged (now or before)."""
        expected = self._judge.acceptable(supply, demand, plan)
        disagree = bool(rating) != expected
        self.ratings += 1
        self.disagreements += disagree
        self.statistic = max(0.0, self.statistic + (self._up if disagree else self._down))
        if self.flagged_at is None and self.statistic >= self.threshold:
            self.flagged_at = self.ratings
        return self.flagged_at is not None

    def verdict(self) -> AuditVerdict:
        return AuditVerdict(
            self.flagged_at is not None, self.flagged_at, self.ratings, self.disagreements, self.statistic
        )


def audit_ratings(
    target: ArrayLike, ratings: Iterable[tuple[ArrayLike, ArrayLike, ArrayLike, bool]], **options: float
) -> AuditVerdict:
    """Audit a sequence of (supply, demand, plan, rating) against the supervisor's ``target``."""
    audit = Audit(target, **options)
    for supply, demand, plan, rating in ratings:
        audit.add(supply, demand, plan, rating)
    return audit.verdict()


#: the operators :func:`audit_power` simulates: honest (errors ε), careless (random), corrupt (inverted, errors ε)
KINDS = ("honest", "careless", "corrupt")


def audit_power(
    m: int, n: int, *, within: Iterable[int] = (10, 20, 40), trials: int = 200, error: float = 0.1, seed: int = 0
) -> dict[str, dict[int, float]]:
    """The share of simulated operators of each kind flagged within k ratings, for each k in ``within``.

    The plans rated are half the supervisor's own optimal plans and half the optimal plans of an unrelated
    random matrix (as a learning system shows both good and bad plans).
    """
    ks = sorted(set(int(k) for k in within))
    if not ks or ks[0] < 1 or trials < 1:
        raise InvalidProblemError("within: expected positive rating counts; trials: expected ≥ 1")
    rng = np.random.default_rng([seed, 0xA0D])
    flagged_at: dict[str, list[int | None]] = {kind: [] for kind in KINDS}
    for _ in range(trials):
        target = true_matrix(rng, m, n)
        other = true_matrix(rng, m, n)
        stream = []
        for t in range(ks[-1]):
            a, b = situation(rng, m, n)
            plan = solve_transport(target if t % 2 == 0 else other, a, b).flows
            stream.append((a, b, plan))
        for kind in KINDS:
            op = SimulatedOperator(target, error=error, seed=int(rng.integers(2**31)))
            coin = np.random.default_rng(int(rng.integers(2**31)))
            audit = Audit(target)
            for a, b, plan in stream:
                honest = op.rate(a, b, plan)
                if kind == "careless":
                    rating = bool(coin.uniform() < 0.5)
                elif kind == "corrupt":
                    rating = not honest
                else:
                    rating = bool(honest)
                if audit.add(a, b, plan, rating):
                    break
            flagged_at[kind].append(audit.flagged_at)
    return {
        kind: {k: float(np.mean([f is not None and f <= k for f in at])) for k in ks} for kind, at in flagged_at.items()
    }
