"""Comparisons of two plans for one situation (DESIGN §5): checking the plans, and the pair nearest a coin toss."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators.base import Floats, Ints, check_plan


def feasible_plan(m: int, n: int, name: str, plan: ArrayLike, supply: Ints, demand: Ints) -> Ints:
    """A checked (m, n) plan whose rows and columns sum to the situation's supply and demand."""
    x = check_plan(m, n, plan)
    if not (np.array_equal(x.sum(axis=1), supply) and np.array_equal(x.sum(axis=0), demand)):
        raise InvalidProblemError(f"{name}: expected a plan with row sums = supply and column sums = demand")
    return x


def coin_toss_pair(sample: Floats, plans: Sequence[Sequence[Ints]]) -> tuple[int, Ints, Ints] | None:
    """(candidate index, plan A, plan B): among each candidate's distinct plans, the pair whose answer "A is worth
    more than B" has a share of the equally weighted directions ``sample`` (S, d) nearest to one half; None if
    no candidate has two plans."""
    best: tuple[float, int, Ints, Ints] | None = None
    for k, distinct in enumerate(plans):
        if len(distinct) < 2:
            continue
        reduced = np.array([x[1:, 1:].ravel() for x in distinct], dtype=np.float64)  # (P, d)
        worth = sample @ reduced.T  # (S, P): L(X) up to the situation's constant
        share = (worth[:, :, None] > worth[:, None, :]).mean(axis=0)  # (P, P)
        gap = np.abs(share - 0.5)
        gap[np.tril_indices(len(distinct))] = np.inf
        i, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
        if best is None or gap[i, j] < best[0]:
            best = (float(gap[i, j]), k, distinct[int(i)], distinct[int(j)])
    return None if best is None else best[1:]
