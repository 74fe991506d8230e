"""A Bayesian inverse-TP learner: a posterior over directions of c̃ from good *and* bad ratings.

Model.  The operator has a hidden unit direction c (of the reduced vector, DESIGN §2).  A shown plan X is
*acceptable* for c when X is optimal for c within an indifference band τ (potentials with u_i + v_j ≥ c_ij − τ,
τ in units of a unit-length direction per unit of work; τ = 0: exactly optimal).  The rating is then flipped by
the operator's errors::

    P(good | acceptable) = 1 − ε_II      (type II: a good plan rated bad)
    P(good | not acceptable) = ε_I       (type I: a bad plan rated good)

Inference.  Sequential Monte Carlo: K particles c_k on the sphere, prior uniform or a vMF mixture around the
prior's direction.  Per particle and per τ level the (forgetting-weighted) counts of the four outcomes
(acceptable/not × good/bad) are kept, so the likelihood of every (ε_I, ε_II) on a grid — and of every τ level —
is a dot product: the error rates and the tolerance are learned by exact marginalization over the grid, or fixed
when given.  When the effective sample size falls below K/2 the particles are resampled and moved by
Metropolis–Hastings steps (a random walk on the sphere shaped by the particles' covariance) whose acceptance
re-tests every remembered plan for the proposals in one batch (:class:`~swarm_alloc.tp.optimality.CertificateStack`).

Exact moves alternate with those steps (:mod:`.great_circle`): along a random great circle, a slice-sampling step
for the whole posterior when ratings are remembered (their cones' intersection is far narrower than a random walk's
steps in high dimension), and a Gibbs step from the comparisons' piecewise-constant likelihood when only comparisons
are (the prior by a Metropolis–Hastings correction). Particles that lost the answers' small set (the cone fit far
more probable than all of them) restart at the cone fit (in a narrow cloud around it when only comparisons are
remembered), and exact moves spread them. The point estimate is the posterior mean (:meth:`BayesEstimator.direction`).

Drift.  Old answers fade with a half-life (``half_life`` answers), and a CUSUM of log(P_fresh(q) / P_post(q)) —
how much better a fresh start predicts each answer than the posterior: fresh prior draws for a rating, and for a
comparison the same draws conditioned on the answers since the CUSUM's last zero — detects a change of
preferences: past ``change_threshold`` the answers before the CUSUM's last zero are dropped and the posterior is
rebuilt from the prior and the recent answers. Recent windows of comparisons, each with its own fresh start, sum the
same ratio beside it (a window-limited likelihood-ratio test), so that a CUSUM whose fresh start learned the old
preferences does not hide a change; the one that passes the threshold says which answers the rebuilt posterior keeps.

Experiment mode.  For every candidate situation, the plans of the posterior mean and of a few posterior samples
are candidate plans; the one shown maximizes the expected information of its rating (the mutual information of the
binary rating and c, with the learned error rates), P(acceptable) estimated on an equally weighted resample of the
particles.  The work is bounded: :data:`SOLVE_CELLS` caps the plans solved (cells × solves: a large fleet offers
its first candidates only), ``choose_budget`` the reduced costs computed (cells of the candidate plans ×
particles tested: deterministic, so a seeded replay stays reproducible on any machine), ``choose_budget_s`` the
wall-clock seconds (off by default: a live station may set it, a replay then depends on the machine).  Over a
budget, fewer particles are tested per plan first (down to :data:`MIN_CHOOSE_PARTICLES`), then fewer plans (the
first candidates' first); :attr:`BayesEstimator.last_choice` says what was evaluated and whether a budget was hit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
    dtp_plan,
    dtp_plans,
    pack_array,
    rng_from_state,
    rng_state,
    unpack_array,
)
from swarm_alloc.learning.estimators.choice_report import ChoiceReport, entropy_bits
from swarm_alloc.learning.estimators.comparisons import feasible_plan, most_telling_pair, plan_gap
from swarm_alloc.learning.estimators.cone_fit import fit_centre, fit_cones
from swarm_alloc.learning.estimators.directions import (
    PRIOR_ANGLES,
    DirectionPrior,
    vmf_concentration,
    vmf_log_normalizer,
    vmf_sample,
)
from swarm_alloc.learning.estimators.great_circle import HalfSpaces, circle_move, slice_move
from swarm_alloc.learning.estimators.logsum import logsumexp
from swarm_alloc.tp.optimality import (
    NUMERIC_SLACK,
    CertificateStack,
    PlanCertificate,
    matrix_from_reduced,
    plan_normals,
    reduced_dimension,
    reduced_vector,
)

#: the grid of error rates learned over (both types), unless a rate is given
ERROR_GRID = (0.01, 0.03, 0.06, 0.1, 0.15, 0.2)
#: the prior weight of an error rate ε on the grid: ∝ (1 − ε)^9, a Beta(1, 10) kernel (operators are mostly right)
ERROR_PRIOR_POWER = 9.0
#: the grid of tolerances learned over with ``tolerance="learn"`` (unit-direction units per unit of work)
TOLERANCE_GRID = (0.0, 0.01, 0.03, 0.08)

#: the share of Metropolis–Hastings proposals drawn independently from the prior
INDEPENDENT_SHARE = 0.15
#: the share of proposals drawn from a vMF around a direction inside the cones of the good plans (:meth:`_guide`):
#: in high dimension those cones are too narrow for prior draws or a random walk to find
GUIDED_SHARE = 0.3
#: the typical angle (degrees) of the guided proposal around its centre
GUIDED_ANGLE = 10.0
#: a good rating on plans this improbable under the posterior triggers a rejuvenation at once
SURPRISE = 0.05
#: how many of the most recent good plans centre the guided proposals
GUIDE_PLANS = 80
#: how many of the most recent comparisons enter the cone fit as half-spaces
GUIDE_COMPARISONS = 400
#: comparisons enter the cone fit only above this dimension d (below, the particles find their intersection
#: alone, and a fit's pull cost a 3×4 learner of comparisons a third of its coincidence at 30 answers)
GUIDE_COMPARISONS_ABOVE = 12
#: the plans :meth:`BayesEstimator.choose` and :meth:`BayesEstimator.choose_comparison` may solve: cells × solves,
#: the first candidates' first (a 200-drone fleet offers a few of its candidate situations, a small one all of them)
SOLVE_CELLS = 100_000
#: the particles are lost when the cone fit's log posterior beats the best of them by this much (nats) …
LOST_NATS = 3.0
#: … and then restart around it, with this many more exact moves: in a vMF cloud this many degrees wide when only
#: comparisons are remembered (half-spaces: the cloud lies inside them, each particle starts apart), at the point
#: itself when ratings are (a cloud even 0.2° wide in d = 36 lies outside most of the narrow cones it sits in)
RESEED_ANGLE = 3.0
RESEED_STEPS = 12
#: restarts and slice moves run on problems up to this dimension d (above, a restart cost a 50-drone station cycle
#: about a second; a slice move evaluates the posterior several times as often as a random-walk step)
EXACT_MAX_D = 64
#: particles (an equally weighted resample) on which :meth:`BayesEstimator.choose` scores candidate plans
CHOOSE_PARTICLES = 500
#: the fewest particles a budget leaves per scored plan before it drops plans instead
MIN_CHOOSE_PARTICLES = 100
#: the default ``choose_budget``: reduced costs (candidate plans' cells × particles) one choice may compute
CHOOSE_BUDGET = 10_000_000

#: comparisons are chosen for what they tell about the candidates' best plans up to this dimension d; above, the
#: pair nearest a coin toss (the few plans that a handful of draws make per candidate stand for the posterior's best
#: plans too thinly there: at 5×10, 20 truths, 4.8 % held-out regret at 150 comparisons against the coin toss's 4.1 %)
PREDICTIVE_MAX_D = 12
#: … and up to it, the pairs are those of this many times ``samples_per_candidate`` draws' plans: more pairs to
#: tell from (3×4, ε = 0.1, scratch: mean coincidence at 25 / 30 comparisons 0.89 / 0.946 → 0.93 / 0.950 on truths
#: 10–59, and 0.93 → 0.96 at 30 on truths 0–9, with 24 draws instead of 12; ratings keep 12: with 24 they were worse)
COMPARISON_DRAWS_FACTOR = 2

#: the change detector's recent windows (:meth:`BayesEstimator._changed`): one begun every this many comparisons …
RECENT_EVERY = 4
#: … the newest this many kept (they reach about 40 answers back)
RECENT_WINDOWS = 10

# the four outcome counts kept per particle and tolerance level
_OK_GOOD, _OK_BAD, _NO_GOOD, _NO_BAD = 0, 1, 2, 3


@dataclass
class _Window:
    """One of the change detector's recent windows (:meth:`BayesEstimator._changed`): the index of its first answer,
    log P(its answers | fresh draw k) (F,), and its sum of log(P_fresh / P_post)."""

    start: int
    loglik: Floats
    score: float = 0.0


def _fresh_predictive(loglik: Floats, p_fresh: Floats, conditioned: bool) -> float:
    """An answer's probability under fresh prior draws (F,) that gave it ``p_fresh`` (F,): their mean, or, when
    ``conditioned``, their mean weighted by ``loglik`` (F,), the log likelihood of the answers they were conditioned
    on."""
    if not conditioned:
        return float(p_fresh.mean())
    weights = np.exp(loglik - loglik.max())
    return float((weights @ p_fresh) / weights.sum())


class BayesEstimator:
    """The posterior learner (module docstring).

    Args:
        m, n: task classes × drones (both ≥ 2).
        prior: an (m, n) a-priori matrix C0, or None (uniform prior over directions).
        seed: seeds every random choice.
        particles: K (default 300 + 120·d for d = (m − 1)(n − 1) ≤ 12, else 600: in high dimension the cone fit
            carries the estimate and the particles mainly the uncertainty).
        type_one, type_two: the operator's error rates if known; None learns them on :data:`ERROR_GRID`.
        tolerance: the indifference band τ if known, or ``"learn"`` (on :data:`TOLERANCE_GRID`).
        half_life: ratings after which an old rating counts half (default max(100, 30·d)); ``inf`` never forgets.
        change_threshold: the CUSUM level that declares a change of preferences (nats); ``inf`` disables it.
        prior_angle: how far (degrees) the prior's direction is typically off the truth, or ``"learn"`` (the
            default): a scale mixture over :data:`~swarm_alloc.learning.estimators.directions.PRIOR_ANGLES`.
        prior_trust: the vMF share of the prior mixture (the rest is uniform).
        samples_per_candidate: posterior samples whose plans are candidates in :meth:`choose` (12, or 4 if d > 12).
        move_steps: Metropolis–Hastings steps per rejuvenation (3, or 2 if d > 12).
        choose_budget: reduced costs (cells × particles) one :meth:`choose` may compute (default
            :data:`CHOOSE_BUDGET`; None: no cap); deterministic.
        choose_budget_s: wall-clock seconds one :meth:`choose` may take (None: no cap, the default); machine
            dependent — a replay that must be reproducible leaves it off.
    """

    name = "bayes"
    #: comparisons are one bit each, with their own flip rate
    takes_comparisons = True

    def __init__(
        self,
        m: int,
        n: int,
        *,
        prior: ArrayLike | None = None,
        seed: int = 0,
        particles: int | None = None,
        type_one: float | None = None,
        type_two: float | None = None,
        tolerance: float | str = 0.0,
        half_life: float | None = None,
        change_threshold: float = 8.0,
        prior_angle: float | str = "learn",
        prior_trust: float = 0.8,
        samples_per_candidate: int | None = None,
        move_steps: int | None = None,
        choose_budget: float | None = CHOOSE_BUDGET,
        choose_budget_s: float | None = None,
    ) -> None:
        if m < 2 or n < 2:
            raise InvalidProblemError(f"shape: expected m, n ≥ 2, got ({m}, {n})")
        self.m, self.n = m, n
        self.d = d = reduced_dimension(m, n)
        self.seed = int(seed)
        self.options: dict[str, Any] = {
            "particles": int(particles) if particles is not None else (300 + 120 * d if d <= 12 else 600),
            "type_one": type_one,
            "type_two": type_two,
            "tolerance": tolerance,
            "half_life": float(half_life) if half_life is not None else float(max(100, 30 * d)),
            "change_threshold": float(change_threshold),
            "prior_angle": prior_angle if isinstance(prior_angle, str) else float(prior_angle),
            "prior_trust": float(prior_trust),
            "samples_per_candidate": int(samples_per_candidate)
            if samples_per_candidate is not None
            else (12 if d <= 12 else 4),
            "move_steps": int(move_steps) if move_steps is not None else (3 if d <= 12 else 2),
            "choose_budget": None if choose_budget is None else float(choose_budget),
            "choose_budget_s": None if choose_budget_s is None else float(choose_budget_s),
        }
        self._check_options()
        self._base: Floats | None = None
        mean = None
        if prior is not None:
            c0 = np.asarray(prior, dtype=np.float64)
            if c0.shape != (m, n) or not np.all(np.isfinite(c0)):
                raise InvalidProblemError(f"prior: expected a finite ({m}, {n}) matrix, got shape {c0.shape}")
            self._base = c0
            r0 = reduced_vector(c0)
            mean = r0 if np.linalg.norm(r0) > 0 else None
        self._setup_grids()
        angle = self.options["prior_angle"]
        self._prior = DirectionPrior(d, mean, PRIOR_ANGLES if angle == "learn" else angle, self.options["prior_trust"])
        self._guide_kappa = vmf_concentration(d, GUIDED_ANGLE)
        self._guide_log_norm = vmf_log_normalizer(d, self._guide_kappa)
        self._reseed_kappa = vmf_concentration(d, RESEED_ANGLE)
        self._rng = np.random.default_rng(self.seed)
        k = self.options["particles"]
        self._particles: Floats = self._prior.sample(self._rng, k)
        self._packed: tuple[Floats, dict[str, Any]] | None = None  # the particles and their pack_array
        self._counts: Floats = np.zeros((k, self._taus.size, 4))
        self._logml_ref: Floats = np.zeros(k)
        self._fresh: Floats = self._prior.sample(self._rng, 400)
        #: log P(the answers since the window start | fresh draw k): the fresh draws conditioned on the window
        self._fresh_loglik: Floats = np.zeros(self._fresh.shape[0])
        #: the change detector's recent windows (:meth:`_changed`)
        self._recent: list[_Window] = []
        self._step = 0.5
        # remembered ratings: plans, ratings, and the rating index t at which each arrived
        self._plans: list[Ints] = []
        self._good: list[bool] = []
        self._times: list[int] = []
        self._stack: CertificateStack | None = None
        self._certificates: dict[bytes, PlanCertificate] = {}
        self._guide_cache: tuple[tuple[int, ...], Floats | None] | None = None
        # remembered comparisons: x̃_preferred − x̃_other (d,) and the answer index t at which each arrived
        self._diffs: list[Floats] = []
        self._diff_times: list[int] = []
        self._cmp_counts: Floats = np.zeros((k, 2))  # per particle: forgetting-weighted (agree, disagree)

        self.observations = 0
        self._cusum = 0.0
        self._window_start = 0
        self.changes: list[int] = []
        self.moves = 0
        #: rejuvenations that restarted the particles from the cone fit
        self.reseeds = 0
        #: what the last :meth:`choose` evaluated (None before the first)
        self.last_choice: ChoiceReport | None = None

    # -- set-up --------------------------------------------------------------------------------------------------

    def _check_options(self) -> None:
        o = self.options
        if o["particles"] < 10:
            raise InvalidProblemError(f"particles: expected at least 10, got {o['particles']}")
        for key in ("type_one", "type_two"):
            v = o[key]
            if v is not None and not 0.0 < float(v) < 0.5:
                raise InvalidProblemError(f"{key}: expected an error rate in (0, 0.5) or None, got {v!r}")
        tol = o["tolerance"]
        if tol != "learn" and not (isinstance(tol, int | float) and float(tol) >= 0.0):
            raise InvalidProblemError(f"tolerance: expected a number ≥ 0 or 'learn', got {tol!r}")
        if not o["half_life"] > 0:
            raise InvalidProblemError(f"half_life: expected a positive number of ratings, got {o['half_life']!r}")
        angle = o["prior_angle"]
        if angle != "learn" and not (isinstance(angle, float) and 0.0 < angle < 90.0):
            raise InvalidProblemError(f"prior_angle: expected degrees in (0, 90) or 'learn', got {angle!r}")
        if not 0.0 < o["prior_trust"] < 1.0:
            raise InvalidProblemError(f"prior_trust: expected a share in (0, 1), got {o['prior_trust']!r}")
        if o["samples_per_candidate"] < 0 or o["move_steps"] < 1:
            raise InvalidProblemError("samples_per_candidate ≥ 0 and move_steps ≥ 1 expected")
        for key in ("choose_budget", "choose_budget_s"):
            v = o[key]
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InvalidProblemError(f"{key}: expected a positive number or None, got {v!r}")

    def _setup_grids(self) -> None:
        o = self.options
        e1 = np.array([o["type_one"]] if o["type_one"] is not None else ERROR_GRID, dtype=np.float64)
        e2 = np.array([o["type_two"]] if o["type_two"] is not None else ERROR_GRID, dtype=np.float64)
        g1, g2 = np.meshgrid(e1, e2, indexing="ij")
        self._e1: Floats = g1.ravel()
        self._e2: Floats = g2.ravel()
        log_prior = ERROR_PRIOR_POWER * (np.log1p(-self._e1) + np.log1p(-self._e2))
        # log P(outcome | ε) per grid point h, outcomes in the order of the counts: (4, H)
        self._logp_outcome: Floats = np.log(np.stack([1.0 - self._e2, self._e2, self._e1, 1.0 - self._e1]))
        tol = o["tolerance"]
        self._taus: Floats = np.array(TOLERANCE_GRID if tol == "learn" else [float(tol)], dtype=np.float64)
        self._log_hyper_prior: Floats = (log_prior - logsumexp(log_prior, axis=0))[None, :] - math.log(self._taus.size)
        self._lambda = 0.5 ** (1.0 / o["half_life"]) if math.isfinite(o["half_life"]) else 1.0
        # the comparisons' flip rate, on its own grid (a comparison is not a rating)
        flip = np.array(ERROR_GRID, dtype=np.float64)
        flip_prior = ERROR_PRIOR_POWER * np.log1p(-flip)
        self._cmp_logp: Floats = np.log(np.stack([1.0 - flip, flip]))  # (2, G): agree, disagree
        self._cmp_log_prior: Floats = flip_prior - logsumexp(flip_prior, axis=0)
        self._flips: Floats = flip

    # -- the posterior -------------------------------------------------------------------------------------------

    def _log_joint(self, counts: Floats) -> Floats:
        """log P(ratings, τ_l, ε_h | c_k) up to a constant, (K, L, H) from counts (K, L, 4)."""
        out: Floats = counts @ self._logp_outcome + self._log_hyper_prior
        return out

    def _log_ml(self, counts: Floats) -> Floats:
        """log marginal likelihood of the ratings per particle, (K,)."""
        joint = self._log_joint(counts)
        out: Floats = logsumexp(joint.reshape(joint.shape[0], -1), axis=1)
        return out

    def _cmp_log_ml(self, cmp: Floats) -> Floats:
        """log marginal likelihood of the comparisons per particle (flip rate marginalized), (K,) from (K, 2)."""
        out: Floats = logsumexp(cmp @ self._cmp_logp + self._cmp_log_prior, axis=1)
        return out

    def _log_ml_all(self, counts: Floats, cmp: Floats) -> Floats:
        """log marginal likelihood of every remembered answer (ratings and comparisons) per particle, (K,)."""
        return self._log_ml(counts) + self._cmp_log_ml(cmp)

    def _comparisons(self) -> HalfSpaces | None:
        """The remembered comparisons as a :class:`HalfSpaces` family (forgetting-weighted), None without any."""
        if not self._diffs:
            return None
        ages = self.observations - 1 - np.array(self._diff_times, dtype=np.float64)
        return HalfSpaces(np.array(self._diffs), self._lambda**ages, self._cmp_logp, self._cmp_log_prior)

    def _weights(self) -> Floats:
        """Normalized importance weights of the particles, (K,)."""
        logw = self._log_ml_all(self._counts, self._cmp_counts) - self._logml_ref
        w = np.exp(logw - logw.max())
        out: Floats = w / w.sum()
        return out

    def _hyper_posterior(self) -> Floats:
        """P(τ_l, ε_h | ratings), (L, H)."""
        joint = self._log_joint(self._counts)
        logw = np.log(self._weights() + 1e-300) - self._log_ml(self._counts)
        total = logsumexp(joint + logw[:, None, None], axis=0)
        p = np.exp(total - total.max())
        out: Floats = p / p.sum()
        return out

    def error_rates(self) -> tuple[float, float]:
        """Posterior means of (ε_I, ε_II)."""
        h = self._hyper_posterior().sum(axis=0)
        return float(h @ self._e1), float(h @ self._e2)

    def comparison_flip_rate(self) -> float:
        """Posterior mean of the comparisons' flip rate."""
        log_ml = self._cmp_log_ml(self._cmp_counts)[:, None]
        joint = np.exp(self._cmp_counts @ self._cmp_logp + self._cmp_log_prior - log_ml)  # (K, G): P(rate | c_k)
        p = self._weights() @ joint
        return float(p @ self._flips / p.sum())

    def tolerance(self) -> float:
        """Posterior mean of τ."""
        return float(self._hyper_posterior().sum(axis=1) @ self._taus)

    def posterior_mean(self) -> Floats:
        """The normalized posterior mean of the particles (unit length)."""
        mean = self._weights() @ self._particles
        norm = float(np.linalg.norm(mean))
        if norm == 0.0:
            out: Floats = self._particles[int(np.argmax(self._weights()))]
            return out
        return mean / norm

    def direction(self) -> Floats:
        """The point estimate (unit length): the posterior mean — the Bayes decision for a linear value, its plan
        maximizes the posterior's expected worth — unless the particles are lost or the prior explains more.

        Lost: the cone fit (:meth:`_guide`) or the prior's direction is more probable than every particle by more
        than the gap between a posterior's mode and its typical draws (:meth:`_typical_gap`: in high dimension the
        draws lie well below the mode, so a small gap is no sign of it); the prior explains more: its log posterior
        beats the mean's. Then the candidate of highest posterior density plans, so the estimate that plans explains
        the history at least as well as the prior does.
        """
        candidates = self._point_candidates()
        if len(candidates) == 1:
            return candidates[0]
        scores = self.log_posterior(np.stack(candidates))
        best_particle = float((self._log_ml_all(self._counts, self._cmp_counts)
                               + self._prior.log_density(self._particles)).max())
        lost = float(scores[1:].max()) > best_particle + self._typical_gap()
        prior_better = self._prior.mean is not None and float(scores[-1]) > float(scores[0])
        if not lost and not prior_better:
            return candidates[0]
        return candidates[int(np.argmax(scores))]

    def _typical_gap(self) -> float:
        """How far (nats) below its mode a posterior's typical draws lie, about: d/2 plus 3 of its standard
        deviations √(d/2) (a Gaussian's log density at its draws)."""
        return self.d / 2 + 3.0 * math.sqrt(self.d / 2)

    def _point_candidates(self) -> list[Floats]:
        """The posterior mean, then the cone fit and the prior's direction when there are (and answers)."""
        mean = self.posterior_mean()
        if self.observations == 0 or (self._history_stack() is None and not self._diffs):
            return [mean]
        out = [mean]
        guide = self._guide()
        if guide is not None:
            out.append(guide)
        if self._prior.mean is not None:
            out.append(self._prior.mean)
        return out

    def log_posterior(self, directions: ArrayLike) -> Floats:
        """log P(remembered answers | c) + log π(c), up to one constant, for unit directions (K, d) → (K,)."""
        c = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        out: Floats = self._log_ml_all(self._history_counts(c), self._history_cmp(c)) + self._prior.log_density(c)
        return out

    def sample_matrices(self, count: int) -> Floats:
        """``count`` draws of C from the posterior, (count, m, n): particles drawn by weight (from the estimator's own
        rng), each as a matrix like :meth:`matrix` (the prior's first row, column and units)."""
        if count < 0:
            raise InvalidProblemError(f"count: expected a non-negative number of samples, got {count!r}")
        w = self._weights()
        picks = self._rng.choice(w.size, size=int(count), p=w)
        out = np.zeros((int(count), self.m, self.n))
        for k, i in enumerate(picks):
            out[k] = matrix_from_reduced(self._particles[i], self.m, self.n, self._base)
        return out

    def matrix(self) -> Floats:
        """A representative of :meth:`direction` (the prior's first row, column and units when there is one)."""
        return matrix_from_reduced(self.direction(), self.m, self.n, self._base)

    def effective_sample_size(self) -> float:
        """1 / Σ w_k², in particles."""
        w = self._weights()
        return float(1.0 / (w @ w))

    # -- observing -----------------------------------------------------------------------------------------------

    def _acceptable(self, stack: CertificateStack, directions: Floats) -> Floats:
        """(L, S, K) bool as float: plan s acceptable for direction k at tolerance τ_l."""
        return stack.optimal_levels(directions, self._taus).astype(np.float64)

    def _history_stack(self) -> CertificateStack | None:
        if self._stack is None and self._plans:
            # certificates outlive the stack (rebuilt after every rating): keep those of the remembered plans
            known = self._certificates
            self._certificates = {}
            for x in self._plans:
                key = x.tobytes()
                self._certificates[key] = known.get(key) or PlanCertificate.of(x)
            self._stack = CertificateStack([self._certificates[x.tobytes()] for x in self._plans])
        return self._stack

    def _history_counts(self, directions: Floats) -> Floats:
        """The outcome counts (K, L, 4) of the remembered ratings for the given directions."""
        counts = np.zeros((directions.shape[0], self._taus.size, 4))
        stack = self._history_stack()
        if stack is None:
            return counts
        ages = self.observations - 1 - np.array(self._times, dtype=np.float64)
        weight = self._lambda**ages
        good = np.array(self._good, dtype=np.float64)
        ok = self._acceptable(stack, directions)  # (L, S, K)
        counts[:, :, _OK_GOOD] = np.einsum("lsk,s->kl", ok, weight * good)
        counts[:, :, _OK_BAD] = np.einsum("lsk,s->kl", ok, weight * (1.0 - good))
        counts[:, :, _NO_GOOD] = float(weight @ good) - counts[:, :, _OK_GOOD]
        counts[:, :, _NO_BAD] = float(weight @ (1.0 - good)) - counts[:, :, _OK_BAD]
        return counts

    def _history_cmp(self, directions: Floats) -> Floats:
        """The comparisons' (agree, disagree) counts (K, 2) for the given directions, forgetting-weighted."""
        out = np.zeros((directions.shape[0], 2))
        comparisons = self._comparisons()
        if comparisons is None:
            return out
        out[:, 0] = comparisons.agree(directions, NUMERIC_SLACK)
        out[:, 1] = float(comparisons.weights.sum()) - out[:, 0]
        return out

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None:
        """Condition on one rating (module docstring), then detect a change and rejuvenate if needed."""
        check_situation(self.m, self.n, supply, demand)
        x = check_plan(self.m, self.n, plan)
        good = bool(good)
        certificate = PlanCertificate.of(x)
        self._certificates[x.tobytes()] = certificate
        stack = CertificateStack([certificate])
        ok = self._acceptable(stack, self._particles)[:, 0, :].T  # (K, L)
        fresh_ok = self._acceptable(stack, self._fresh)[:, 0, :].T
        # forgetting: every count fades by λ per answer
        self._counts *= self._lambda
        self._cmp_counts *= self._lambda
        w = self._weights()
        logml_before = self._log_ml(self._counts)
        hyper = self._hyper_posterior()
        self._counts[:, :, _OK_GOOD if good else _OK_BAD] += ok
        self._counts[:, :, _NO_GOOD if good else _NO_BAD] += 1.0 - ok
        # predictive probability of this rating under the posterior, and under each fresh prior draw
        p_post = float(w @ np.exp(self._log_ml(self._counts) - logml_before))
        e1, e2 = float(hyper.sum(axis=0) @ self._e1), float(hyper.sum(axis=0) @ self._e2)
        p_good_fresh = (ok_fresh := fresh_ok @ hyper.sum(axis=1)) * (1.0 - e2) + (1.0 - ok_fresh) * e1
        self._plans.append(x)
        self._good.append(good)
        self._times.append(self.observations)
        self._stack = None
        self.observations += 1
        if self._changed(p_good_fresh if good else 1.0 - p_good_fresh, p_post, conditioned=False):
            self._restart(self._window_start)
            return
        self._forget_faded()
        p_ok = float(w @ (ok @ hyper.sum(axis=1)))
        if self.effective_sample_size() < 0.5 * self._particles.shape[0] or (good and p_ok < SURPRISE):
            self._rejuvenate(self.options["move_steps"])

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike, other: ArrayLike) -> None:
        """For one situation the operator prefers plan ``preferred`` to ``other`` (both (m, n), feasible for it).

        One bit on sign(c̃·(x̃_preferred − x̃_other)) (DESIGN §5), flipped at a rate learned on :data:`ERROR_GRID`
        (its own, not the ratings'). It fades like a rating, is re-tested in every rejuvenation, and feeds the change
        detector like a rating.
        """
        a, b = check_situation(self.m, self.n, supply, demand)
        x = feasible_plan(self.m, self.n, "preferred", preferred, a, b)
        y = feasible_plan(self.m, self.n, "other", other, a, b)
        if self._add_comparison(x, y) and self.effective_sample_size() < 0.5 * self._particles.shape[0]:
            self._rejuvenate(self.options["move_steps"])

    def _add_comparison(self, x: Ints, y: Ints) -> bool:
        """Take "x beats y" (module docstring); False if it declared a change (the posterior was rebuilt)."""
        diff = plan_gap(x, y)
        self._counts *= self._lambda
        self._cmp_counts *= self._lambda
        w = self._weights()
        flip = self.comparison_flip_rate()
        before = self._cmp_log_ml(self._cmp_counts)
        agree = (self._particles @ diff >= -NUMERIC_SLACK).astype(np.float64)
        self._cmp_counts[:, 0] += agree
        self._cmp_counts[:, 1] += 1.0 - agree
        p_post = float(w @ np.exp(self._cmp_log_ml(self._cmp_counts) - before))
        fresh_agree = (self._fresh @ diff >= -NUMERIC_SLACK).astype(np.float64)
        self._diffs.append(diff)
        self._diff_times.append(self.observations)
        self.observations += 1
        if self._changed(fresh_agree * (1.0 - flip) + (1.0 - fresh_agree) * flip, p_post, conditioned=True):
            self._restart(self._window_start)
            return False
        self._forget_faded()
        return True

    def _changed(self, p_fresh: Floats, p_post: float, conditioned: bool) -> bool:
        """The change detector's step for one answer: ``p_fresh`` (fresh draws,) the answer's probability under
        each fresh prior draw, ``p_post`` under the posterior; True when the CUSUM of log(P_fresh / P_post) passed
        ``change_threshold``. P_fresh is the fresh draws' mean for a rating, and for a comparison (``conditioned``)
        their predictive conditioned on the answers since the window start (the CUSUM's last zero), as a fresh
        start would have learned them: a fresh prior predicts nearly every pair at a coin toss, too weakly to
        stand out against a posterior's confident mistakes (3×4, ε = 0.1, comparisons alone, C* replaced at
        answer 60, truths 0–29: coincidence 40 answers later 0.73 unconditioned, 0.87 conditioned; ratings
        0.82 / 0.80).

        A window that began long before a change has conditioned its fresh start on the old preferences, and then
        predicts like the posterior: the recent windows — one begun at a comparison every :data:`RECENT_EVERY`
        answers, the newest :data:`RECENT_WINDOWS` kept — sum the same log ratio with fresh starts conditioned on
        their own answers only (a window-limited likelihood-ratio test). A change is declared by whichever window
        passes the threshold; the restart keeps the answers since its start (:attr:`_window_start`)."""
        log_p = np.log(np.maximum(p_fresh, 1e-300))
        if conditioned and self.observations % RECENT_EVERY == 0:
            self._recent = [*self._recent, _Window(self.observations - 1, np.zeros_like(log_p))][-RECENT_WINDOWS:]
        for window in self._recent:
            fresh = _fresh_predictive(window.loglik, p_fresh, conditioned)
            window.score += math.log(max(fresh, 1e-300) / max(p_post, 1e-300))
            window.loglik = window.loglik + log_p
        fresh = _fresh_predictive(self._fresh_loglik, p_fresh, conditioned)
        self._fresh_loglik += log_p
        self._cusum = cusum_step(self._cusum, fresh, p_post)
        if self._cusum == 0.0:
            self._window_start = self.observations
            self._fresh_loglik[:] = 0.0
        threshold = self.options["change_threshold"]
        fired = [w for w in self._recent if w.score > threshold and w.score > self._cusum]
        if fired:
            self._window_start = max(fired, key=lambda w: w.score).start
            return True
        return bool(self._cusum > threshold)

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike, corrected: ArrayLike) -> None:
        """The operator rejected ``shown`` and gave ``corrected``, their own plan (both (m, n), feasible).

        Two answers: ``corrected`` is acceptable for them — a good rating of it, its whole normal cone — and it
        beats ``shown`` (a comparison, when the plans differ).
        """
        a, b = check_situation(self.m, self.n, supply, demand)
        x = feasible_plan(self.m, self.n, "shown", shown, a, b)
        y = feasible_plan(self.m, self.n, "corrected", corrected, a, b)
        if not np.array_equal(x, y):
            self._add_comparison(y, x)
        self.observe(a, b, y, True)

    def choose_comparison(self, candidates: Sequence[Situation]) -> tuple[int, Ints, Ints]:
        """The candidate situation and two feasible plans for it whose comparison is expected to teach most: the
        pair, among the DTP plans of the posterior mean and of posterior samples, whose answer (at the learned flip
        rate) tells most about the best plans of all the candidates, on an equally weighted resample of the particles
        (:func:`~swarm_alloc.learning.estimators.comparisons.most_telling_pair`) — above :data:`PREDICTIVE_MAX_D`, the
        pair nearest a coin toss. The plans solved are bounded: at most :data:`SOLVE_CELLS` cells × solves, the first
        candidates' first (deterministic)."""
        checked = check_candidates(self.m, self.n, candidates)
        wide = COMPARISON_DRAWS_FACTOR if self.d <= PREDICTIVE_MAX_D else 1
        directions = self._sample_directions(max(4, wide * self.options["samples_per_candidate"]))
        checked = checked[: self._solvable(len(directions))]
        values = [matrix_from_reduced(c, self.m, self.n, self._base) for c in directions]
        w = self._weights()
        size = min(CHOOSE_PARTICLES, w.size)
        index = np.minimum(np.searchsorted(np.cumsum(w), (self._rng.uniform() + np.arange(size)) / size), w.size - 1)
        sample = self._particles[index]
        plans = distinct_plans(values, checked)
        best = most_telling_pair(sample, plans, self.comparison_flip_rate(), predictive=self.d <= PREDICTIVE_MAX_D)
        if best is None:
            # every sample makes the same plan in every candidate: nothing to split (the answer is a tie)
            a, b = checked[0]
            x = dtp_plan(values[0], a, b)
            return 0, x, x
        return best

    def _guide(self) -> Floats | None:
        """The centre of the guided proposals: a direction inside (nearly) all cones of the recent good plans.

        The soft-margin LP of :mod:`~swarm_alloc.learning.estimators.cone_fit` over the last :data:`GUIDE_PLANS` good
        plans and (when d > :data:`GUIDE_COMPARISONS_ABOVE`) the half-spaces of the last :data:`GUIDE_COMPARISONS`
        comparisons — with a prior, the prior
        direction's projection onto them; without, scaled along eq. (14)'s direction of the plans plus the
        comparisons' unit normals — ; that reference direction itself if the LP fails; None without any good plan
        or comparison.
        """
        good_times = [t for t, good in zip(self._times, self._good, strict=True) if good][-GUIDE_PLANS:]
        diff_times = self._diff_times[-GUIDE_COMPARISONS:] if self.d > GUIDE_COMPARISONS_ABOVE else []
        key = (
            len(good_times), good_times[0] if good_times else -1, good_times[-1] if good_times else -1,
            len(diff_times), diff_times[0] if diff_times else -1, diff_times[-1] if diff_times else -1,
        )
        if self._guide_cache is not None and self._guide_cache[0] == key:
            return self._guide_cache[1]
        goods = [x for x, good in zip(self._plans, self._good, strict=True) if good][-GUIDE_PLANS:]
        recent = self._diffs[-GUIDE_COMPARISONS:] if self.d > GUIDE_COMPARISONS_ABOVE else []
        diffs = [g / norm for g in recent if (norm := float(np.linalg.norm(g))) > 0.0]
        guide: Floats | None = None
        if goods or diffs:
            total = np.zeros(self.d)
            if goods:
                total += np.sum([plan_normals(x).sum(axis=0) for x in goods], axis=0)
            if diffs:
                total += np.sum(diffs, axis=0)
            norm = float(np.linalg.norm(total))
            if norm > 0.0:
                reference = total / norm
                cuts = np.array(diffs) if diffs else None
                if self._prior.mean is not None:
                    fitted = fit_cones(goods, reference, self._prior.mean, cuts, (self.m, self.n))
                else:
                    fitted = fit_centre(goods, reference, cuts, (self.m, self.n), (self.seed, *key))
                guide = reference if fitted is None else fitted
        self._guide_cache = (key, guide)
        return guide

    def _forget_faded(self) -> None:
        """Drop remembered ratings whose weight has faded below 10⁻³ (their counts are negligible)."""
        if self._lambda >= 1.0 or not (self._times or self._diff_times):
            return
        oldest = self.observations - 1 - math.log(1e-3) / math.log(self._lambda)
        keep_cmp = [i for i, t in enumerate(self._diff_times) if t >= oldest]
        if len(keep_cmp) < len(self._diff_times):
            self._diffs = [self._diffs[i] for i in keep_cmp]
            self._diff_times = [self._diff_times[i] for i in keep_cmp]
        keep = [i for i, t in enumerate(self._times) if t >= oldest]
        if len(keep) < len(self._times):
            self._plans = [self._plans[i] for i in keep]
            self._good = [self._good[i] for i in keep]
            self._times = [self._times[i] for i in keep]
            self._stack = None

    def _restart(self, since: int) -> None:
        """A change of preferences: forget the ratings before ``since``, rebuild the posterior from the prior."""
        self.changes.append(self.observations)
        keep = [i for i, t in enumerate(self._times) if t >= since]
        self._plans = [self._plans[i] for i in keep]
        self._good = [self._good[i] for i in keep]
        self._times = [self._times[i] for i in keep]
        self._stack = None
        k = self._particles.shape[0]
        keep_cmp = [i for i, t in enumerate(self._diff_times) if t >= since]
        self._diffs = [self._diffs[i] for i in keep_cmp]
        self._diff_times = [self._diff_times[i] for i in keep_cmp]
        self._particles = self._prior.sample(self._rng, k)
        self._counts = self._history_counts(self._particles)
        self._cmp_counts = self._history_cmp(self._particles)
        # particles drawn from the prior: the importance weight is the marginal likelihood itself
        self._logml_ref = np.zeros(k)
        self._cusum = 0.0
        self._window_start = self.observations
        self._fresh_loglik[:] = 0.0
        self._recent = []
        self._rejuvenate(2 * self.options["move_steps"])

    def _rejuvenate(self, steps: int) -> None:
        """Systematic resampling, then Metropolis–Hastings moves targeting the current posterior."""
        k = self._particles.shape[0]
        w = self._weights()
        positions = (self._rng.uniform() + np.arange(k)) / k
        index = np.minimum(np.searchsorted(np.cumsum(w), positions), k - 1)
        particles = self._particles[index]
        counts = self._counts[index]
        cmp = self._cmp_counts[index]
        logml = self._log_ml_all(counts, cmp)
        logp = self._prior.log_density(particles)
        guide = self._guide()
        noise = self._walk_noise(particles)
        comparisons = self._comparisons()
        # particles that lost the small set the answers leave (a random walk or a great circle from far outside rarely
        # meets it) start again at the cone fit inside it, and the exact moves spread them
        moves = steps
        if (comparisons is not None and guide is not None and self.d <= EXACT_MAX_D
                and float(self.log_posterior(guide[None, :])[0]) > float((logml + logp).max()) + LOST_NATS):
            particles = (np.repeat(guide[None, :], k, axis=0) if self._plans
                         else vmf_sample(self._rng, guide, self._reseed_kappa, k))
            counts, cmp, logml, logp = self._scored(particles)
            moves += RESEED_STEPS
            self.reseeds += 1
        # the moves alternate: an exact one along a great circle — a slice move for the whole posterior when ratings
        # are remembered, a Gibbs step for the comparisons alone otherwise — and the random-walk/prior/guided one (a
        # restart's extra moves are all exact)
        slices = bool(self._plans) and self.d <= EXACT_MAX_D
        for step in range(moves):
            if (slices or comparisons is not None) and (step % 2 == 0 or step >= steps):
                if slices:
                    particles, _ = slice_move(self._rng, particles, self.log_posterior, logml + logp)
                    counts, cmp, logml, logp = self._scored(particles)
                    continue
                assert comparisons is not None
                # exact along a great circle for the comparisons; the prior by Metropolis–Hastings
                proposal = circle_move(self._rng, particles, comparisons)
                p_logp = self._prior.log_density(proposal)
                accept = np.log(self._rng.uniform(size=k)) < p_logp - logp
                particles[accept] = proposal[accept]
                cmp[accept] = self._history_cmp(proposal[accept])
                logp[accept] = p_logp[accept]
                logml = self._log_ml_all(counts, cmp)
                continue
            proposal = particles + self._step * noise()
            proposal /= np.linalg.norm(proposal, axis=1, keepdims=True)
            # independent proposals — from the prior, or guided by eq. (14)'s direction of the good plans — let
            # particles leave a wrong mode and find narrow cones; each kernel keeps the posterior invariant
            u = self._rng.uniform(size=k)
            independent: NDArray[np.bool_] = np.asarray(u < INDEPENDENT_SHARE)
            guided: NDArray[np.bool_] = np.asarray((u >= INDEPENDENT_SHARE) & (u < INDEPENDENT_SHARE + GUIDED_SHARE))
            if guide is None:
                guided[:] = False
            proposal[independent] = self._prior.sample(self._rng, int(independent.sum()))
            if guide is not None and guided.any():
                proposal[guided] = vmf_sample(self._rng, guide, self._guide_kappa, int(guided.sum()))
            p_counts = self._history_counts(proposal)
            p_cmp = self._history_cmp(proposal)
            p_logml = self._log_ml_all(p_counts, p_cmp)
            p_logp = self._prior.log_density(proposal)
            # random walk: α = π(c')/π(c); prior proposal: α = L(c')/L(c); guided: α = π(c') q(c) / (π(c) q(c'))
            log_alpha = (p_logml + p_logp) - (logml + logp)
            log_alpha[independent] = (p_logml - logml)[independent]
            if guide is not None and guided.any():
                q_new = self._guide_log_norm + self._guide_kappa * (proposal[guided] @ guide)
                q_old = self._guide_log_norm + self._guide_kappa * (particles[guided] @ guide)
                log_alpha[guided] += q_old - q_new
            accept = np.log(self._rng.uniform(size=k)) < log_alpha
            particles[accept] = proposal[accept]
            counts[accept] = p_counts[accept]
            cmp[accept] = p_cmp[accept]
            logml[accept] = p_logml[accept]
            logp[accept] = p_logp[accept]
            walk = ~(independent | guided)
            rate = float(accept[walk].mean()) if walk.any() else 0.25
            # keep the acceptance near a quarter
            self._step *= 1.25 if rate > 0.35 else 0.75 if rate < 0.15 else 1.0
            self._step = float(np.clip(self._step, 0.02, 3.0))
        self._particles = particles
        self._counts = counts
        self._cmp_counts = cmp
        self._logml_ref = logml
        self.moves += 1

    def _scored(self, particles: Floats) -> tuple[Floats, Floats, Floats, Floats]:
        """For directions (K, d): the ratings' outcome counts (K, L, 4), the comparisons' (K, 2), the log marginal
        likelihood of all answers (K,) and the prior's log density (K,)."""
        counts = self._history_counts(particles)
        cmp = self._history_cmp(particles)
        return counts, cmp, self._log_ml_all(counts, cmp), self._prior.log_density(particles)

    def _walk_noise(self, particles: Floats) -> Callable[[], Floats]:
        """Draws (K, d) of N(0, Σ + 10⁻⁶ I), Σ the particles' (K, d) covariance: the random walk's steps. Above
        d = K − 1 (a 200-drone fleet: d ≈ 2000, K = 600) Σ has rank < K and is drawn from its factor, without the
        d × d matrix and its Cholesky factor (seconds there)."""
        k = particles.shape[0]
        centred = particles - particles.mean(axis=0)
        if self.d >= k:
            factor = centred / math.sqrt(max(1, k - 1))
            return lambda: self._rng.normal(size=(k, k)) @ factor + 1e-3 * self._rng.normal(size=(k, self.d))
        chol = np.linalg.cholesky(centred.T @ centred / max(1, k - 1) + 1e-6 * np.eye(self.d))
        return lambda: self._rng.normal(size=(k, self.d)) @ chol.T

    # -- experiment mode -----------------------------------------------------------------------------------------

    def _sample_directions(self, count: int) -> Floats:
        """The posterior mean and ``count`` distinct posterior samples, (≤ count + 1, d)."""
        w = self._weights()
        picks = self._rng.choice(w.size, size=count, p=w) if count else np.zeros(0, dtype=np.int64)
        guide = self._guide()
        extra = [] if guide is None else [guide]
        rows = [self.posterior_mean(), *extra, *self._particles[np.unique(picks)]]
        return np.array(rows)

    def _solvable(self, directions: int) -> int:
        """How many candidate situations a choice may solve plans for, ``directions`` plans each (:data:`SOLVE_CELLS`;
        at least one)."""
        return max(1, SOLVE_CELLS // (self.m * self.n * directions))

    def choose(self, candidates: Sequence[Situation]) -> tuple[int, Ints]:
        """The candidate situation and plan whose rating is expected to be most informative, within the budgets
        (module docstring); :attr:`last_choice` reports the work done."""
        started = time.perf_counter()
        checked = check_candidates(self.m, self.n, candidates)
        directions = self._sample_directions(self.options["samples_per_candidate"])
        values = np.array([matrix_from_reduced(c, self.m, self.n, self._base) for c in directions])
        solvable = self._solvable(len(values))
        budget_s = self.options["choose_budget_s"]
        plans: list[Ints] = []
        owner: list[int] = []
        timed_out = False
        for k, (a, b) in enumerate(checked):
            if budget_s is not None and plans and time.perf_counter() - started > 0.5 * budget_s:
                timed_out = True  # half the time is for scoring: the candidates left are not offered
                break
            if k >= solvable:
                break
            seen: set[bytes] = set()
            for x in dtp_plans(values, a, b):
                key = x.tobytes()
                if key not in seen:
                    seen.add(key)
                    plans.append(x)
                    owner.append(k)
        hyper = self._hyper_posterior()
        tau_weight = hyper.sum(axis=1)
        w = self._weights()
        # the budget: fewer particles first, then fewer plans (the first candidates' first)
        cells = self.m * self.n
        size = min(CHOOSE_PARTICLES, w.size)
        count = len(plans)
        budget = self.options["choose_budget"]
        if budget is not None and cells * count * size > budget:
            size = max(min(MIN_CHOOSE_PARTICLES, size), int(budget // (cells * count)))
            count = max(1, min(count, int(budget // (cells * size))))
        # P(acceptable) per candidate plan, on an equally weighted resample of ``size`` particles
        index = np.minimum(np.searchsorted(np.cumsum(w), (self._rng.uniform() + np.arange(size)) / size), w.size - 1)
        sample = self._particles[index]
        p_ok = np.full(len(plans), -1.0)
        block = count if budget_s is None else max(1, min(count, 16))
        done = 0
        while done < count:
            if budget_s is not None and done and time.perf_counter() - started > budget_s:
                timed_out = True
                break
            stop = min(count, done + block)
            ok = self._acceptable(CertificateStack(plans[done:stop]), sample)  # (L, S, size)
            p_ok[done:stop] = np.einsum("lsk,l->s", ok, tau_weight) / size
            done = stop
        scored = p_ok[:done]
        e1, e2 = float(hyper.sum(axis=0) @ self._e1), float(hyper.sum(axis=0) @ self._e2)
        p_good = scored * (1.0 - e2) + (1.0 - scored) * e1
        # mutual information of the rating and c: H(q) − E_c H(q | c)
        gain = entropy_bits(p_good) - (scored * entropy_bits(e2) + (1.0 - scored) * entropy_bits(e1))
        best = int(np.argmax(gain))
        self.last_choice = ChoiceReport(
            candidates=len(checked), candidates_planned=owner[-1] + 1, plans=len(plans), plans_evaluated=done,
            particles=size, evaluated=done * size, cells=done * size * cells,
            budget_hit=timed_out or done < len(plans) or size < min(CHOOSE_PARTICLES, w.size)
            or owner[-1] + 1 < len(checked),
            wall_s=time.perf_counter() - started, chosen=owner[best],
        )
        return owner[best], plans[best]

    # -- persistence ---------------------------------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """JSON-serializable state; :meth:`from_state` restores it exactly (the same future outputs).

        Version 3 adds the comparisons (corrections are a good rating and a comparison). Version 2: the particle
        arrays are packed (:func:`~swarm_alloc.learning.estimators.base.pack_array`: a swarm's state holds millions
        of floats), and the fresh prior draws are left out (the seed redraws them).
        """
        return {
            "name": self.name,
            "version": 3,
            "m": self.m,
            "n": self.n,
            "seed": self.seed,
            "options": dict(self.options),
            "base": None if self._base is None else self._base.tolist(),
            "particles": self._packed_particles(),
            "counts": pack_array(self._counts),
            "logml_ref": pack_array(self._logml_ref),
            "step": self._step,
            "plans": [x.tolist() for x in self._plans],
            "good": list(self._good),
            "times": list(self._times),
            "diffs": [d.tolist() for d in self._diffs],
            "diff_times": list(self._diff_times),
            "cmp_counts": pack_array(self._cmp_counts),

            "observations": self.observations,
            "cusum": self._cusum,
            "window_start": self._window_start,
            "fresh_loglik": pack_array(self._fresh_loglik),
            "recent": [[w.start, pack_array(w.loglik), w.score] for w in self._recent],
            "changes": list(self.changes),
            "moves": self.moves,
            "reseeds": self.reseeds,
            "rng": rng_state(self._rng),
        }

    def _packed_particles(self) -> dict[str, Any]:
        """``pack_array`` of the particles, packed again only when the array was replaced (moves and restarts replace
        it, nothing writes into it): a 200-drone state packs 9.6 MB of them at every answer."""
        if self._packed is None or self._packed[0] is not self._particles:
            self._packed = (self._particles, pack_array(self._particles))
        return dict(self._packed[1])

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> BayesEstimator:
        """The estimator :meth:`state` described (version 1, 2 or 3)."""
        options = dict(state["options"])
        # the constructor draws the particles and then the fresh prior draws from the seed, as it did first
        est = cls(int(state["m"]), int(state["n"]), prior=state["base"], seed=int(state["seed"]), **options)
        est._particles = unpack_array(state["particles"])
        est._counts = unpack_array(state["counts"]).reshape(est._particles.shape[0], -1, 4)
        est._logml_ref = unpack_array(state["logml_ref"])
        if "fresh" in state:
            est._fresh = unpack_array(state["fresh"])
        est._step = float(state["step"])
        est._plans = [np.array(x, dtype=np.int64) for x in state["plans"]]
        est._good = [bool(g) for g in state["good"]]
        est._times = [int(t) for t in state["times"]]
        # version 3: comparisons (earlier states have none)
        est._diffs = [np.array(d, dtype=np.float64) for d in state.get("diffs", [])]
        est._diff_times = [int(t) for t in state.get("diff_times", [])]
        est._cmp_counts = (
            unpack_array(state["cmp_counts"]).reshape(-1, 2)
            if "cmp_counts" in state
            else np.zeros((est._particles.shape[0], 2))
        )
        est.observations = int(state["observations"])
        est._cusum = float(state["cusum"])
        est._window_start = int(state["window_start"])
        if "fresh_loglik" in state:  # earlier states: the fresh draws unconditioned
            est._fresh_loglik = unpack_array(state["fresh_loglik"])
        est._recent = [_Window(int(start), unpack_array(loglik), float(score))
                       for start, loglik, score in state.get("recent", [])]  # earlier states: none
        est.changes = [int(c) for c in state["changes"]]
        est.moves = int(state["moves"])
        est.reseeds = int(state.get("reseeds", 0))
        est._rng = rng_from_state(state["rng"])
        return est
