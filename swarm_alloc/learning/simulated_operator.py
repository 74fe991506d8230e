"""A simulated operator (decision-maker) who rates plans good or bad against a hidden true matrix.

The rating of a plan X for the situation {a, b} (DESIGN §5)::

    acceptable = L*(X) ≥ L*(X*) − tolerance·|L*(X*)|        L*(X) = Σ c*_ij x_ij, X* optimal under C*
    good       = acceptable, flipped to bad with probability type_two (a good plan rated bad)
                 or, if not acceptable, to good with probability type_one (a bad plan rated good)
    delivered  = the rating, or None with probability ``loss`` (lost on the feedback channel)

The true matrix drifts on a schedule of :class:`Drift` events keyed by the round, i.e. the number of ``rate``
calls so far.  Every random draw comes from the operator's own seeded Generator, a fixed number per call.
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
        loss: probability that a rating is lost on the way (``rate`` returns None).
        seed: seeds the flips, the losses and the drifts.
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
        seed: int = 0,
    ) -> None:
        c = np.asarray(true, dtype=np.float64)
        if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] < 1 or not np.all(np.isfinite(c)):
            raise InvalidProblemError(f"true: expected a finite (m, n) matrix, got shape {c.shape}")
        self.type_one = float(error if type_one is None else type_one)
        self.type_two = float(error if type_two is None else type_two)
        for name, p in (("type_one", self.type_one), ("type_two", self.type_two), ("loss", loss)):
            if not 0.0 <= p <= 1.0:
                raise InvalidProblemError(f"{name}: expected a probability in [0, 1], got {p!r}")
        if not tolerance >= 0.0:
            raise InvalidProblemError(f"tolerance: expected a number ≥ 0, got {tolerance!r}")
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
        self.ratings = 0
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

    def acceptable(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike) -> bool:
        """Whether the plan is within the tolerance of the optimum under the current C* (no errors, no loss)."""
        self._apply_drift()
        x = np.asarray(plan)
        m, n = self._true.shape
        if x.shape != (m, n) or (x < 0).any():
            raise InvalidProblemError(f"plan: expected non-negative flows of shape ({m}, {n}), got {x.shape}")
        best = solve_transport(self._true, supply, demand)
        value = float((self._true * x).sum())
        slack = 1e-9 * max(1.0, abs(best.objective))
        return value >= best.objective - self.tolerance * abs(best.objective) - slack

    def rate(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike) -> bool | None:
        """Rate one plan (module docstring); None if the rating is lost.  Advances the round by one."""
        ok = self.acceptable(supply, demand, plan)
        flip, lose = self._rng.uniform(size=2)
        self.round += 1
        self.ratings += 1
        good = (flip >= self.type_two) if ok else (flip < self.type_one)
        if lose < self.loss:
            self.lost += 1
            return None
        return bool(good)
