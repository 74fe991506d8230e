"""Smoothing of sensed demand: one filter per task class (Kalman, or over whole units), fusing every drone's
reading.

Each drone reports the open work of each class it senses (``demand.k``), truth plus Gaussian noise of σ_z,
with dropouts. The smoother keeps, per class i, a filterpy ``KalmanFilter`` with the state

    model "level":  x = [ℓ]          (open units)
    model "trend":  x = [ℓ, ṫ]       (open units, net arrival rate in units/s)

and between two instants dt apart (``predict``)::

    x ← F x + B u          F = [1] or [[1, dt], [0, 1]],  B = [1] or [1, 0]ᵀ,  u = −(units done in dt)
    P ← F P Fᵀ + Q         Q = q²·dt (level), plus filterpy's continuous white noise of the rate (trend)

where q = ``process_sigma`` (units/√s) and u is the work the fleet is known to have completed (from
MISSION_ITEM_REACHED), so the filter need not learn the drops it caused itself. Each reading z (``update``)::

    y = z − H x,  S = H P Hᵀ + σ_z²,  K = P Hᵀ S⁻¹,  x ← x + K y,  P ← (I − K H) P

Readings are fused in time order, each instant's after a prediction to it; the k readings of a class at one
instant enter as one reading of their mean with variance σ_z²/k (the same posterior as k sequential updates).
A class is predicted only when it is read and at the end of a step: the "level" model keeps the predictions
it owes (the q²·dt of each instant passed, and the completions) and applies them in order when the class is
next needed, with its scalar equations in plain floats in filterpy's order — the same numbers, bit for bit,
as a filterpy predict of every class at every instant, at a fraction of the cost when a swarm's readings
arrive at hundreds of instants per step; the other models predict every class at every instant.
Each reading is first gated: one whose innovation exceeds ``gate_sigma``·√S is rejected as an outlier
(counted) — unless ``gate_reset`` readings in a row are rejected on the same side and agree with each other
(within ``gate_sigma``·σ_z of their mean), which means the demand jumped (a burst of new work, a failed
sensor's last value) rather than an outlier: the level is then re-initialized from those readings. After each
update the level is projected onto ℓ ≥ 0 (open work is never negative). A class without readings carries its
prediction (``update(None)``). Readings already fused — the same (drone, class, time) seen again in the next
snapshot — are skipped, so the caller may pass the latest telemetry as often as it likes. A class is unknown
(level NaN) until its first reading, which initializes it. Levels are reported clipped at 0.

Model ``"count"`` (beyond Kalman, for comparison): open work is a whole number, so :class:`CountFilter` keeps
the posterior over ℓ ∈ {0, 1, 2, …} itself. Prediction shifts it down by the known completions (mass below 0
stays at 0) and convolves it with a Skellam kernel — up and down jumps of one unit, each at rate q²/2, the
integer random walk of the same variance q²·dt as the Kalman models; each reading multiplies it by the
likelihood (1 − ε)·N(z; ℓ, σ_z²) + ε/size, whose outlier share ε makes gating unnecessary (a reading is
counted as rejected when the outlier term explains it better). The level is the posterior mean.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_alloc.errors import InvalidProblemError

#: the smoothing models
MODELS = ("level", "trend", "count")
#: the count model's share of readings that are outliers (ε)
COUNT_OUTLIER = 0.01
#: the uncertainty of the trend model's arrival rate before anything is known, units/s
INITIAL_RATE_SIGMA = 0.05


@dataclass(frozen=True)
class Reading:
    """One sensed-demand reading: drone ``sysid`` saw ``value`` open units of class ``class_index`` at
    ``time_s`` (s, the station's clock)."""

    sysid: int
    class_index: int
    value: float
    time_s: float


class CountFilter:
    """The posterior over whole open units ℓ = 0, 1, …, len(p) − 1 of one class (see the module docstring)."""

    def __init__(self, measurement_sigma: float, process_sigma: float, outlier: float = COUNT_OUTLIER) -> None:
        self.sigma = measurement_sigma
        self.q = process_sigma
        self.outlier = outlier
        self.p = np.ones(1)

    def _likelihood(self, z: float) -> NDArray[np.float64]:
        levels = np.arange(len(self.p))
        gauss = np.exp(-0.5 * ((z - levels) / self.sigma) ** 2) / (self.sigma * math.sqrt(2 * math.pi))
        result: NDArray[np.float64] = (1 - self.outlier) * gauss + self.outlier / len(self.p)
        return result

    def _cover(self, z: float) -> None:
        """Grow the grid so that it reaches well beyond ``z``."""
        top = math.ceil(z + 8 * self.sigma) + 8
        if top > len(self.p):
            self.p = np.concatenate([self.p, np.zeros(top - len(self.p))])

    def initialize(self, values: Sequence[float]) -> None:
        """The posterior from ``values`` alone (flat prior)."""
        self.p = np.ones(1)
        self._cover(max(values))
        levels = np.arange(len(self.p))
        log_likelihood = sum(-0.5 * ((v - levels) / self.sigma) ** 2 for v in values)
        weights = np.exp(log_likelihood - np.max(log_likelihood))
        self.p = weights / weights.sum()

    def predict(self, dt: float, done: float) -> None:
        """Shift by the ``done`` completions, then spread by dt seconds of ±1 jumps."""
        from scipy.special import ive

        shift = round(done)
        if shift > 0:
            head = self.p[: shift + 1].sum()
            self.p = np.concatenate([[head], self.p[shift + 1 :], np.zeros(shift)])
        spread = self.q**2 * dt  # 2μ of the Skellam distribution, μ = q²dt/2 each way
        if spread <= 0:
            return
        width = math.ceil(6 * math.sqrt(spread)) + 3
        jumps = np.arange(-width, width + 1)
        # Skellam(μ, μ) pmf: e^{−2μ} I_|k|(2μ) = ive(|k|, 2μ)
        kernel = ive(np.abs(jumps), spread)
        kernel = kernel / kernel.sum()
        self.p = np.concatenate([self.p, np.zeros(width)])  # room to grow upwards
        full = np.convolve(self.p, kernel)
        spread_p = full[width : width + len(self.p)].copy()
        spread_p[0] += full[:width].sum()  # below zero: no open work
        spread_p[-1] += full[width + len(self.p) :].sum()
        spread_p = spread_p / spread_p.sum()
        # drop the empty tail again (keeping a margin), so the grid does not grow step by step
        last = int(np.flatnonzero(spread_p > 1e-15)[-1]) if np.any(spread_p > 1e-15) else 0
        self.p = spread_p[: max(last + 1 + width, 2)]

    def update(self, z: float) -> bool:
        """Fuse the reading z; True if it was more likely an outlier than a reading of the level."""
        self._cover(z)
        likelihood = self._likelihood(z)
        outlier_share = self.outlier / len(self.p) / float(np.dot(self.p, likelihood))
        posterior = self.p * likelihood
        self.p = posterior / posterior.sum()
        return outlier_share > 0.5

    def mean(self) -> float:
        return float(np.dot(np.arange(len(self.p)), self.p))

    def std(self) -> float:
        levels = np.arange(len(self.p))
        return math.sqrt(max(0.0, float(np.dot(levels**2, self.p)) - self.mean() ** 2))


class DemandSmoother:
    """One filter per task class over the readings of every drone (Kalman, or :class:`CountFilter`).

    ``measurement_sigma`` σ_z (units) is the sensors' noise; ``process_sigma`` q (units/√s) how fast true
    demand wanders beyond the completions passed as ``done``; ``gate_sigma`` rejects outliers (0 = off);
    ``initial_sigma`` (units) is the uncertainty given to a level initialized from a single reading — by
    default σ_z; ``rate_sigma`` r (units/s per √s) how fast the trend model's arrival rate wanders.
    """

    def __init__(
        self,
        n_classes: int,
        *,
        model: str = "level",
        measurement_sigma: float = 1.0,
        process_sigma: float = 0.05,
        gate_sigma: float = 5.0,
        initial_sigma: float | None = None,
        rate_sigma: float = 0.001,
        gate_reset: int = 3,
    ) -> None:
        if model not in MODELS:
            raise InvalidProblemError(f"model: expected one of {', '.join(MODELS)}, got {model!r}")
        if n_classes < 0:
            raise InvalidProblemError(f"n_classes: expected >= 0, got {n_classes}")
        for name, value in (("measurement_sigma", measurement_sigma), ("process_sigma", process_sigma)):
            if not (math.isfinite(value) and value > 0):
                raise InvalidProblemError(f"{name}: expected a number > 0, got {value!r}")
        self.model = model
        self.measurement_sigma = float(measurement_sigma)
        self.process_sigma = float(process_sigma)
        self.gate_sigma = float(gate_sigma)
        self.initial_sigma = float(initial_sigma if initial_sigma is not None else measurement_sigma)
        self.rate_sigma = float(rate_sigma)
        self.gate_reset = int(gate_reset)
        self._filters: list[Any]
        if model == "count":
            self._filters = [CountFilter(self.measurement_sigma, self.process_sigma) for _ in range(n_classes)]
        else:
            # filterpy (and the scipy it imports) is loaded only when a smoother is built: ~0.6 s of import
            from filterpy.common import Q_continuous_white_noise
            from filterpy.kalman import KalmanFilter

            self._q_rate = Q_continuous_white_noise
            dim = 1 if model == "level" else 2
            self._filters = [KalmanFilter(dim_x=dim, dim_z=1) for _ in range(n_classes)]
            for kf in self._filters:
                kf.H = np.eye(1, dim)
                kf.R = np.array([[self.measurement_sigma**2]])
                kf.B = np.eye(dim, 1)
        self._known = [False] * n_classes
        # the "level" model's owed predictions: (q²·dt, −done) per instant passed in this step, and per class
        # the index in it from which its predictions are owed
        self._owed: list[tuple[float, Sequence[float] | None]] = []
        self._owed_from = [0] * n_classes
        self._rejected: list[list[float]] = [[] for _ in range(n_classes)]
        self._time: float | None = None
        self._last_seen: dict[tuple[int, int], float] = {}
        self.fused = 0
        self.rejected = 0
        self.skipped = 0

    @property
    def n_classes(self) -> int:
        return len(self._filters)

    @property
    def time_s(self) -> float | None:
        """The instant the filters were last advanced to (s), or None before the first step."""
        return self._time

    def _predict(self, kf: Any, dt: float, done: float) -> None:
        if self.model == "count":
            kf.predict(dt, done)
            return
        if self.model == "level":
            f = np.array([[1.0]])
            q = np.array([[self.process_sigma**2 * dt]])
        else:
            f = np.array([[1.0, dt], [0.0, 1.0]])
            # level noise q²·dt plus a rate that wanders as continuous white noise of density r²
            q = np.diag([self.process_sigma**2 * dt, 0.0])
            if dt > 0:
                q = q + self._q_rate(dim=2, dt=dt, spectral_density=self.rate_sigma**2)
        # x ← F x + B u,  P ← F P Fᵀ + Q
        kf.predict(u=np.array([[-done]]), F=f, Q=q)

    def _advance(self, t: float, done: Sequence[float]) -> None:
        """Predict every known class from the present to ``t``, applying the completions ``done`` (the "level"
        model: owe it, :meth:`_settle` applies it)."""
        dt = 0.0 if self._time is None else max(0.0, t - self._time)
        if self.model == "level":
            if dt > 0 or any(v != 0 for v in done):
                # dt = 0: only the classes with completions are predicted, with Q = 0 (the others: x + 0, P + 0)
                self._owed.append((self.process_sigma**2 * dt, None if not any(done) else [-float(v) for v in done]))
            self._time = t
            return
        for i, kf in enumerate(self._filters):
            if self._known[i] and (dt > 0 or done[i] != 0):
                self._predict(kf, dt, float(done[i]))
        self._time = t

    def _settle(self, i: int) -> None:
        """Apply the predictions class i is owed ("level" model): x ← x + u, P ← P + q²·dt per instant, in order —
        filterpy's ``x = F x + B u``, ``P = α² F P Fᵀ + Q`` with F = B = α = 1 evaluate exactly to these."""
        start = self._owed_from[i]
        self._owed_from[i] = len(self._owed)
        if not self._known[i] or start >= len(self._owed):
            return
        kf = self._filters[i]
        x, p = float(kf.x[0, 0]), float(kf.P[0, 0])
        for q, u in self._owed[start:]:
            if u is not None:
                x = x + u[i]
            p = p + q
        kf.x[0, 0] = x
        kf.P[0, 0] = p

    def step(
        self, time_s: float, readings: Iterable[Reading] = (), *, done: Sequence[float] | None = None
    ) -> NDArray[np.float64]:
        """Advance every filter to ``time_s`` fusing the new ``readings``; return the levels (m,), NaN where
        a class has never been read. ``done`` (m,) are the units completed since the previous step."""
        if done is not None and len(done) != self.n_classes:
            raise InvalidProblemError(f"done: expected {self.n_classes} values, got {len(done)}")
        fresh: list[Reading] = []
        for r in readings:
            if not 0 <= r.class_index < self.n_classes:
                raise InvalidProblemError(f"readings: class_index {r.class_index} outside 0..{self.n_classes - 1}")
            key = (r.sysid, r.class_index)
            if not math.isfinite(r.value) or (key in self._last_seen and r.time_s <= self._last_seen[key]):
                self.skipped += 1
                continue
            self._last_seen[key] = r.time_s
            fresh.append(r)
        fresh.sort(key=lambda r: (r.time_s, r.class_index, r.sysid))
        pending = list(done) if done is not None else [0.0] * self.n_classes
        read: set[int] = set()
        for stamp, group in itertools.groupby(fresh, key=lambda r: r.time_s):
            # fuse the readings of each instant at that time, never before the filters' present
            self._advance(stamp if self._time is None else max(stamp, self._time), pending)
            pending = [0.0] * self.n_classes
            by_class: dict[int, list[float]] = {}
            for r in group:
                by_class.setdefault(r.class_index, []).append(r.value)
            for i, values in by_class.items():
                self._fuse(i, values)
                read.add(i)
        self._advance(time_s if self._time is None else max(time_s, self._time), pending)
        for i, kf in enumerate(self._filters):
            if self.model == "level":
                self._settle(i)
            elif self.model == "trend" and self._known[i] and i not in read:
                kf.update(None)  # no reading: the prior carries through
        self._owed.clear()
        self._owed_from = [0] * self.n_classes
        return self.levels()

    def _fuse(self, i: int, values: list[float]) -> None:
        """Fuse class i's readings of one instant."""
        if self.model == "level":
            self._settle(i)
        kf = self._filters[i]
        if self.model == "count":
            for value in values:
                if self._known[i]:
                    self.rejected += int(kf.update(value))
                else:
                    kf.initialize([value])
                    self._known[i] = True
            self.fused += len(values)
            return
        if not self._known[i]:
            self._initialize(i, values)
            self._known[i] = True
            self.fused += len(values)
            return
        accepted: list[float] = []
        for value in values:
            # innovation y = z − H x and its variance S = H P Hᵀ + R, for the gate
            y = value - float(kf.x[0, 0])
            s = float(kf.P[0, 0]) + self.measurement_sigma**2
            if self.gate_sigma > 0 and abs(y) > self.gate_sigma * math.sqrt(s):
                self.rejected += 1
                pending = self._rejected[i]
                spread = self.gate_sigma * self.measurement_sigma
                other_side = bool(pending) and (pending[-1] - float(kf.x[0, 0])) * y < 0
                if other_side or (pending and abs(value - float(np.mean(pending))) > spread):
                    pending.clear()  # rejected readings that disagree with each other: outliers, not a jump
                pending.append(value)
                if self.gate_reset > 0 and len(pending) >= self.gate_reset:
                    self._initialize(i, pending)
                    self.fused += len(pending)
                    pending.clear()
                continue
            self._rejected[i].clear()
            accepted.append(value)
        if accepted:
            # k independent readings z_1..z_k of one instant ≡ one reading of their mean with R = σ_z²/k
            # (np.mean of one value is that value)
            z = accepted[0] if len(accepted) == 1 else float(np.mean(accepted))
            r = self.measurement_sigma**2 / len(accepted)
            if self.model == "level":
                self._update_level(kf, z, r)
            else:
                kf.update(np.array([[z]]), R=np.array([[r]]))
            # project onto ℓ ≥ 0
            kf.x[0, 0] = max(0.0, float(kf.x[0, 0]))
            self.fused += len(accepted)

    @staticmethod
    def _update_level(kf: Any, z: float, r: float) -> None:
        """filterpy's update for one state and one reading (H = 1), in plain floats in its order of operations
        (Joseph form): the same numbers bit for bit."""
        x, p = float(kf.x[0, 0]), float(kf.P[0, 0])
        # y = z − H x,  S = H P Hᵀ + R,  K = P Hᵀ S⁻¹
        y = z - x
        gain = p * (1.0 / (p + r))
        # x ← x + K y,  P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ
        x = x + gain * y
        keep = 1.0 - gain
        kf.x[0, 0] = x
        kf.P[0, 0] = keep * p * keep + gain * r * gain

    def _initialize(self, i: int, values: list[float]) -> None:
        """Start class i's level at the mean of ``values`` with variance σ_init²/k (rate 0, uncertain)."""
        kf = self._filters[i]
        self._owed_from[i] = len(self._owed)  # a level initialized now owes no earlier prediction
        kf.x = np.zeros((kf.dim_x, 1))
        kf.x[0, 0] = max(0.0, float(np.mean(values)))
        kf.P = np.diag([self.initial_sigma**2 / len(values)] + [INITIAL_RATE_SIGMA**2] * (kf.dim_x - 1))

    def levels(self) -> NDArray[np.float64]:
        """The smoothed open work per class (m,), clipped at 0; NaN for a class never read."""
        pairs = zip(self._filters, self._known, strict=True)
        if self.model == "count":
            return np.array([kf.mean() if known else math.nan for kf, known in pairs], dtype=np.float64)
        return np.array([max(0.0, float(kf.x[0, 0])) if known else math.nan for kf, known in pairs], dtype=np.float64)

    def sigmas(self) -> NDArray[np.float64]:
        """The standard deviation of each level (m,), units; NaN for a class never read."""
        pairs = zip(self._filters, self._known, strict=True)
        if self.model == "count":
            return np.array([kf.std() if known else math.nan for kf, known in pairs], dtype=np.float64)
        return np.array([math.sqrt(float(kf.P[0, 0])) if known else math.nan for kf, known in pairs], dtype=np.float64)

    def rates(self) -> NDArray[np.float64]:
        """The net arrival rate per class (units/s) of the trend model; zeros for the other models."""
        if self.model != "trend":
            return np.zeros(self.n_classes)
        pairs = zip(self._filters, self._known, strict=True)
        return np.array([float(kf.x[1, 0]) if known else 0.0 for kf, known in pairs], dtype=np.float64)

    # ------------------------------------------------------------------ persistence

    def state(self) -> dict[str, Any]:
        """A JSON-serializable snapshot of the filters, restored exactly by :meth:`from_state`."""
        return {
            "n_classes": self.n_classes,
            "model": self.model,
            "measurement_sigma": self.measurement_sigma,
            "process_sigma": self.process_sigma,
            "gate_sigma": self.gate_sigma,
            "initial_sigma": self.initial_sigma,
            "rate_sigma": self.rate_sigma,
            "gate_reset": self.gate_reset,
            "rejected_run": [list(r) for r in self._rejected],
            "time_s": self._time,
            "known": list(self._known),
            "x": [kf.p.tolist() if self.model == "count" else kf.x[:, 0].tolist() for kf in self._filters],
            "P": [[] if self.model == "count" else kf.P.tolist() for kf in self._filters],
            "last_seen": [[sysid, k, t] for (sysid, k), t in sorted(self._last_seen.items())],
            "counters": [self.fused, self.rejected, self.skipped],
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> DemandSmoother:
        """Rebuild a smoother from :meth:`state`."""
        smoother = cls(
            int(state["n_classes"]),
            model=str(state["model"]),
            measurement_sigma=float(state["measurement_sigma"]),
            process_sigma=float(state["process_sigma"]),
            gate_sigma=float(state["gate_sigma"]),
            initial_sigma=float(state["initial_sigma"]),
            rate_sigma=float(state["rate_sigma"]),
            gate_reset=int(state["gate_reset"]),
        )
        smoother._rejected = [[float(v) for v in r] for r in state["rejected_run"]]
        smoother._time = None if state["time_s"] is None else float(state["time_s"])
        smoother._known = [bool(k) for k in state["known"]]
        for kf, x, p in zip(smoother._filters, state["x"], state["P"], strict=True):
            if smoother.model == "count":
                kf.p = np.array(x, dtype=np.float64)
            else:
                kf.x = np.array(x, dtype=np.float64).reshape(-1, 1)
                kf.P = np.array(p, dtype=np.float64)
        smoother._last_seen = {(int(s), int(k)): float(t) for s, k, t in state["last_seen"]}
        smoother.fused, smoother.rejected, smoother.skipped = (int(c) for c in state["counters"])
        return smoother


def raw_levels(readings: Iterable[Reading], n_classes: int) -> NDArray[np.float64]:
    """The unsmoothed estimate: per class the mean of the given readings (m,), NaN where there is none —
    what a station without a filter would use (the latest reading of each drone)."""
    sums = np.zeros(n_classes)
    counts = np.zeros(n_classes)
    for r in readings:
        if 0 <= r.class_index < n_classes and math.isfinite(r.value):
            sums[r.class_index] += r.value
            counts[r.class_index] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        result: NDArray[np.float64] = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return result
