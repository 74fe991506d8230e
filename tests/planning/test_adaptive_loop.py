"""The adaptive loop: both modes learn, lost ratings leave a stale model and repeat the experiment; comparisons and
corrections reach the estimator (a small stand-in learner here) and teach it."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators import make_estimator
from swarm_alloc.learning.protocol import true_matrix
from swarm_alloc.learning.scores import held_out_situations
from swarm_alloc.learning.simulated_operator import SimulatedOperator
from swarm_alloc.planning.adaptive_loop import AdaptiveLoop, fit_to_situation, unsupported
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import matrix_from_reduced


class HalfSpaces:
    """A stand-in comparison learner: particles on the sphere, down-weighted outside each answer's half-space
    c̃ · (x̃_preferred − x̃_other) > 0 (a correction: the operator's plan preferred to the shown one)."""

    name = "half-spaces"

    def __init__(self, m: int, n: int, seed: int = 0, particles: int = 3000) -> None:
        self.m, self.n = m, n
        self.rng = np.random.default_rng(seed)
        p = self.rng.normal(size=(particles, (m - 1) * (n - 1)))
        self.particles = p / np.linalg.norm(p, axis=1, keepdims=True)
        self.weights = np.full(particles, 1.0 / particles)
        self.calls: list[str] = []

    def _cut(self, preferred: ArrayLike, other: ArrayLike) -> None:
        diff = (np.asarray(preferred) - np.asarray(other))[1:, 1:].ravel().astype(np.float64)
        self.weights *= np.where(self.particles @ diff > 0, 0.9, 0.1) if diff.any() else 1.0
        self.weights /= self.weights.sum()

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None:
        self.calls.append("rating")

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike, other: ArrayLike) -> None:
        self.calls.append("comparison")
        self._cut(preferred, other)

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike, corrected: ArrayLike) -> None:
        self.calls.append("correction")
        self._cut(corrected, shown)

    def direction(self) -> np.ndarray:
        v = self.weights @ self.particles
        out: np.ndarray = v / np.linalg.norm(v)
        return out

    def matrix(self) -> np.ndarray:
        return matrix_from_reduced(self.direction(), self.m, self.n)

    def choose(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, np.ndarray]:
        a, b = candidates[0]
        return 0, solve_transport(self.matrix(), a, b).flows

    def choose_comparison(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Any, Any]:
        plans = []
        for k, (a, b) in enumerate(candidates):
            i, j = self.rng.choice(len(self.weights), size=2, p=self.weights)
            values = [matrix_from_reduced(self.particles[t], self.m, self.n) for t in (i, j)]
            plans = [solve_transport(v, a, b).flows for v in values]
            if not np.array_equal(*plans):
                return k, plans[0], plans[1]
        return len(candidates) - 1, plans[0], plans[1]

    def state(self) -> dict[str, Any]:
        return {}


def stand_in_loop(answer: str, seed: int = 0, mode: str = "experiment", **options: Any) -> AdaptiveLoop:
    rng = np.random.default_rng(seed)
    true = true_matrix(rng, 3, 4)
    operator = SimulatedOperator(true, error=0.05, loss=float(options.pop("loss", 0.0)), seed=seed)
    return AdaptiveLoop(
        HalfSpaces(3, 4, seed),  # type: ignore[arg-type]
        operator,
        mode=mode,
        answer=answer,
        held_out=held_out_situations(3, 4, seed, 60),
        exact_at=[1, 30],
        seed=seed,
        candidates=10,
        **options,
    )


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


@pytest.mark.parametrize("mode", ["normal", "experiment"])
def test_comparisons_reach_the_estimator_and_teach_it(mode: str) -> None:
    loop = stand_in_loop("comparison", seed=1, mode=mode)
    records = loop.run(30)
    est = loop.estimator
    # a round whose two plans would be equal (the learner is sure) asks for a rating instead
    assert isinstance(est, HalfSpaces) and est.calls == [r.answer for r in records]
    compared = [r for r in records if r.answer == "comparison"]
    assert len(compared) >= 15 and loop.operator.comparisons == len(compared)
    assert loop.operator.ratings == 30 - len(compared)
    first, last = records[0].exact, records[-1].exact
    assert first is not None and last is not None and last.regret < 0.5 * first.regret
    for r in compared:
        assert r.rating is None and r.other is not None and r.preferred_first is not None
        assert not np.array_equal(r.plan, r.other)
        a, b = r.perceived
        for plan in (r.plan, r.other):
            assert (plan.sum(axis=1) == a).all() and (plan.sum(axis=0) == b).all()
        flown = r.plan if r.preferred_first else r.other
        assert np.array_equal(r.executed, fit_to_situation(flown, r.supply, r.demand))


