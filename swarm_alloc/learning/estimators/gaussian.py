"""The Gaussian learner: a Gaussian belief over c̃, moved by each comparison in closed form.

A comparison is one noisy step (DESIGN §5): the operator prefers x to y with probability 1 − ε when
c̃·g ≥ 0, g = x̃ − ỹ, and ε otherwise. The belief is N(μ, Σ) over c̃ ∈ R^d; only its direction matters, and
N(0, I) is the uniform prior over directions. Each answer is taken by assumed-density filtering — the update that
keeps the first two moments of belief × likelihood (Minka's noisy step, the site of the Bayes-point machine's EP):

    s = √(gᵀΣg),  z = μ·g / s,  Z = ε + (1 − 2ε) Φ(z),  α = (1 − 2ε) φ(z) / (Z s)
    μ ← μ + α Σg,  Σ ← Σ − α (α + μ·g / s²) (Σg)(Σg)ᵀ

The flip rate is learned: one filter per rate of :data:`~swarm_alloc.learning.estimators.bayes.ERROR_GRID` (and,
with a prior C0, per prior strength of :data:`PRIOR_STRENGTHS`), weighted by its prior × its evidence Π Z.

Why a second learner. In high dimension the particle learner's cloud collapses: at 5×10 (d = 36) after 75
comparisons it was 1° wide and 77° from the truth. A Gaussian keeps the spread the answers leave, costs O(d²) per
answer, and asks the pair of plans whose answer is nearest a coin toss under it: at 5×10, ε = 0.1, 10 truths, it
reaches 2.78 % held-out regret at 150 comparisons where the particles reach 5.13 % (``bench learning --parts
answers``). At 3×4 the particles do better (0.96 against 0.77 coincidence at 30 comparisons): the learner to use
there is ``bayes``.

A change of preferences: a CUSUM of log(P_fresh / P_post) over the operator's comparisons, P_fresh the predictive of
a fresh belief that took the comparisons since the CUSUM's last zero (the Bayes factor of a change there, as in
``bayes``); past ``change_threshold`` that fresh belief replaces the old one. At 3×4, C* replaced after 60
comparisons, truths 0–19, the coincidence 40 comparisons later went from 0.37 to 0.63; at 5×10, after 100, a
fresh start rarely predicts better than the still broad belief and the detector seldom fires.

Ratings are used as far as a Gaussian can: the operator's own plan X in a correction beats the other plans of its
situation — it enters as comparisons of X against the plans that posterior draws make there (:data:`IMPLIED_DRAWS`),
at the same flip rate; a plan rated good, against one draw's plan (:data:`RATED_DRAWS`). A bad rating (c̃ outside
a cone: not a convex set) is counted and not used; ``bayes`` uses it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import ndtr

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators.base import (
    Floats,
    Ints,
    Situation,
    check_candidates,
    check_plan,
    check_situation,
    cusum_step,
    distinct_plans,
    dtp_plans,
    pack_array,
    rng_from_state,
    rng_state,
    unpack_array,
)
from swarm_alloc.learning.estimators.bayes import ERROR_GRID, ERROR_PRIOR_POWER, SOLVE_CELLS
from swarm_alloc.learning.estimators.comparisons import feasible_plan, plan_gap
from swarm_alloc.tp.optimality import matrix_from_reduced, reduced_dimension, reduced_vector

#: prior strengths κ / √d tried with a prior C0 (belief N(κ·ĉ0, I)): the prior's direction is typically
#: ≈ 90°, 45°, 18° and 6° off; the evidence chooses among them
PRIOR_STRENGTHS = (0.0, 1.0, 3.0, 10.0)
#: posterior draws whose plans are the candidates of a choice (besides the belief's mean)
CHOICE_DRAWS = 8
#: posterior draws whose plans the operator's own plan (a correction) is compared with …
IMPLIED_DRAWS = 8
#: … and a plan rated good: it is acceptable to them (within their tolerance), not surely better than every other
#: (survey-10, seed 1: with 8 draws the held-out regret rose from the prior's 10.2 % to 26 % after the first good
#: rating; with 1, at most 10.8 %)
RATED_DRAWS = 1
#: posterior draws that choose a rating experiment (the share of them that makes a plan)
RATING_DRAWS = 32
#: the largest d: every filter holds a d × d covariance, and the state after each answer keeps one triangle of each
#: (at d = 200, 24 filters: 3.9 MB, as much as ``bayes``'s particles at 200 drones; at 800 it would be 61 MB)
MAX_D = 200
#: a filter whose weight is below this takes no part in predictions and draws
NEGLIGIBLE = 1e-9


class GaussianEstimator:
    """The Gaussian learner (module docstring) for m task classes × n drones.

    Args:
        m, n: task classes × drones (both ≥ 2, (m − 1)(n − 1) ≤ :data:`MAX_D`).
        prior: an (m, n) a-priori matrix C0, or None (the uniform direction).
        seed: seeds every random choice.
        flip_rate: the operator's flip rate if known; None learns it on ``ERROR_GRID``.
        change_threshold: the CUSUM level (nats) that declares a change of preferences (module docstring);
            ``inf`` disables it.
    """

    name = "gaussian"
    #: comparisons are what it learns from best
    takes_comparisons = True

    def __init__(
        self, m: int, n: int, *, prior: ArrayLike | None = None, seed: int = 0, flip_rate: float | None = None,
        change_threshold: float = 8.0,
    ) -> None:
        if m < 2 or n < 2:
            raise InvalidProblemError(f"shape: expected m, n ≥ 2, got ({m}, {n})")
        self.m, self.n = m, n
        self.d = d = reduced_dimension(m, n)
        if d > MAX_D:
            raise InvalidProblemError(
                f"shape: the gaussian estimator holds d × d covariances up to d = {MAX_D}, got d = {d} for {m} × {n}"
                " (use the bayes estimator)"
            )
        if flip_rate is not None and not 0.0 <= float(flip_rate) < 0.5:
            raise InvalidProblemError(f"flip_rate: expected a rate in [0, 0.5), got {flip_rate!r}")
        if not float(change_threshold) > 0.0:
            raise InvalidProblemError(f"change_threshold: expected nats > 0 (inf: off), got {change_threshold!r}")
        self.seed = int(seed)
        self.flip_rate = None if flip_rate is None else float(flip_rate)
        self.change_threshold = float(change_threshold)
        self._base: Floats | None = None
        unit = np.zeros(d)
        if prior is not None:
            c0 = np.asarray(prior, dtype=np.float64)
            if c0.shape != (m, n) or not np.all(np.isfinite(c0)):
                raise InvalidProblemError(f"prior: expected a finite ({m}, {n}) matrix, got shape {c0.shape}")
            self._base = c0
            r0 = reduced_vector(c0)
            norm = float(np.linalg.norm(r0))
            if norm > 0.0:
                unit = r0 / norm
        flips = np.array([self.flip_rate] if self.flip_rate is not None else ERROR_GRID, dtype=np.float64)
        strengths = np.array(PRIOR_STRENGTHS if unit.any() else (0.0,), dtype=np.float64) * math.sqrt(d)
        grid_flip, grid_strength = np.meshgrid(flips, strengths, indexing="ij")
        #: per filter f: its flip rate, prior log weight, mean (F, d), covariance (F, d, d) and log evidence
        self._flips: Floats = grid_flip.ravel()
        log_prior = ERROR_PRIOR_POWER * np.log1p(-self._flips)
        self._log_prior: Floats = log_prior - math.log(float(np.exp(log_prior).sum()))
        self._mu: Floats = grid_strength.ravel()[:, None] * unit[None, :]
        self._sigma: Floats = np.repeat(np.eye(d)[None], self._flips.size, axis=0)
        self._log_evidence: Floats = np.zeros(self._flips.size)
        #: the means before any answer (the covariances were I)
        self._mu0: Floats = self._mu.copy()
        # the change detector: its CUSUM, the comparisons since its last zero and a fresh belief that took them
        self._cusum = 0.0
        self._window: list[Floats] = []
        self._fresh: GaussianEstimator | None = None
        #: the answer counts at which a change of preferences was declared
        self.changes: list[int] = []
        self._rng = np.random.default_rng(self.seed)
        self._chol: dict[int, Floats] = {}
        self.observations = 0
        #: bad ratings taken and not used (module docstring)
        self.unused_bad = 0

    # -- the belief ----------------------------------------------------------------------------------------------

    def weights(self) -> Floats:
        """The filters' posterior weights (F,)."""
        log_w = self._log_prior + self._log_evidence
        w = np.exp(log_w - log_w.max())
        out: Floats = w / w.sum()
        return out

    def comparison_flip_rate(self) -> float:
        """Posterior mean of the flip rate."""
        return float(self.weights() @ self._flips)

    def direction(self) -> Floats:
        """The filters' unit mean directions averaged by weight, normalized ((m − 1)(n − 1),); before any answer
        and without a prior, the all-ones direction."""
        norms = np.linalg.norm(self._mu, axis=1)
        live = norms > 0.0
        if not live.any():
            return np.full(self.d, 1.0 / math.sqrt(self.d))
        total = self.weights()[live] @ (self._mu[live] / norms[live, None])
        norm = float(np.linalg.norm(total))
        out: Floats = total / norm if norm > 0.0 else self._mu[int(np.argmax(norms))] / float(norms.max())
        return out

    def matrix(self) -> Floats:
        """A representative of :meth:`direction` (the prior's first row, column and units when there is one)."""
        return matrix_from_reduced(self.direction(), self.m, self.n, self._base)

    def _draw_directions(self, count: int) -> Floats:
        """``count`` unit draws (count, d) of the belief: a filter by weight, then its Gaussian."""
        w = self.weights()
        w = np.where(w < NEGLIGIBLE, 0.0, w)
        picks = self._rng.choice(w.size, size=int(count), p=w / w.sum())
        noise = self._rng.normal(size=(int(count), self.d))
        out = np.empty((int(count), self.d))
        for k, f in enumerate(picks):
            out[k] = self._mu[f] + self._factor(int(f)) @ noise[k]
        norms = np.linalg.norm(out, axis=1, keepdims=True)
        out /= np.where(norms > 0.0, norms, 1.0)
        return out

    def _factor(self, f: int) -> Floats:
        """A factor L (d, d) with L Lᵀ = filter f's covariance (cached until it moves): Cholesky's, or — when
        rounding in many rank-one downdates left it not quite positive definite — the eigenvectors scaled by the
        square roots of its eigenvalues clipped at 0."""
        factor = self._chol.get(f)
        if factor is None:
            sigma = self._sigma[f]
            jitter = 1e-12 * max(1.0, abs(float(np.trace(sigma))) / self.d)
            try:
                factor = np.linalg.cholesky(sigma + jitter * np.eye(self.d))
            except np.linalg.LinAlgError:
                values, vectors = np.linalg.eigh(0.5 * (sigma + sigma.T))
                factor = vectors * np.sqrt(np.clip(values, 0.0, None))[None, :]
            self._chol[f] = factor
        return factor

    def _plan_values(self, directions: Floats) -> Floats:
        """The matrices (K, m, n) the belief's plans are made with for ``directions`` (K, d): c̃ with a first row and
        column of 0 (every representative makes the same plans)."""
        return np.array([matrix_from_reduced(c, self.m, self.n) for c in directions]).reshape(-1, self.m, self.n)

    def sample_matrices(self, count: int) -> Floats:
        """``count`` draws of C (count, m, n) from the belief, each a representative like :meth:`matrix`."""
        if count < 0:
            raise InvalidProblemError(f"count: expected a non-negative number of samples, got {count!r}")
        return np.array([matrix_from_reduced(c, self.m, self.n, self._base) for c in self._draw_directions(count)]
                        ).reshape(int(count), self.m, self.n)

    def predictive(self, gaps: Floats) -> Floats:
        """P(the operator prefers x to y) for plan differences x̃ − ỹ (K, d) → (K,)."""
        w = self.weights()
        p = np.zeros(gaps.shape[0])
        for f in np.flatnonzero(w >= NEGLIGIBLE):
            eps = float(self._flips[f])
            mean = gaps @ self._mu[f]
            spread = np.sqrt(np.maximum(np.einsum("kd,kd->k", gaps @ self._sigma[f], gaps), 1e-300))
            p += w[f] * (eps + (1.0 - 2.0 * eps) * ndtr(mean / spread))
        return p

    # -- observing -----------------------------------------------------------------------------------------------

    def _take(self, gap: Floats) -> None:
        """Condition every filter on one preference with plan difference ``gap`` (d,) (module docstring)."""
        if not gap.any():
            return  # the same plan twice: nothing said
        for f in range(self._flips.size):
            eps = float(self._flips[f])
            sigma = self._sigma[f]
            sg = sigma @ gap
            var = float(gap @ sg)
            if var <= 0.0:
                continue  # the belief is sure along g already
            s = math.sqrt(var)
            mean = float(self._mu[f] @ gap)
            z = mean / s
            evidence = eps + (1.0 - 2.0 * eps) * float(ndtr(z))
            alpha = (1.0 - 2.0 * eps) * math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi) / (evidence * s)
            self._mu[f] = self._mu[f] + alpha * sg
            sigma -= (alpha * (alpha + mean / var)) * np.outer(sg, sg)
            self._log_evidence[f] += math.log(max(evidence, 1e-300))
        self._chol.clear()

    def _compare(self, gap: Floats) -> None:
        """Take one comparison the operator made (``gap`` (d,): preferred − other) and watch it for a change."""
        if not gap.any() or math.isinf(self.change_threshold):
            self._take(gap)
            return
        p_post = float(self.predictive(gap[None, :])[0])
        p_fresh = self._start_predictive(gap) if self._fresh is None else float(self._fresh.predictive(gap[None, :])[0])
        self._take(gap)
        self._cusum = cusum_step(self._cusum, p_fresh, p_post)
        if self._cusum == 0.0:
            self._window, self._fresh = [], None
            return
        if self._fresh is None:
            self._fresh = self._start()
        self._fresh._take(gap)
        self._window.append(gap)
        if self._cusum > self.change_threshold:  # the fresh start explains the window better: it is the belief now
            self._mu, self._sigma, self._log_evidence = self._fresh._mu, self._fresh._sigma, self._fresh._log_evidence
            self._chol.clear()
            self.changes.append(self.observations)
            self._cusum, self._window, self._fresh = 0.0, [], None

    def _start_predictive(self, gap: Floats) -> float:
        """P(the answer ``gap`` (d,)) under the belief before any answer: each filter N(μ0, I) at its prior weight."""
        w = np.exp(self._log_prior)
        p = self._flips + (1.0 - 2.0 * self._flips) * ndtr(self._mu0 @ gap / float(np.linalg.norm(gap)))
        return float(w @ p / w.sum())

    def _start(self) -> GaussianEstimator:
        """A fresh belief: this one before any answer (no change detector of its own)."""
        return GaussianEstimator(self.m, self.n, prior=self._base, seed=self.seed, flip_rate=self.flip_rate,
                                 change_threshold=math.inf)

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike, other: ArrayLike) -> None:
        """For one situation the operator prefers plan ``preferred`` to ``other`` (both (m, n), feasible for it)."""
        a, b = check_situation(self.m, self.n, supply, demand)
        x = feasible_plan(self.m, self.n, "preferred", preferred, a, b)
        y = feasible_plan(self.m, self.n, "other", other, a, b)
        self._compare(plan_gap(x, y))
        self.observations += 1

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None:
        """One rating: a good plan beats the plan one draw of the belief makes for its situation (:data:`RATED_DRAWS`,
        module docstring); a bad one is counted only."""
        check_situation(self.m, self.n, supply, demand)
        x = check_plan(self.m, self.n, plan)
        self.observations += 1
        if not good:
            self.unused_bad += 1
            return
        self._good_plan(x, RATED_DRAWS)

    def _good_plan(self, x: Ints, draws: int) -> None:
        """X is a good plan: it beats the plans ``draws`` draws of the belief make for the sub-situation X ships (a
        plan that serves other rows or columns is not comparable in c̃)."""
        rows, cols = x.sum(axis=1), x.sum(axis=0)
        if not rows.any():
            return
        seen = {x.tobytes()}
        for y in dtp_plans(self._plan_values(self._draw_directions(draws)), rows, cols):
            if y.tobytes() not in seen:
                seen.add(y.tobytes())
                self._take(plan_gap(x, y))

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike, corrected: ArrayLike) -> None:
        """The operator rejected ``shown`` and gave ``corrected``: it beats ``shown`` and is a good plan."""
        a, b = check_situation(self.m, self.n, supply, demand)
        x = feasible_plan(self.m, self.n, "shown", shown, a, b)
        y = feasible_plan(self.m, self.n, "corrected", corrected, a, b)
        self._compare(plan_gap(y, x))
        self._good_plan(y, IMPLIED_DRAWS)
        self.observations += 1

    # -- questions -----------------------------------------------------------------------------------------------

    def _candidate_plans(self, candidates: Sequence[Situation]) -> list[list[Ints]]:
        """Per candidate situation (as many as :data:`SOLVE_CELLS` allows, the first first), the distinct DTP plans
        of the belief's mean and :data:`CHOICE_DRAWS` draws."""
        checked = check_candidates(self.m, self.n, candidates)
        directions = np.vstack([self.direction()[None, :], self._draw_directions(CHOICE_DRAWS)])
        values = self._plan_values(directions)
        return distinct_plans(values, checked[: max(1, SOLVE_CELLS // (self.m * self.n * len(values)))])

    def choose_comparison(self, candidates: Sequence[Situation]) -> tuple[int, Ints, Ints]:
        """The candidate situation and two of its plans (those of the belief's mean and draws) whose comparison is
        nearest a coin toss under the belief; the mean's plan twice when every plan agrees (nothing to ask)."""
        plans = self._candidate_plans(candidates)
        pairs = [(k, i, j) for k, ps in enumerate(plans) for i in range(len(ps)) for j in range(i + 1, len(ps))]
        if not pairs:
            return 0, plans[0][0], plans[0][0]
        gaps = np.array([plan_gap(plans[k][i], plans[k][j]) for k, i, j in pairs])
        k, i, j = pairs[int(np.argmin(np.abs(self.predictive(gaps) - 0.5)))]
        return k, plans[k][i], plans[k][j]

    def choose(self, candidates: Sequence[Situation]) -> tuple[int, Ints]:
        """Experiment mode: the candidate plan that :data:`RATING_DRAWS` draws of the belief make nearest half the
        time — the rating whose answer is nearest a coin toss among the plans the belief makes (the first
        candidates as many as :data:`SOLVE_CELLS` allows)."""
        checked = check_candidates(self.m, self.n, candidates)
        values = self._plan_values(self._draw_directions(RATING_DRAWS))
        best: tuple[float, int, Ints] | None = None
        for k, (a, b) in enumerate(checked[: max(1, SOLVE_CELLS // (self.m * self.n * RATING_DRAWS))]):
            made: dict[bytes, tuple[int, Ints]] = {}
            for x in dtp_plans(values, a, b):
                made[x.tobytes()] = (made.get(x.tobytes(), (0, x))[0] + 1, x)
            for count, x in made.values():
                score = abs(count / RATING_DRAWS - 0.5)
                if best is None or score < best[0]:
                    best = (score, k, x)
        assert best is not None  # at least one candidate, at least one draw
        return best[1], best[2]

    # -- persistence ---------------------------------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """JSON-serializable state; :meth:`from_state` restores it exactly (the same future outputs)."""
        return {
            "name": self.name,
            "version": 3,
            "m": self.m,
            "n": self.n,
            "seed": self.seed,
            "flip_rate": self.flip_rate,
            "change_threshold": self.change_threshold,
            "cusum": self._cusum,
            "window": [g.tolist() for g in self._window],
            "changes": list(self.changes),
            "base": None if self._base is None else self._base.tolist(),
            "mu": pack_array(self._mu),
            # every update keeps Σ symmetric bit for bit (Σ − k·(Σg)(Σg)ᵀ from I): its upper triangle is all of it
            "sigma_upper": pack_array(self._sigma[:, *np.triu_indices(self.d)]),
            "log_evidence": pack_array(self._log_evidence),
            "observations": self.observations,
            "unused_bad": self.unused_bad,
            "rng": rng_state(self._rng),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> GaussianEstimator:
        """The estimator :meth:`state` described."""
        est = cls(int(state["m"]), int(state["n"]), prior=state["base"], seed=int(state["seed"]),
                  flip_rate=state["flip_rate"], change_threshold=float(state.get("change_threshold", 8.0)))
        mu, evidence = unpack_array(state["mu"]), unpack_array(state["log_evidence"])
        if "sigma" in state:  # versions 1 and 2
            sigma = unpack_array(state["sigma"])
        else:
            sigma = _symmetric(unpack_array(state["sigma_upper"]), est.d)
        if mu.shape != est._mu.shape or sigma.shape != est._sigma.shape or evidence.shape != est._log_evidence.shape:
            raise InvalidProblemError(f"state: expected a belief of {est._mu.shape[0]} filters of d = {est.d}")
        est._mu, est._sigma, est._log_evidence = mu.copy(), sigma.copy(), evidence.copy()
        est.observations = int(state["observations"])
        est.unused_bad = int(state["unused_bad"])
        est._rng = rng_from_state(state["rng"])
        # version 2: the change detector (a version 1 state starts it afresh); version 3: Σ's upper triangle only
        est._cusum = float(state.get("cusum", 0.0))
        est._window = [np.array(g, dtype=np.float64) for g in state.get("window", [])]
        est.changes = [int(c) for c in state.get("changes", [])]
        if est._window:
            est._fresh = est._start()
            for gap in est._window:
                est._fresh._take(gap)
        return est


def _symmetric(upper: Floats, d: int) -> Floats:
    """The (F, d, d) stack of symmetric matrices whose upper triangles (F, d(d + 1)/2) are ``upper`` (row by row)."""
    if upper.ndim != 2 or upper.shape[1] != d * (d + 1) // 2:
        raise InvalidProblemError(
            f"state: expected sigma_upper of shape (filters, {d * (d + 1) // 2}), got {upper.shape}"
        )
    rows, cols = np.triu_indices(d)
    out = np.empty((upper.shape[0], d, d))
    out[:, rows, cols] = upper
    out[:, cols, rows] = upper
    return out
