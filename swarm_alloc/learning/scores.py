"""Decision-quality scores of an estimate on held-out situations (DESIGN §5).

    coincidence = share of situations where the plan made with Ĉ is optimal under C*
    regret      = mean over situations of (L*(X*) − L*(X̂)) / L*(X*)
    angle       = angle (degrees) between the reduced vectors of Ĉ and C*

:meth:`HeldOut.scores` solves the DTP with Ĉ on every situation (exact).  :meth:`HeldOut.coincidence_of` is the
fast form for learning curves: it tests whether each X* is the *unique* optimum for the estimate's direction in one
batched certificate test — the same number whenever Ĉ's optimal plan is unique; a tie of Ĉ counts as a miss
there (the exact form then depends on how the solver breaks the tie).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.protocol import situations
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import CertificateStack, angle_between, reduced_vector

Floats = NDArray[np.float64]
Ints = NDArray[np.int64]

#: the number of held-out situations of the benchmark protocol
HELD_OUT = 300
#: the margin (unit-direction units) by which X* must beat every other plan to count in the fast coincidence
STRICT = 1e-7


@dataclass(frozen=True)
class Scores:
    """Scores of one estimate: coincidence and regret are shares in [0, 1], angle in degrees."""

    coincidence: float
    regret: float
    angle: float


def held_out_situations(m: int, n: int, seed: int, count: int = HELD_OUT) -> list[tuple[Ints, Ints]]:
    """The protocol's held-out situations, from their own seed."""
    return situations(np.random.default_rng([seed, 0x5C0E]), m, n, count)


class HeldOut:
    """Held-out situations with the true matrix's optimal plans precomputed.

    Args:
        true: C* (m, n).
        cases: (supply (m,), demand (n,)) pairs.
    """

    def __init__(self, true: ArrayLike, cases: Sequence[tuple[ArrayLike, ArrayLike]]) -> None:
        self.true = np.asarray(true, dtype=np.float64)
        if not cases:
            raise InvalidProblemError("cases: expected at least one held-out situation")
        self.cases = [(np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)) for a, b in cases]
        plans = [solve_transport(self.true, a, b) for a, b in self.cases]
        self.best_plans = [p.flows for p in plans]
        self.best_values: Floats = np.array([p.objective for p in plans])
        self._stack = CertificateStack(self.best_plans)
        self._true_reduced = reduced_vector(self.true)

    def coincidence_of(self, direction: ArrayLike) -> float:
        """The share of situations whose X* is optimal for the direction (reduced vector (d,) or matrix)."""
        c = np.asarray(direction, dtype=np.float64)
        if c.ndim == 2:
            c = reduced_vector(c)
        norm = float(np.linalg.norm(c))
        if norm == 0.0:
            return 0.0
        # strictly optimal (a unique optimum): a tie of the estimate counts as a miss, as the solver may break it
        # either way
        return float(self._stack.optimal(c / norm, -STRICT)[:, 0].mean())

    def scores(self, estimate: ArrayLike) -> Scores:
        """Exact scores of the (m, n) estimate Ĉ: the DTP solved with Ĉ on every situation."""
        c_hat = np.asarray(estimate, dtype=np.float64)
        if c_hat.shape != self.true.shape:
            raise InvalidProblemError(f"estimate: expected shape {self.true.shape}, got {c_hat.shape}")
        hits = 0
        regret = 0.0
        for (a, b), best in zip(self.cases, self.best_values, strict=True):
            x = solve_transport(c_hat, a, b).flows
            value = float((self.true * x).sum())
            gap = float(best - value)
            if gap <= 1e-9 * max(1.0, abs(best)):
                hits += 1
                continue
            regret += gap / abs(best) if best != 0 else 0.0
        count = len(self.cases)
        return Scores(hits / count, regret / count, angle_between(reduced_vector(c_hat), self._true_reduced))


def rounds_to(curve: np.ndarray, level: float, start: int = 0) -> int | None:
    """The first round (1-based, > start) from which the curve stays ≥ level to its end; None if it never does."""
    below = np.flatnonzero(curve[start:] < level)
    if below.size == 0:
        return start + 1
    first_ok = start + int(below[-1]) + 1
    return first_ok + 1 if first_ok < curve.size else None