def test_bad_ratings_come_back_corrected_and_the_correction_is_learned() -> None:
    loop = stand_in_loop("correction", seed=2, mode="normal")
    records = loop.run(30)
    est = loop.estimator
    assert isinstance(est, HalfSpaces)
    bad = [r for r in records if r.rating is False]
    assert bad, "a fresh learner's plans must be rated bad sometimes"
    # a good plan rated bad (type II) comes back unchanged: nothing to learn from it
    changed = [r for r in bad if r.corrected is not None and not np.array_equal(r.corrected, r.plan)]
    assert est.calls.count("correction") == len(changed) > 0 and est.calls.count("rating") == 30 - len(bad)
    for r in records:
        if r.rating is False:
            assert r.corrected is not None
            best = loop.operator.best_plan(r.supply, r.demand)
            assert (r.corrected.sum(axis=1) == r.supply).all() and (r.corrected.sum(axis=0) == r.demand).all()
            assert np.isclose((loop.operator.true_matrix * r.corrected).sum(), (loop.operator.true_matrix * best).sum())
        else:
            assert r.corrected is None
    assert loop.operator.ratings == 30 and loop.operator.corrections == len(bad)
    first, last = records[0].exact, records[-1].exact
    assert first is not None and last is not None and last.regret < 0.5 * first.regret


def test_lost_comparisons_are_asked_again_and_teach_nothing() -> None:
    loop = stand_in_loop("comparison", seed=1, loss=0.5, max_repeats=2, stale_after=2)
    records = loop.run(30)
    est = loop.estimator
    assert isinstance(est, HalfSpaces)
    answered = [r for r in records if r.preferred_first is not None]
    assert len(est.calls) == len(answered) < 30
    for before, after in itertools.pairwise(records):
        if after.repeated:
            assert before.preferred_first is None
            assert np.array_equal(after.plan, before.plan) and np.array_equal(after.other, before.other)
        if after.preferred_first is None:
            assert np.array_equal(after.estimate, before.estimate)
            assert after.rounds_since_rating == before.rounds_since_rating + 1
    assert any(r.repeated for r in records) and any(r.stale for r in records)


class RatingsOnly:
    """An estimator with the rating methods only."""

    name = "ratings-only"
    m, n = 2, 3

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None: ...

    def matrix(self) -> np.ndarray:
        return np.ones((2, 3))

    def direction(self) -> np.ndarray:
        return np.ones(2) / np.sqrt(2)

    def choose(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, np.ndarray]:
        a, b = candidates[0]
        return 0, solve_transport(self.matrix(), a, b).flows

    def state(self) -> dict[str, Any]:
        return {}


def test_an_estimator_without_comparisons_is_refused_with_the_reason() -> None:
    plain = RatingsOnly()
    reason = unsupported(plain, "comparison")
    assert reason is not None and "ratings-only has no choose_comparison" in reason
    assert "observe_correction" in (unsupported(plain, "correction") or "")
    assert unsupported(HalfSpaces(2, 3), "comparison") is None and unsupported(plain, "rating") is None
    with pytest.raises(InvalidProblemError, match="cannot take comparisons"):
        AdaptiveLoop(plain, SimulatedOperator(np.ones((2, 3))), answer="comparison")  # type: ignore[arg-type]
    with pytest.raises(InvalidProblemError, match="answer"):
        AdaptiveLoop(make_estimator("seed", 2, 3), SimulatedOperator(np.ones((2, 3))), answer="gesture")


@pytest.mark.parametrize("answer", ["comparison", "correction"])
def test_the_real_posterior_learner_takes_comparisons_and_corrections(answer: str) -> None:
    rng = np.random.default_rng(4)
    true = true_matrix(rng, 3, 4)
    loop = AdaptiveLoop(make_estimator("bayes", 3, 4, seed=4), SimulatedOperator(true, error=0.05, seed=4),
                        answer=answer, held_out=held_out_situations(3, 4, 4, 60), exact_at=[1, 25], seed=4,
                        candidates=10)
    records = loop.run(25)
    first, last = records[0].exact, records[-1].exact
    assert first is not None and last is not None and last.regret < 0.5 * first.regret
    assert all(r.answered for r in records)
