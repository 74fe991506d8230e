"""The information floor of one truth (DESIGN §5): how many bits a learner needs before its decisions coincide with
the truth's on ≥ 95 % of the held-out situations.

The directions of c̃ whose plans coincide with C*'s on at least ``level`` of the held-out situations fill a share
f of the unit sphere; from a uniform start a learner needs at least log2(1/f) bits to tell them apart, and so at
least log2(1/f) / (1 − H(ε)) one-bit answers flipped at rate ε. DESIGN §5 gives the median over 10 truths (13 bits
at 3×4, from rings around each truth); :func:`bits_for_coincidence` measures one truth's own f by Monte Carlo:
uniform directions, each tested for the strict optimality of C*'s plans (the fast coincidence of
:meth:`~swarm_alloc.learning.scores.HeldOut.coincidence_of`, which the learning curves use).

Screening is exact: a direction may miss at most ⌊(1 − level)·R⌋ of the R situations, so one that misses more among
the first ``screen`` is out without testing the rest. The count of hits h of N draws is Poisson, so the bits are
log2(N / h) within about ±2/(h^½ ln 2) (two standard errors): draws go on, chunk by chunk, until ``min_hits`` hits
or ``max_draws``. Practical up to about 20 bits (3×4 needs 11–17); at 5×10 (≈ 210 bits) no draw ever hits.

What a learner's answers taught, in the same unit: :func:`bits_learned` is the divergence KL(posterior ‖ uniform) of
its posterior over directions from the uniform sphere. A posterior spread evenly over the truth's 95 % region has
learned exactly the truth's floor; one that has learned fewer bits cannot lie wholly within that region (it may
still centre on it: a point estimate can coincide before the answers prove it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators.directions import uniform_directions
from swarm_alloc.learning.scores import STRICT
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import CertificateStack

#: directions tested per chunk
CHUNK = 200_000
#: situations tested first (the screen)
SCREEN = 60


@dataclass(frozen=True)
class FloorEstimate:
    """One truth's floor: ``hits`` of ``draws`` uniform directions reached the level; ``bits`` = log2(draws / hits)
    (None without a hit: then more than ``log2(draws)`` bits), ``low``/``high`` its two-standard-error range."""

    bits: float | None
    low: float | None
    high: float | None
    hits: int
    draws: int

    def answers(self, error: float) -> float | None:
        """One-bit answers at flip rate ε needed at least: bits / (1 − H(ε))."""
        return None if self.bits is None else self.bits / bits_per_answer(error)


def bits_per_answer(error: float) -> float:
    """1 − H(ε): the most one binary answer at flip rate ε can carry (bits)."""
    if error <= 0.0 or error >= 1.0:
        return 1.0
    return 1.0 + error * math.log2(error) + (1.0 - error) * math.log2(1.0 - error)


def bits_for_coincidence(
    true: ArrayLike,
    cases: Sequence[tuple[ArrayLike, ArrayLike]],
    rng: np.random.Generator,
    *,
    level: float = 0.95,
    max_draws: int = 4_000_000,
    min_hits: int = 200,
    screen: int = SCREEN,
) -> FloorEstimate:
    """The share of the sphere of reduced directions (d = (m − 1)(n − 1)) whose plans coincide with ``true``'s
    (m, n) on at least ``level`` of ``cases`` ((supply (m,), demand (n,)) pairs), in bits (module docstring)."""
    c = np.asarray(true, dtype=np.float64)
    if c.ndim != 2 or min(c.shape) < 2 or not np.isfinite(c).all():
        raise InvalidProblemError(f"true: expected a finite (m, n) matrix with m, n ≥ 2, got shape {c.shape}")
    if not cases:
        raise InvalidProblemError("cases: expected at least one held-out situation")
    if not 0.0 < level <= 1.0 or max_draws < 1 or min_hits < 1 or screen < 0:
        raise InvalidProblemError("level in (0, 1], max_draws ≥ 1, min_hits ≥ 1 and screen ≥ 0 expected")
    plans = [solve_transport(c, np.asarray(a), np.asarray(b)).flows for a, b in cases]
    allowed = math.floor((1.0 - level) * len(plans) + 1e-9)  # misses a direction may have
    first = CertificateStack(plans[:screen]) if 0 < screen < len(plans) else None
    every = CertificateStack(plans)
    d = (c.shape[0] - 1) * (c.shape[1] - 1)
    hits = draws = 0
    while draws < max_draws and hits < min_hits:
        size = min(CHUNK, max_draws - draws)
        directions = uniform_directions(rng, size, d)
        if first is not None:
            misses = (~first.optimal(directions, -STRICT)).sum(axis=0)
            directions = directions[misses <= allowed]
        if len(directions):
            misses = (~every.optimal(directions, -STRICT)).sum(axis=0)
            hits += int((misses <= allowed).sum())
        draws += size
    if hits == 0:
        return FloorEstimate(None, None, None, 0, draws)
    spread = 2.0 / (math.sqrt(hits) * math.log(2.0))
    bits = math.log2(draws / hits)
    return FloorEstimate(bits, max(0.0, bits - spread), bits + spread, hits, draws)


@dataclass(frozen=True)
class LearnedEstimate:
    """What a posterior has learned: ``bits`` = KL(posterior ‖ uniform sphere), estimated from ``draws`` uniform
    directions whose posterior weights have an effective sample size ``ess`` (a few dozen or more: the estimate is
    sound; near 1: the posterior is narrower than the draws resolve, and ``bits`` is too low)."""

    bits: float
    ess: float
    draws: int


def bits_learned(
    log_posterior: Callable[[np.ndarray], np.ndarray], d: int, rng: np.random.Generator, *, draws: int = 1_000_000
) -> LearnedEstimate:
    """KL(posterior ‖ uniform) in bits of a posterior over unit directions in R^d, given its unnormalized log density
    (K, d) → (K,) (an estimator's ``log_posterior``), by importance sampling ``draws`` uniform directions:
    Σ w_k log p_k − log mean p_k, w ∝ p (module docstring)."""
    if d < 1 or draws < 1:
        raise InvalidProblemError(f"d and draws: expected at least 1, got {d} and {draws}")
    parts = []
    for start in range(0, draws, CHUNK):
        directions = uniform_directions(rng, min(CHUNK, draws - start), d)
        parts.append(np.asarray(log_posterior(directions), dtype=np.float64))
    logp = np.concatenate(parts)
    if not np.isfinite(logp.max()):
        raise InvalidProblemError("log_posterior: no draw has a finite log density")
    top = float(logp.max())
    w = np.exp(logp - top)
    log_mean = top + math.log(float(w.mean()))
    w /= w.sum()
    finite = w > 0.0
    divergence = float(w[finite] @ logp[finite]) - log_mean
    return LearnedEstimate(max(0.0, divergence) / math.log(2.0), float(1.0 / (w @ w)), int(logp.size))
