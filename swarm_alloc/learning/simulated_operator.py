"""A simulated operator (decision-maker) who answers about plans against a hidden true matrix.

Three kinds of answer (DESIGN §5), each about the situation {a, b} and L*(X) = Σ c*_ij x_ij, X* optimal under C*:

*Rating* of a plan X (:meth:`SimulatedOperator.rate`)::

    acceptable = L*(X) ≥ L*(X*) − tolerance·|L*(X*)|
    good       = acceptable, flipped to bad with probability type_two (a good plan rated bad)
                 or, if not acceptable, to good with probability type_one (a bad plan rated good)
    delivered  = the rating, or None with probability ``loss`` (lost on the feedback channel)

*Comparison* of plans A and B (:meth:`SimulatedOperator.compare`), with the relative value gap
g = (L*(A) − L*(B)) / |L*(X*)|::

    P(A preferred) = 1 / (1 + exp(−g / comparison_noise))      (comparison_noise = 0: A iff g > 0; a tie is a coin)
    then flipped with probability comparison_error, lost with probability ``loss``

*Correction* of a shown plan (:meth:`SimulatedOperator.correct`): the operator's own plan — the optimal plan
X* under C*, or, with ``correction_sigma`` > 0, the optimal plan under C* + N(0, (correction_sigma·s)²) entrywise
(s = the standard deviation of C*'s entries) when that plan is within the tolerance (else X*); lost with
probability ``loss``.

Rounds.  A round is one question: ``rate`` and ``compare`` each advance the round by one; ``correct`` does not —
a correction follows the rating of its round and answers with the C* that rating was given under.  The true
matrix drifts on a schedule of :class:`Drift` events keyed by the round.  Every random draw comes from the
operator's own seeded Generator, a fixed number per call (rate: 2 uniforms; compare: 3 uniforms; correct: m·n
normals and 1 uniform), so runs reproduce whatever the answers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import reduced_vector

Floats = NDArray[np.float64]
Ints = NDArray[np.int64]


@dataclass(frozen=True)
class Drift:
    """A change of the operator's preferences before round ``at`` (0-based) is rated.

    ``kind="replace"``: C* becomes ``matrix`` or, if None, a fresh draw with entries uniform on [0, 10].
    ``kind="rotate"``: the reduced vector of C* turns by ``angle_deg`` degrees in a random plane (same length,
    same first row and column).
    """

    at: int
    kind: str = "replace"
    angle_deg: float = 30.0
    matrix: tuple[tuple[float, ...], ...] | None = None


class SimulatedOperator:
    """The simulated operator of the module docstring.

    Args:
        true: the hidden (m, n) matrix C*.
        tolerance: relative indifference band (0: only optimal plans are acceptable).
        error: a symmetric error rate (sets both type_one and type_two unless they are given).
        type_one: P(good | not acceptable).
        type_two: P(bad | acceptable).
        drift: the schedule of preference changes.
        loss: probability that an answer is lost on the way (``rate``, ``compare``, ``correct`` return None).
        comparison_error: P(a comparison is flipped) (default: ``error``).
        comparison_noise: the logistic scale of comparisons in relative value gap (0: exact comparisons).
        correction_sigma: spread of the operator's own plans within the tolerance (0: always X*).
        seed: seeds the flips, the losses, the corrections' spread and the drifts.
    """

    def __init__(
        self,
        true: ArrayLike,
        *,
        tolerance: float = 0.0,
        error: float = 0.0,
        type_one: float | None = None,
        type_two: float | None = None,
        drift: Sequence[Drift] = (),
        loss: float = 0.0,
        comparison_error: float | None = None,
        comparison_noise: float = 0.0,
        correction_sigma: float = 0.0,
        seed: int = 0,
    ) -> None:
        c = np.asarray(true, dtype=np.float64)
        if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] < 1 or not np.all(np.isfinite(c)):
            raise InvalidProblemError(f"true: expected a finite (m, n) matrix, got shape {c.shape}")
        self.type_one = float(error if type_one is None else type_one)
        self.type_two = float(error if type_two is None else type_two)
        self.comparison_error = float(error if comparison_error is None else comparison_error)
        probabilities = (
            ("type_one", self.type_one),
            ("type_two", self.type_two),
            ("loss", loss),
            ("comparison_error", self.comparison_error),
        )
        for name, p in probabilities:
            if not 0.0 <= p <= 1.0:
                raise InvalidProblemError(f"{name}: expected a probability in [0, 1], got {p!r}")
        if not tolerance >= 0.0:
            raise InvalidProblemError(f"tolerance: expected a number ≥ 0, got {tolerance!r}")
        for name, v in (("comparison_noise", comparison_noise), ("correction_sigma", correction_sigma)):
            if not (math.isfinite(v) and v >= 0.0):
                raise InvalidProblemError(f"{name}: expected a finite number ≥ 0, got {v!r}")
        self.comparison_noise = float(comparison_noise)
        self.correction_sigma = float(correction_sigma)
        for k, event in enumerate(drift):
            if event.kind not in ("replace", "rotate"):
                raise InvalidProblemError(f"drift[{k}].kind: expected 'replace' or 'rotate', got {event.kind!r}")
        self.tolerance = float(tolerance)
        self.loss = float(loss)
        self.drift = sorted(drift, key=lambda e: e.at)
        self.round = 0
        self._rng = np.random.default_rng(seed)
        self._true = c.copy()
        self._applied = 0
        #: C* the last question (rating or comparison) was answered under; corrections use it
        self._answered: Floats | None = None
        self.ratings = 0
        self.comparisons = 0
        self.corrections = 0
        self.lost = 0

    @property
    def shape(self) -> tuple[int, int]:
        m, n = self._true.shape
        return int(m), int(n)

    @property
    def true_matrix(self) -> Floats:
        """C* as it is now (after the drifts due before the current round)."""
        self._apply_drift()
        return self._true.copy()

    def _apply_drift(self) -> None:
        while self._applied < len(self.drift) and self.drift[self._applied].at <= self.round:
            event = self.drift[self._applied]
            self._applied += 1
            m, n = self._true.shape
            if event.kind == "replace":
                if event.matrix is not None:
                    new = np.asarray(event.matrix, dtype=np.float64)
                    if new.shape != (m, n):
                        raise InvalidProblemError(f"drift.matrix: expected shape ({m}, {n}), got {new.shape}")
                    self._true = new
                else:
                    self._true = self._rng.uniform(0.0, 10.0, size=(m, n))
                continue
            r = reduced_vector(self._true)
            length = float(np.linalg.norm(r))
            u = r / length
            v = self._rng.normal(size=r.size)
            v -= (v @ u) * u
            v /= np.linalg.norm(v)
            theta = math.radians(event.angle_deg)
            turned = length * (math.cos(theta) * u + math.sin(theta) * v)
            c = self._true
            # c_ij = c̃_ij − c_11 + c_i1 + c_1j
            c[1:, 1:] = turned.reshape(m - 1, n - 1) - c[0, 0] + c[1:, :1] + c[:1, 1:]

    def best_plan(self, supply: ArrayLike, demand: ArrayLike) -> Ints:
        """The operator's own decision: an optimal plan X* under the current C*."""
        self._apply_drift()
        return solve_transport(self._true, supply, demand).flows

    def _check_plan(self, name: str, plan: ArrayLike) -> Ints:
        x = np.asarray(plan)
        m, n = self._true.shape
        if x.shape != (m, n) or (x < 0).any():
            raise InvalidProblemError(f"{name}: expected non-negative flows of shape ({m}, {n}), got {x.shape}")
        return x.astype(np.int64)

    def acceptable(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike) -> bool:
        """Whether the plan is within the tolerance of the optimum under the current C* (no errors, no loss)."""
        self._apply_drift()
        return self._within(self._true, supply, demand, self._check_plan("plan", plan))

    def _within(self, true: Floats, supply: ArrayLike, demand: ArrayLike, x: Ints) -> bool:
        best = solve_transport(true, supply, demand)
        value = float((true * x).sum())
        slack = 1e-9 * max(1.0, abs(best.objective))
        return value >= best.objective - self.tolerance * abs(best.objective) - slack

    def rate(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike) -> bool | None:
        """Rate one plan (module docstring); None if the rating is lost.  Advances the round by one."""
        ok = self.acceptable(supply, demand, plan)
        flip, lose = self._rng.uniform(size=2)
        self._answered = self._true.copy()
        self.round += 1
        self.ratings += 1
        good = (flip >= self.type_two) if ok else (flip < self.type_one)
        if lose < self.loss:
            self.lost += 1
            return None
        return bool(good)

    def compare(self, supply: ArrayLike, demand: ArrayLike, plan_a: ArrayLike, plan_b: ArrayLike) -> bool | None:
        """Which of two plans for one situation is better (module docstring): True if A is preferred, False if
        B, None if the answer is lost.  Advances the round by one."""
        self._apply_drift()
        a = self._check_plan("plan_a", plan_a)
        b = self._check_plan("plan_b", plan_b)
        best = solve_transport(self._true, supply, demand).objective
        # g = (L*(A) − L*(B)) / |L*(X*)|
        gap = float((self._true * (a - b)).sum()) / max(abs(best), 1e-12)
        pick, flip, lose = self._rng.uniform(size=3)
        self._answered = self._true.copy()
        self.round += 1
        self.comparisons += 1
        if self.comparison_noise > 0.0:
            # P(A) = σ(g / s), computed without overflow
            z = gap / self.comparison_noise
            p_a = 1.0 / (1.0 + math.exp(-z)) if z >= 0 else math.exp(z) / (1.0 + math.exp(z))
        else:
            tie = abs(gap) <= 1e-12
            p_a = 0.5 if tie else float(gap > 0)
        prefers_a = pick < p_a
        if flip < self.comparison_error:
            prefers_a = not prefers_a
        if lose < self.loss:
            self.lost += 1
            return None
        return bool(prefers_a)

    def correct(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike) -> Ints | None:
        """The operator's own plan (m, n) for the situation in place of ``shown`` (module docstring), or None if
        lost.  Does not advance the round: it answers under the C* of the last rating or comparison."""
        self._check_plan("shown", shown)
        if self._answered is None:
            self._apply_drift()
        true = self._true if self._answered is None else self._answered
        m, n = true.shape
        noise = self._rng.normal(size=(m, n))
        (lose,) = self._rng.uniform(size=1)
        self.corrections += 1
        plan = solve_transport(true, supply, demand).flows
        if self.correction_sigma > 0.0:
            spread = float(np.std(true)) or 1.0
            other = solve_transport(true + self.correction_sigma * spread * noise, supply, demand).flows
            if self._within(true, supply, demand, other):
                plan = other
        if lose < self.loss:
            self.lost += 1
            return None
        return np.asarray(plan, dtype=np.int64)
