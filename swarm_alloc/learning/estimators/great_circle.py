"""Hit-and-run on the sphere: exact moves along random great circles, for half-space answers and for any target.

A comparison says sign(g · c) for one normal g (DESIGN §5), flipped at a rate learned on a grid. Along the great circle
c(θ) = p cos θ + q sin θ through a particle p (q a random unit direction orthogonal to p), g · c(θ) =
A cos θ + B sin θ changes sign exactly twice, so the likelihood of every half-space answer is piecewise constant
in θ with 2N breakpoints. :func:`circle_move` sorts them, weighs each arc by its length times its likelihood and
draws θ exactly from that conditional — in high dimension, where a random walk or a proposal from the prior finds
the small set the answers leave only by chance, this keeps every particle inside it.

The answers are normals (N, d) with weights (N,) (forgetting) and a flip-rate grid; their log likelihood is
logsumexp_f (a log(1 − ε_f) + (W − a) log ε_f + log π_f) with a the weighted count of half-spaces the direction
satisfies and W their total weight. The move is exact for that likelihood and the uniform measure on the sphere;
any other factor of the target (a prior) is corrected by the caller's Metropolis–Hastings step: the proposal is
symmetric up to that likelihood.

Ratings are cones (a plan acceptable for c), whose intersections in high dimension are far narrower than a random
walk's steps; :func:`slice_move` samples any target along a great circle by slice sampling, so it finds the slice
of such a set that the circle crosses by shrinking its bracket, without a rejection.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_alloc.learning.estimators.logsum import logsumexp

Floats = NDArray[np.float64]

#: |g · p|, |g · q| both below this: the half-space does not change along the circle
FLAT = 1e-12


@dataclass(frozen=True)
class HalfSpaces:
    """Half-space answers g · c ≥ 0: ``normals`` (N, d), ``weights`` (N,), and the flip-rate grid's
    ``log_outcome`` (2, F) = (log(1 − ε_f), log ε_f) and ``log_prior`` (F,) (normalized)."""

    normals: Floats
    weights: Floats
    log_outcome: Floats
    log_prior: Floats

    def log_likelihood(self, agree: Floats) -> Floats:
        """The log likelihood for weighted agree counts of any shape (…)."""
        total = float(self.weights.sum())
        a = np.asarray(agree, dtype=np.float64)[..., None]
        terms = a * self.log_outcome[0] + (total - a) * self.log_outcome[1] + self.log_prior
        out: Floats = logsumexp(terms, axis=-1)
        return out

    def agree(self, directions: Floats, slack: float = 0.0) -> Floats:
        """Weighted count of the half-spaces each direction (K, d) satisfies (g · c ≥ −``slack``), (K,)."""
        ok = (directions @ self.normals.T >= -slack).astype(np.float64)
        out: Floats = ok @ self.weights
        return out


def tangents(rng: np.random.Generator, particles: Floats) -> Floats:
    """A random unit direction orthogonal to each particle (K, d): the great circle p cos θ + q sin θ through p."""
    q = rng.normal(size=particles.shape)
    q -= np.sum(q * particles, axis=1, keepdims=True) * particles
    out: Floats = q / np.linalg.norm(q, axis=1, keepdims=True)
    return out


def circle_move(rng: np.random.Generator, particles: Floats, answers: HalfSpaces) -> Floats:
    """One exact Gibbs step of every particle (K, d) along its own random great circle, for the answers'
    likelihood (module docstring); the new unit particles (K, d)."""
    k, d = particles.shape
    if not answers.normals.shape[0] or d < 2:
        return particles.copy()
    q = tangents(rng, particles)
    a = particles @ answers.normals.T  # (K, N)
    b = q @ answers.normals.T
    flat = (np.abs(a) < FLAT) & (np.abs(b) < FLAT)
    phi = np.arctan2(b, a)
    # g · c(θ) = R cos(θ − φ) turns ≥ 0 at φ − π/2 and < 0 at φ + π/2, as θ grows: 2N stops, each changing the
    # agree count by ± its weight
    at = np.mod(np.concatenate([phi - 0.5 * np.pi, phi + 0.5 * np.pi], axis=1), 2.0 * np.pi)  # (K, 2N)
    w = np.where(flat, 0.0, answers.weights[None, :])
    delta = np.concatenate([w, -w], axis=1)
    order = np.argsort(at, axis=1)
    # arcs: [0, t_1), [t_1, t_2), …, [t_2N, 2π); arc s + 1's agree count is the count at θ = 0 plus the changes
    # up to t_s
    bounds = np.concatenate([np.zeros((k, 1)), np.take_along_axis(at, order, axis=1), np.full((k, 1), 2.0 * np.pi)],
                            axis=1)
    lengths = np.diff(bounds, axis=1)  # (K, 2N + 1)
    running = np.cumsum(np.take_along_axis(delta, order, axis=1), axis=1)
    counts = answers.agree(particles)[:, None] + np.concatenate([np.zeros((k, 1)), running], axis=1)
    # the running sum's rounding must not leave [0, W]
    log_weight = np.log(np.maximum(lengths, 1e-300)) + answers.log_likelihood(
        np.clip(counts, 0.0, float(answers.weights.sum())))
    log_weight[lengths <= 0.0] = -np.inf
    # the Gumbel-max trick draws one arc per particle in proportion to its weight
    arc = np.argmax(log_weight + rng.gumbel(size=log_weight.shape), axis=1)
    rows = np.arange(k)
    theta = bounds[rows, arc] + rng.uniform(size=k) * lengths[rows, arc]
    out: Floats = np.cos(theta)[:, None] * particles + np.sin(theta)[:, None] * q
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out


#: shrinkage steps after which a slice move leaves a particle where it is (the bracket is then ~2π·2⁻⁴⁰ wide)
MAX_SHRINKS = 40


def slice_move(rng: np.random.Generator, particles: Floats, log_target: Callable[[Floats], Floats],
               current: Floats) -> tuple[Floats, Floats]:
    """One slice-sampling step of every particle (K, d) along its own random great circle, for any target density
    on the sphere: ``log_target(directions (K', d)) -> (K',)``, ``current`` its values at the particles (K,).

    The level log y = log p(c) − Exp(1); the angle is drawn in a bracket [θ₀ − 2π, θ₀] around the whole circle,
    which shrinks toward the particle (θ = 0, always in the slice) after every draw below the level — Murray,
    Adams & MacKay's elliptical slice sampling, on a great circle. A random great circle through c and a draw from
    the target restricted to it leave the target invariant (hit-and-run on the sphere), so the move is exact for
    every factor of the posterior at once and never rejects; narrow sets cost more shrinks, not a stuck chain.
    Returns the new particles (K, d) and their log target (K,)."""
    k = particles.shape[0]
    q = tangents(rng, particles)
    level = current - rng.exponential(size=k)
    theta: Floats = np.asarray(rng.uniform(0.0, 2.0 * np.pi, size=k))
    lo, hi = theta - 2.0 * np.pi, theta.copy()
    out, out_logp = particles.copy(), current.copy()
    active = np.arange(k)
    for _ in range(MAX_SHRINKS):
        t = theta[active]
        cand = np.cos(t)[:, None] * particles[active] + np.sin(t)[:, None] * q[active]
        cand /= np.linalg.norm(cand, axis=1, keepdims=True)
        logp = log_target(cand)
        ok = logp > level[active]
        out[active[ok]] = cand[ok]
        out_logp[active[ok]] = logp[ok]
        rest = active[~ok]
        below = theta[rest] < 0.0
        lo[rest[below]] = theta[rest[below]]
        hi[rest[~below]] = theta[rest[~below]]
        theta[rest] = rng.uniform(lo[rest], hi[rest])
        active = rest
        if not active.size:
            break
    return out, out_logp
