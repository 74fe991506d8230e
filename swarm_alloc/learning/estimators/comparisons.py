"""Comparisons of two plans for one situation (DESIGN §5): checking the plans, and the pair whose answer tells most."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators.base import Floats, Ints, check_plan
from swarm_alloc.learning.estimators.predictive_gain import plan_worths, predictive_bits

#: the plans of one candidate situation paired for a comparison: those most often best under the posterior draws
#: (28 pairs at most)
PAIR_PLANS = 8


def feasible_plan(m: int, n: int, name: str, plan: ArrayLike, supply: Ints, demand: Ints) -> Ints:
    """A checked (m, n) plan whose rows and columns sum to the situation's supply and demand."""
    x = check_plan(m, n, plan)
    if not (np.array_equal(x.sum(axis=1), supply) and np.array_equal(x.sum(axis=0), demand)):
        raise InvalidProblemError(f"{name}: expected a plan with row sums = supply and column sums = demand")
    return x


def plan_gap(x: Ints, y: Ints) -> Floats:
    """x̃ − ỹ (d,) of two plans of one situation: a comparison's half-space normal (their rows and columns agree, so
    the cells off the first row and column decide)."""
    out: Floats = (x[1:, 1:] - y[1:, 1:]).astype(np.float64).ravel()
    return out


def most_telling_pair(
    sample: Floats, plans: Sequence[Sequence[Ints]], flip: float, predictive: bool = True
) -> tuple[int, Ints, Ints] | None:
    """(candidate index, plan A, plan B): among each candidate's distinct plans, the pair whose answer "A is worth
    more than B" (flipped at rate ``flip``) tells most about the best plans of all the candidates
    (:func:`~swarm_alloc.learning.estimators.predictive_gain.predictive_bits`, on the equally weighted directions
    ``sample`` (S, d)); the pair nearest a coin toss when no answer tells anything about them, or when not
    ``predictive``. Pairs are formed among each candidate's :data:`PAIR_PLANS` plans most often best. None if no
    candidate has two plans."""
    worths = plan_worths(sample, plans)
    labels = [worth.argmax(axis=1) for worth in worths]  # per candidate, each draw's best plan there
    queries: list[tuple[int, int, int]] = []
    prefer: list[NDArray[np.bool_]] = []
    for k, (distinct, worth) in enumerate(zip(plans, worths, strict=True)):
        if len(distinct) < 2:
            continue
        often = np.argsort(-np.bincount(labels[k], minlength=len(distinct)), kind="stable")[:PAIR_PLANS]
        for i, j in itertools.combinations(np.sort(often), 2):
            queries.append((k, int(i), int(j)))
            prefer.append(worth[:, i] > worth[:, j])
    if not queries:
        return None
    a_better = np.array(prefer)  # (Q, S)
    score = predictive_bits(np.where(a_better, 1.0 - flip, flip), labels) if predictive else np.zeros(len(queries))
    if not score.max() > 0.0:
        score = -np.abs(a_better.mean(axis=1) - 0.5)  # multiples of 1/S: ties go to the first pair
    k, i, j = queries[int(np.argmax(score))]
    return k, plans[k][i], plans[k][j]
