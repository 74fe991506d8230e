"""The adaptive loop: both modes learn, lost ratings leave a stale model and repeat the experiment."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators import make_estimator
from swarm_alloc.learning.protocol import true_matrix
from swarm_alloc.learning.scores import held_out_situations
from swarm_alloc.learning.simulated_operator import SimulatedOperator
from swarm_alloc.planning.adaptive_loop import AdaptiveLoop, fit_to_situation


def make_loop(mode: str, seed: int = 0, **options: float) -> AdaptiveLoop:
    rng = np.random.default_rng(seed)
    true = true_matrix(rng, 2, 3)
    loss = float(options.pop("loss", 0.0))
    operator = SimulatedOperator(true, error=0.05, loss=loss, seed=seed)
    estimator = make_estimator("bayes", 2, 3, seed=seed)
    return AdaptiveLoop(
        estimator,
        operator,
        mode=mode,
        held_out=held_out_situations(2, 3, seed, 60),
        exact_at=[20],
        seed=seed,
        candidates=10,
        **options,
    )


@pytest.mark.parametrize("mode", ["normal", "experiment"])
def test_both_modes_learn_a_2x3_operator(mode: str) -> None:
    loop = make_loop(mode, seed=3)
    records = loop.run(20)
    assert len(records) == 20 and [r.round for r in records] == list(range(1, 21))
    first, last = records[0], records[-1]
    assert first.coincidence is not None and last.coincidence is not None
    assert last.exact is not None and last.exact.coincidence >= 0.9
    assert last.angle is not None and last.angle < 45
    for r in records:
        assert (r.plan.sum(axis=1) == r.perceived[0]).all() and (r.plan.sum(axis=0) == r.perceived[1]).all()


def test_lost_ratings_keep_the_estimate_and_repeat_the_experiment() -> None:
    loop = make_loop("experiment", seed=1, loss=0.6, stale_after=2, max_repeats=2)
    records = loop.run(30)
    for before, after in itertools.pairwise(records):
        if after.rating is None:
            assert np.array_equal(after.estimate, before.estimate)
            assert after.rounds_since_rating == before.rounds_since_rating + 1
    lost = [r for r in records if r.rating is None]
    assert lost, "with 60 % loss some ratings must be lost"
    assert any(r.stale for r in records)
    repeats = [r for r in records if r.repeated]
    assert repeats
    for k, r in enumerate(records[1:], 1):
        if r.repeated:
            assert records[k - 1].rating is None
            assert np.array_equal(r.plan, records[k - 1].plan)
    # never more than max_repeats shows of one unanswered experiment in a row
    run = 0
    for r in records:
        run = run + 1 if r.repeated else 0
        assert run <= 2


def test_perception_noise_plans_on_what_the_station_sees() -> None:
    loop = make_loop("normal", seed=2, perception_noise=1.5)
    records = loop.run(15)
    assert any(not np.array_equal(r.perceived[0], r.supply) for r in records)
    for r in records:
        assert (r.executed.sum(axis=1) == r.supply).all() and (r.executed.sum(axis=0) == r.demand).all()


def test_unit_loss_removes_planned_units() -> None:
    loop = make_loop("normal", seed=4, unit_loss=0.3)
    records = loop.run(10)
    assert all((r.executed <= r.plan).all() for r in records)
    assert sum(int(r.plan.sum() - r.executed.sum()) for r in records) > 0


def test_fit_to_situation_keeps_planned_cells() -> None:
    plan = np.array([[3, 0, 1], [0, 2, 0]])
    fitted = fit_to_situation(plan, np.array([4, 3]), np.array([3, 3, 1]))
    assert (fitted.sum(axis=1) == [4, 3]).all() and (fitted.sum(axis=0) == [3, 3, 1]).all()
    assert np.minimum(fitted, plan).sum() >= 5


def test_rejects_a_mismatched_operator_and_unknown_mode() -> None:
    est = make_estimator("seed", 2, 3)
    with pytest.raises(InvalidProblemError, match="operator"):
        AdaptiveLoop(est, SimulatedOperator(np.ones((3, 3))))
    with pytest.raises(InvalidProblemError, match="mode"):
        AdaptiveLoop(est, SimulatedOperator(np.ones((2, 3))), mode="dream")
