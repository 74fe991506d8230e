"""How much one answer tells about the plans to be made: the expected predictive information gain (EPIG).

A question chosen for its information about c (an answer that splits the posterior in half) may split it along
directions that change no plan the station will make. EPIG (Bickford Smith et al., 2023) scores a question by what
its answer y tells about the *best plan* π_r of each target situation r instead — the mutual information
I(y; π_r), averaged over the targets. Here the targets are the candidate situations themselves (drawn like the
situations the station plans for), and π_r is, per posterior draw, the best of the plans that posterior draws
make for r. On S equally weighted draws with P(y = 1 | draw s) = ℓ_s::

    P(y = 1, π_r = p) = (1/S) Σ_{s: π_r(s) = p} ℓ_s,     I(y; π_r) = Σ_{y, p} P(y, p) log₂ P(y, p) / (P(y) P(p)).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from swarm_alloc.learning.estimators.base import Floats, Ints


def plan_worths(sample: Floats, plans: Sequence[Sequence[Ints]]) -> list[Floats]:
    """Per target situation, (S, P): the worth c̃ · x̃ of each of its P (m, n) ``plans`` (the reduced plan, up to the
    situation's constant) for each direction of ``sample`` (S, d); a draw's best plan there is the row's argmax."""
    worths = []
    for distinct in plans:
        reduced = np.array([x[1:, 1:].ravel() for x in distinct], dtype=np.float64)  # (P, d)
        worths.append(sample @ reduced.T)
    return worths


def predictive_bits(likelihood: Floats, labels: Sequence[Ints]) -> Floats:
    """(Q,) bits: for Q yes/no questions, the mean over the targets of I(y; π_r) (module docstring).

    ``likelihood`` (Q, S): P(yes | draw s) for S equally weighted posterior draws; ``labels``: per target, (S,)
    the index of each draw's best plan there."""
    q, s = likelihood.shape
    if not labels or s == 0:
        return np.zeros(q)
    blocks = []
    for label in labels:
        _, index = np.unique(label, return_inverse=True)
        onehot = np.zeros((s, int(index.max()) + 1))
        onehot[np.arange(s), index] = 1.0
        blocks.append(onehot)
    member = np.concatenate(blocks, axis=1)  # (S, Σ plans): draw s makes plan p its best at p's target
    p_plan = member.mean(axis=0)[None, :]
    p_yes_plan = likelihood @ member / s
    p_no_plan = np.maximum(p_plan - p_yes_plan, 0.0)
    p_yes = likelihood.mean(axis=1, keepdims=True)
    bits = _plogq(p_yes_plan, p_yes * p_plan) + _plogq(p_no_plan, (1.0 - p_yes) * p_plan)
    out: Floats = bits.sum(axis=1) / len(labels)
    return out


def _plogq(p: Floats, q: Floats) -> Floats:
    """p log₂(p / q) elementwise, 0 where p = 0."""
    out = np.zeros_like(p)
    some = p > 0.0
    out[some] = p[some] * np.log2(p[some] / np.maximum(q[some], 1e-300))
    return out
