"""Distributions of directions on the unit sphere S^{d−1}: uniform and von Mises–Fisher (vMF).

vMF(μ, κ) has density C_d(κ) exp(κ μ·x) on the sphere; κ = 0 is uniform.  Sampling is Wood's (1994)
rejection method; every function takes a numpy ``Generator``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq
from scipy.special import gammaln, ive

from swarm_alloc.learning.estimators.logsum import logsumexp

Floats = NDArray[np.float64]


def uniform_directions(rng: np.random.Generator, count: int, d: int) -> Floats:
    """(count, d) unit vectors, uniform on the sphere."""
    x: Floats = rng.normal(size=(count, d))
    out: Floats = x / np.linalg.norm(x, axis=1, keepdims=True)
    return out


def log_sphere_area(d: int) -> float:
    """log of the area of S^{d−1}: 2 π^{d/2} / Γ(d/2)."""
    return math.log(2.0) + 0.5 * d * math.log(math.pi) - float(gammaln(0.5 * d))


def vmf_log_normalizer(d: int, kappa: float) -> float:
    """log C_d(κ) = (d/2 − 1) log κ − (d/2) log 2π − log I_{d/2−1}(κ) (with the scaled Bessel for stability)."""
    if kappa < 1e-9:
        return -log_sphere_area(d)
    nu = 0.5 * d - 1.0
    return nu * math.log(kappa) - 0.5 * d * math.log(2.0 * math.pi) - log_bessel_i(nu, kappa)


def log_bessel_i(nu: float, x: float) -> float:
    """log I_ν(x) for x > 0: from the scaled Bessel function, or — where that underflows (high order, small x:
    the high-dimensional priors) — from the uniform asymptotic (Debye) expansion, exact to O(1/ν)."""
    scaled = float(ive(nu, x))
    if scaled > 0.0 and math.isfinite(scaled):
        # log I_ν(x) = log ive(ν, x) + x
        return math.log(scaled) + x
    z = x / nu
    root = math.sqrt(1.0 + z * z)
    # log I_ν(νz) ≈ −½ log(2πν) + ν (√(1+z²) + log(z / (1 + √(1+z²)))) − ¼ log(1+z²)
    return -0.5 * math.log(2.0 * math.pi * nu) + nu * (root + math.log(z / (1.0 + root))) - 0.5 * math.log(root)


#: terms of the Bessel-ratio continued fraction, used only where the scaled Bessel functions underflow
CONTINUED_FRACTION_TERMS = 400


def vmf_mean_cosine(d: int, kappa: float) -> float:
    """E[μ·x] = I_{d/2}(κ) / I_{d/2−1}(κ)."""
    if kappa < 1e-9:
        return 0.0
    upper, lower = float(ive(0.5 * d, kappa)), float(ive(0.5 * d - 1.0, kappa))
    if lower > 0.0 and math.isfinite(upper) and math.isfinite(lower):
        return upper / lower
    # both underflow (high order, small κ, where the fraction converges fast):
    # I_{ν+1}/I_ν = 1 / (2(ν+1)/κ + 1 / (2(ν+2)/κ + …)), ν = d/2 − 1, evaluated from the tail
    nu = 0.5 * d - 1.0
    ratio = 0.0
    for k in range(CONTINUED_FRACTION_TERMS, 0, -1):
        ratio = 1.0 / (2.0 * (nu + k) / kappa + ratio)
    return ratio


def vmf_concentration(d: int, angle_deg: float) -> float:
    """The κ whose mean cosine is cos(angle): a prior "typically off by ``angle_deg`` degrees"."""
    target = math.cos(math.radians(min(max(angle_deg, 1e-3), 89.9)))
    return float(brentq(lambda k: vmf_mean_cosine(d, k) - target, 1e-6, 1e7, xtol=1e-9))


def vmf_sample(rng: np.random.Generator, mu: Floats, kappa: float, count: int) -> Floats:
    """(count, d) draws of vMF(μ, κ) (Wood 1994)."""
    d = mu.size
    if kappa < 1e-9 or d < 2:
        return uniform_directions(rng, count, d)
    b = (-2.0 * kappa + math.sqrt(4.0 * kappa**2 + (d - 1.0) ** 2)) / (d - 1.0)
    x0 = (1.0 - b) / (1.0 + b)
    c = kappa * x0 + (d - 1.0) * math.log(1.0 - x0**2)
    w = np.empty(count)
    filled = 0
    while filled < count:
        need = count - filled
        z = rng.beta(0.5 * (d - 1.0), 0.5 * (d - 1.0), size=2 * need + 8)
        u = rng.uniform(size=z.size)
        cand = (1.0 - (1.0 + b) * z) / (1.0 - (1.0 - b) * z)
        ok = kappa * cand + (d - 1.0) * np.log(1.0 - x0 * cand) - c >= np.log(u)
        take = cand[ok][:need]
        w[filled : filled + take.size] = take
        filled += take.size
    # a uniform tangent direction orthogonal to μ
    v = rng.normal(size=(count, d))
    v -= (v @ mu)[:, None] * mu[None, :]
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return w[:, None] * mu[None, :] + np.sqrt(np.clip(1.0 - w**2, 0.0, None))[:, None] * v


#: the angles (degrees) of the prior's scale mixture when how far off it is must be learned: a ladder, one vMF
#: each, equally weighted — in high dimension a single vMF puts nearly all its mass at its typical angle, so a
#: prior 9° off the truth under a single 60° vMF would have every particle 60° away
PRIOR_ANGLES = (4.0, 8.0, 16.0, 32.0, 64.0)


class DirectionPrior:
    """A prior over directions: uniform, or ``trust``·(a mixture of vMF(μ, κ_a) over the angles a) + (1 − ``trust``)·
    uniform.

    The angles are how far the prior's direction μ is typically off the truth: one angle, or a ladder
    (:data:`PRIOR_ANGLES`) whose components the evidence weighs — the prior's accuracy is learned. The uniform
    share keeps a wrong prior from ruling the truth out.
    """

    def __init__(
        self, d: int, mean: Floats | None = None, angle_deg: float | Sequence[float] = 60.0, trust: float = 0.8
    ) -> None:
        self.d = d
        self.mean = None if mean is None else mean / np.linalg.norm(mean)
        angles = [float(angle_deg)] if isinstance(angle_deg, int | float) else [float(a) for a in angle_deg]
        self.angles = tuple(angles)
        self.trust = trust if mean is not None else 0.0
        self.kappas: Floats = np.array([vmf_concentration(d, a) for a in angles] if mean is not None else [0.0])
        self._log_vmf_norms: Floats = np.array([vmf_log_normalizer(d, float(k)) for k in self.kappas])
        self._log_uniform = -log_sphere_area(d)

    def sample(self, rng: np.random.Generator, count: int) -> Floats:
        """(count, d) draws."""
        if self.mean is None:
            return uniform_directions(rng, count, self.d)
        from_vmf = rng.uniform(size=count) < self.trust
        component = rng.integers(self.kappas.size, size=count)
        out = uniform_directions(rng, count, self.d)
        for c, kappa in enumerate(self.kappas):
            chosen = from_vmf & (component == c)
            k = int(chosen.sum())
            if k:
                out[chosen] = vmf_sample(rng, self.mean, float(kappa), k)
        return out

    def log_density(self, x: Floats) -> Floats:
        """log density at the rows of x (K, d) (unit vectors)."""
        if self.mean is None:
            return np.full(x.shape[0], self._log_uniform)
        log_v = self._log_vmf_norms[None, :] + (x @ self.mean)[:, None] * self.kappas[None, :]
        log_mix = logsumexp(log_v, axis=1) - math.log(self.kappas.size)
        out: Floats = np.logaddexp(math.log(self.trust) + log_mix, math.log1p(-self.trust) + self._log_uniform)
        return out
