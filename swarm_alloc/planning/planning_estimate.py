"""The estimate that plans: the candidate with the lowest expected regret under the posterior, the prior included.

An estimator's point estimate (its posterior mean, a cone fit, …) summarizes what it learned, but a few answers can
move it a long way off while the posterior still says little: truthful answers then make decisions worse. The
decision core therefore plans with the candidate that the posterior expects to decide best::

    Ĉ = argmin_k  mean_{c ~ posterior, (a, b) ∈ S}  (L_c(X*_c) − L_c(X_k)) / |L_c(X*_c)|

    candidates k:  the prior C0, the estimate that planned so far, the estimator's newest point estimate, and a
                   few posterior draws (drawn apart from the ones that score)
    S:             the field's recent situations and as many of the benchmark protocol's (DESIGN §5), so the
                   estimate is judged on what the fleet flies and beyond it
    X_k, X*_c:     the best plans for (a, b) under candidate k and under draw c

With no answer yet the posterior is the prior, whose centre is C0: the prior plans. The estimate that planned so
far stays unless another candidate is better by ``margin`` and by :data:`SURE` standard errors of the paired
difference (same draws, same situations), so the plan does not flicker between near-equals nor follow a few lucky
draws.
The work is bounded: draws × situations solves per choice, fewer of both on large problems (:data:`WORK_CELLS`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.learning.protocol import situation as protocol_situation
from swarm_alloc.tp.arrays import Floats, Ints

#: draws that score, field situations remembered, generic situations, posterior draws offered as candidates
SCORE_DRAWS, FIELD_SITUATIONS, GENERIC_SITUATIONS, CANDIDATE_DRAWS = 32, 6, 2, 0
#: above this many cells (m·n), a choice uses a quarter of the draws and situations
WORK_CELLS = 400
#: how much lower (a share) another candidate's expected regret must be to replace the estimate that planned
MARGIN = 0.002
#: … and by this many standard errors of the paired difference (the draws are few: a lucky draw must not switch)
SURE = 2.0

#: best_plans(values (K, m, n), a, b) -> the best plan of each, (K, m, n)
BestPlans = Callable[[ArrayLike, ArrayLike, ArrayLike], Ints]
Sampler = Callable[[int], Floats]


class PlanningEstimate:
    """Chooses the estimate that plans (module docstring) for an m × n problem.

    ``prior``: C0 (m, n) or None; ``best_plans(values, a, b)``: the core's best plan of each of values (K, m, n);
    ``rng``: draws the generic situations; ``margin``: the hysteresis.
    """

    def __init__(self, m: int, n: int, prior: ArrayLike | None, best_plans: BestPlans, rng: np.random.Generator,
                 margin: float = MARGIN) -> None:
        self.m, self.n = m, n
        self.prior = None if prior is None else np.asarray(prior, dtype=np.float64)
        self.best_plans = best_plans
        self.rng = rng
        self.margin = margin
        large = m * n > WORK_CELLS
        self.draws = SCORE_DRAWS // 4 if large else SCORE_DRAWS
        self.field: deque[tuple[Ints, Ints]] = deque(maxlen=max(1, FIELD_SITUATIONS // (3 if large else 1)))
        self.generic = 0 if 9 * m < n else GENERIC_SITUATIONS // (2 if large else 1)
        self.current: Floats | None = self.prior
        #: the last choice's expected regret per candidate (prior, current, newest, draws…), for reports
        self.last_scores: list[float] = []

    def remember(self, supply: ArrayLike, demand: ArrayLike) -> None:
        """A field situation {a, b} the fleet faced (kept: the last few)."""
        a, b = np.asarray(supply, dtype=np.int64), np.asarray(demand, dtype=np.int64)
        if a.sum() and b.sum():
            self.field.append((a.copy(), b.copy()))

    def choose(self, newest: ArrayLike, sample: Sampler) -> Floats:
        """The estimate to plan with now, given the estimator's ``newest`` point estimate (m, n) and its posterior
        ``sample(count) -> (count, m, n)``."""
        new = np.asarray(newest, dtype=np.float64)
        if self.current is None:
            self.current = new
        situations = list(self.field) + [protocol_situation(self.rng, self.m, self.n) for _ in range(self.generic)]
        if not situations:
            return self.current
        candidates = [self.current, new] + ([] if self.prior is None else [self.prior])
        if CANDIDATE_DRAWS:
            candidates += list(np.asarray(sample(CANDIDATE_DRAWS), dtype=np.float64))
        draws = np.asarray(sample(self.draws), dtype=np.float64)
        regrets = []  # per situation: (draws with L_c(X*_c) ≠ 0, K) relative regrets of the candidates
        for a, b in situations:
            plans = self.best_plans(candidates, a, b).astype(np.float64)  # (K, m, n)
            bests = (draws * self.best_plans(draws, a, b)).sum(axis=(1, 2))  # (D,)
            used = bests != 0.0
            values = np.einsum("kij,dij->dk", plans, draws[used])
            regrets.append(np.maximum(0.0, bests[used, None] - values) / np.abs(bests[used, None]))
        table = np.concatenate(regrets)  # (N, K)
        if not table.size:
            return self.current
        scores = table.mean(axis=0)
        self.last_scores = scores.tolist()
        k = int(np.argmin(scores))
        # paired over the same draws and situations: the gain over the estimate that planned, and its noise
        gain = table[:, 0] - table[:, k]
        noise = float(gain.std(ddof=1) / np.sqrt(gain.size)) if gain.size > 1 else 0.0
        if float(gain.mean()) > self.margin + SURE * noise:
            self.current = candidates[k]
        return self.current
