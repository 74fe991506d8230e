"""The supervisor's audit flags careless and corrupt operators and rarely an honest one."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.audit import Audit, audit_power, audit_ratings
from swarm_alloc.learning.protocol import situations, true_matrix
from swarm_alloc.learning.simulated_operator import SimulatedOperator
from swarm_alloc.tp import solve_transport


def stream(seed: int, count: int) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    rng = np.random.default_rng(seed)
    target = true_matrix(rng, 3, 4)
    other = true_matrix(rng, 3, 4)
    plans = []
    for t, (a, b) in enumerate(situations(rng, 3, 4, count)):
        plans.append((a, b, solve_transport(target if t % 2 else other, a, b).flows))
    return target, plans


def test_corrupt_operator_is_flagged_quickly_and_honest_one_not() -> None:
    target, plans = stream(0, 40)
    honest = SimulatedOperator(target, error=0.1, seed=1)
    honest_ratings = [bool(honest.rate(a, b, x)) for a, b, x in plans]
    ok = audit_ratings(target, [(a, b, x, r) for (a, b, x), r in zip(plans, honest_ratings, strict=True)])
    assert not ok.flagged and ok.disagreement_rate < 0.25
    bad = audit_ratings(target, [(a, b, x, not r) for (a, b, x), r in zip(plans, honest_ratings, strict=True)])
    assert bad.flagged and bad.at is not None and bad.at <= 8


def test_corruption_starting_late_is_still_caught() -> None:
    target, plans = stream(3, 60)
    judge = SimulatedOperator(target)
    audit = Audit(target)
    for t, (a, b, x) in enumerate(plans):
        truthful = judge.acceptable(a, b, x)
        audit.add(a, b, x, truthful if t < 40 else not truthful)
    verdict = audit.verdict()
    assert verdict.flagged and verdict.at is not None and 40 < verdict.at <= 48


def test_measured_power() -> None:
    power = audit_power(3, 4, within=(10, 40), trials=40, seed=5)
    assert power["corrupt"][10] >= 0.95
    assert power["careless"][40] >= 0.9
    assert power["honest"][40] <= 0.1
    assert power["careless"][10] <= power["careless"][40]


def test_rejects_bad_rates() -> None:
    with pytest.raises(InvalidProblemError):
        Audit(np.ones((2, 3)), honest_error=0.4, suspect_error=0.3)
    with pytest.raises(InvalidProblemError):
        audit_power(2, 3, within=(0,))
