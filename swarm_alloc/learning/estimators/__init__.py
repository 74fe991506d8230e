"""Inverse-TP estimators behind one protocol, built by name.

    make_estimator("seed", m, n, prior=C0, seed=1)     # eq. (14) of the seed paper (SeedEstimator)
    make_estimator("bayes", m, n, prior=C0, seed=1)    # the posterior learner (BayesEstimator)
    make_estimator("gaussian", m, n, seed=1)           # a Gaussian belief, for comparisons in high dimension

All need m, n ≥ 2; with one class or one drone there is nothing to learn, and the station plans with
``fixed.FixedEstimator`` (the prior, kept).

Every estimator has ``observe(supply, demand, plan, good)``, ``matrix()``, ``direction()``,
``choose(candidates) -> (index, plan)`` and ``state()``; :func:`restore` rebuilds one from its state exactly.
"""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators.base import Estimator
from swarm_alloc.learning.estimators.bayes import BayesEstimator
from swarm_alloc.learning.estimators.gaussian import GaussianEstimator
from swarm_alloc.learning.estimators.seed import SeedEstimator

#: estimator name → class; "posterior" is an alias of "bayes"
ESTIMATORS: dict[str, type[SeedEstimator] | type[BayesEstimator] | type[GaussianEstimator]] = {
    "seed": SeedEstimator,
    "bayes": BayesEstimator,
    "posterior": BayesEstimator,
    "gaussian": GaussianEstimator,
}


def make_estimator(
    name: str, m: int, n: int, *, prior: ArrayLike | None = None, seed: int = 0, **options: Any
) -> Estimator:
    """Build the estimator ``name`` for m task classes × n drones; ``options`` go to its class."""
    cls = ESTIMATORS.get(name)
    if cls is None:
        raise InvalidProblemError(f"estimator: expected one of {', '.join(ESTIMATORS)}, got {name!r}")
    try:
        return cls(m, n, prior=prior, seed=seed, **options)
    except TypeError as error:
        raise InvalidProblemError(f"estimator {name!r}: {error}") from error


def restore(state: dict[str, Any]) -> Estimator:
    """The estimator a ``state()`` dict describes (by its ``"name"``)."""
    name = state.get("name") if isinstance(state, dict) else None
    cls = ESTIMATORS.get(str(name))
    if cls is None:
        raise InvalidProblemError(f"state.name: expected one of {', '.join(ESTIMATORS)}, got {name!r}")
    return cls.from_state(state)


__all__ = [
    "ESTIMATORS", "BayesEstimator", "Estimator", "GaussianEstimator", "SeedEstimator", "make_estimator", "restore",
]
