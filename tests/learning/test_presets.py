"""Preset models: the bank picks the earlier preference the answers come from, picks none when none fits, sees the
operator come back to one, and its acceptability test agrees with the TP's optimality certificate."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from swarm_alloc.errors import InvalidArgumentError, InvalidProblemError
from swarm_alloc.learning.estimators import make_estimator
from swarm_alloc.learning.presets import (
    CHANCE_DIRECTIONS,
    Comparison,
    Preset,
    PresetBank,
    Rating,
    acceptable,
    from_records,
    replay,
)
from swarm_alloc.learning.protocol import situation, true_matrix
from swarm_alloc.learning.simulated_operator import SimulatedOperator
from swarm_alloc.planning.whole_decision import extend_matrix, extend_plan, whole_plan
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import CertificateStack, reduced_batch

M, N = 3, 4


def _presets(rng: np.random.Generator, count: int = 6, m: int = M, n: int = N) -> list[Preset]:
    return [Preset(f"op · demo · session {k}", true_matrix(rng, m, n), answers=40 + k, key=k) for k in range(count)]


def _answers(rng: np.random.Generator, truth: np.ndarray, count: int, *, estimate: np.ndarray | None,
             spread: float = 1.0, error: float = 0.0, seed: int = 0) -> list[Rating]:
    """Ratings by a simulated operator holding ``truth`` of plans made from truth + N(0, spread²) (about half of
    them acceptable at 3 × 4), each made "with" ``estimate`` (the live learner's matrix at the time)."""
    operator = SimulatedOperator(truth, error=error, seed=seed)
    m, n = truth.shape
    out = []
    for _ in range(count):
        a, b = situation(rng, m, n)
        plan = solve_transport(truth + rng.normal(0.0, spread, truth.shape), a, b).flows
        good = operator.rate(a, b, plan)
        assert good is not None
        out.append(Rating(a, b, plan, good, estimate=estimate))
    return out


# -- the acceptability test ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("m", "n"), [(2, 3), (3, 4), (4, 10), (5, 3), (6, 2)])
def test_acceptability_agrees_with_the_optimality_certificate(m: int, n: int) -> None:
    rng = np.random.default_rng([m, n])
    values = rng.uniform(0.0, 10.0, size=(12, m, n))
    plans = []
    for k in range(30):
        a, b = situation(rng, m, n)
        if k % 5 == 0:  # degenerate: a class with no work, a drone with no capacity
            a[1] += a[0]
            a[0] = 0
            j = int(np.argmin(b))
            b[int(np.argmax(b))] += b[j]
            b[j] = 0
        source = values[k % 12] if k % 3 == 0 else values[k % 12] + rng.normal(0.0, 2.0, (m, n))
        plans.append(solve_transport(source, a, b).flows)
    x = np.stack(plans)
    reduced = reduced_batch(values)
    directions = reduced / np.linalg.norm(reduced, axis=1, keepdims=True)
    scaled = values / np.linalg.norm(reduced, axis=1)[:, None, None]
    for tau in (0.0, 0.02, 0.1):
        expected = CertificateStack(list(x)).optimal(directions, tau)
        got = acceptable(scaled[None], x[:, None], tolerance=tau)
        np.testing.assert_array_equal(got, expected)
        assert expected.any() and not expected.all()


def test_acceptability_ignores_row_and_column_shifts_and_scale() -> None:
    rng = np.random.default_rng(2)
    c = true_matrix(rng, 4, 5)
    plans = np.stack([solve_transport(c + rng.normal(0, 1.5, c.shape), *situation(rng, 4, 5)).flows
                      for _ in range(40)])
    shifted = 3.0 * (c + rng.normal(size=(4, 1)) + rng.normal(size=(1, 5)))
    np.testing.assert_array_equal(acceptable(c, plans), acceptable(shifted, plans))
    assert acceptable(np.zeros((4, 5)), plans).all()  # no preference: every plan is optimal


def test_whole_decisions_are_judged_on_the_extended_problem() -> None:
    rng = np.random.default_rng(5)
    c = true_matrix(rng, M, N) - 4.0  # some work is worth less than nothing: left undone
    bank = PresetBank([Preset("p", c), Preset("q", true_matrix(rng, M, N))], whole_decision=True)
    ratings = []
    for _ in range(20):
        a, b = rng.integers(0, 6, size=M), rng.integers(0, 6, size=N)
        ratings.append(Rating(a, b, whole_plan(c, a, b), True, estimate=c))
        other = whole_plan(c + rng.normal(0, 3.0, c.shape), a, b)
        expected = bool(CertificateStack([extend_plan(other, a, b)]).optimal(
            reduced_batch(extend_matrix(c)[None])[0])[0, 0])
        ratings.append(Rating(a, b, other, expected, estimate=c))
    fit = bank.fit(ratings)
    assert fit.preset_misfits[0] == 0 and fit.live_misfits == 0
    assert fit.preset_misfits[1] > 0


# -- picking a preset at the start --------------------------------------------------------------------------


def test_the_bank_picks_the_preset_the_answers_come_from() -> None:
    rng = np.random.default_rng(11)
    presets = _presets(rng)
    prior = true_matrix(rng, M, N)  # the session starts from a prior that is not the operator's
    answers = _answers(rng, presets[2].matrix, 20, estimate=prior, error=0.05, seed=3)
    bank = PresetBank(presets)
    verdicts = [bank.at_start(answers[:k], live=prior) for k in range(len(answers) + 1)]
    assert verdicts[: bank.first_answers] == [None] * bank.first_answers  # too early to say
    k, switch = next((k, v) for k, v in enumerate(verdicts) if v is not None)
    assert switch.index == 2 and switch.preset is presets[2] and switch.reason == "start"
    assert switch.evidence_nats >= bank.bar_nats and switch.margin_nats > 0
    assert (switch.first, switch.count) == (0, k)
    assert presets[2].label in switch.message and "nats" in switch.message and "\n" not in switch.message
    assert list(switch.answers_in(answers)) == answers[:k]
    assert all(v.index == 2 for v in verdicts[k:] if v is not None)


def test_the_bank_picks_none_when_no_preset_fits() -> None:
    rng = np.random.default_rng(12)
    presets = _presets(rng)
    truth = true_matrix(rng, M, N)  # a preference none of the presets holds
    live = truth + rng.normal(0.0, 0.3, truth.shape)  # a live learner that is doing fine
    answers = _answers(rng, truth, 40, estimate=live, error=0.05, seed=4)
    bank = PresetBank(presets)
    assert bank.at_start(answers, live=live) is None
    assert all(bank.returned(answers[:k], live=live) is None for k in range(len(answers) + 1))


def test_bad_answers_alone_point_to_no_preset() -> None:
    """Every plan of a wrong prior rated bad: each preset that rejects those plans "explains" them, and so does
    the null model (nothing shown is acceptable) — no switch on that."""
    rng = np.random.default_rng(13)
    presets = _presets(rng)
    prior = true_matrix(rng, M, N)
    operator = SimulatedOperator(presets[2].matrix)
    answers = []
    while len(answers) < 10:
        a, b = situation(rng, M, N)
        plan = solve_transport(prior, a, b).flows
        if not operator.acceptable(a, b, plan):
            answers.append(Rating(a, b, plan, False, estimate=prior))
    bank = PresetBank(presets)
    fit = bank.fit(answers)
    assert fit.live_misfits == 10 and fit.null_misfits == 0
    assert bank.at_start(answers) is None


def test_a_preset_that_fits_by_luck_does_not_beat_chance() -> None:
    """In few dimensions a preset often fits a dozen answers by luck, better than a poor live learner; a random
    preference would fit them about as well, so the chance baseline keeps the bank from switching."""
    lucky = {0: 0, CHANCE_DIRECTIONS: 0}
    for seed in range(40):
        rng = np.random.default_rng(seed)
        presets = _presets(rng, 6)
        truth, live = true_matrix(rng, M, N), true_matrix(rng, M, N)
        answers = _answers(rng, truth, 12, estimate=live, seed=seed)
        for chance in lucky:
            lucky[chance] += PresetBank(presets, chance=chance).at_start(answers) is not None
    assert lucky[0] > 0 and lucky[CHANCE_DIRECTIONS] == 0, lucky


def test_comparisons_count_as_evidence() -> None:
    rng = np.random.default_rng(14)
    presets = _presets(rng)
    truth, prior = presets[4].matrix, true_matrix(rng, M, N)
    answers: list[Rating | Comparison] = []
    for _ in range(10):
        a, b = situation(rng, M, N)
        x, y = (solve_transport(truth + rng.normal(0, 2.0, truth.shape), a, b).flows for _ in range(2))
        if (truth * x).sum() < (truth * y).sum():
            x, y = y, x
        answers.append(Comparison(a, b, x, y, estimate=prior))
    switch = PresetBank(presets).at_start(answers)
    assert switch is not None and switch.index == 4


# -- coming back to a preset --------------------------------------------------------------------------------


def test_the_bank_sees_the_operator_come_back_to_a_preset_and_not_before() -> None:
    rng = np.random.default_rng(21)
    presets = _presets(rng)
    bank = PresetBank(presets)
    old, new = presets[1].matrix, true_matrix(rng, M, N)
    # the session learned `old` (live ≈ old), the operator moved to `new` and the live learner followed; now the
    # operator is back to `old` while the live learner still holds `new`
    answers = (_answers(rng, old, 20, estimate=old + rng.normal(0, 0.2, old.shape), seed=1)
               + _answers(rng, new, 30, estimate=new + rng.normal(0, 0.2, new.shape), seed=2)
               + _answers(rng, old, 20, estimate=new, seed=3))
    live = new
    verdicts = [bank.returned(answers[:k], live=live) for k in range(len(answers) + 1)]
    fired = [k for k, v in enumerate(verdicts) if v is not None]
    assert fired and 50 < fired[0] <= 70, fired  # in the third phase, once the window holds enough of it
    switch = verdicts[fired[0]]
    assert switch is not None and switch.index == 1 and switch.reason == "return"
    assert switch.first + switch.count == fired[0] and switch.count <= bank.window
    assert "back" in switch.message
    # after the switch the live learner restarted from the preset: the answers since are planned with it, and
    # the window starts at the switch, so it does not fire again
    after = [Rating(r.supply, r.demand, r.plan, r.good, estimate=old) for r in answers[fired[0]:]]
    assert bank.returned([*answers[: fired[0]], *after], live=old, since=fired[0]) is None


def test_a_switch_restarts_the_estimator_from_the_preset_and_replays_the_window() -> None:
    rng = np.random.default_rng(22)
    presets = _presets(rng)
    answers = _answers(rng, presets[3].matrix, 10, estimate=true_matrix(rng, M, N), seed=5)
    switch = PresetBank(presets).at_start(answers)
    assert switch is not None and switch.index == 3
    fresh = make_estimator("seed", M, N, prior=switch.preset.matrix, seed=1)
    assert replay(fresh, switch.answers_in(answers)) == switch.count
    by_hand = make_estimator("seed", M, N, prior=presets[3].matrix, seed=1)
    for r in answers[: switch.count]:
        by_hand.observe(r.supply, r.demand, r.plan, r.good)
    assert fresh.state() == by_hand.state()


# -- the bank's behaviour as a component --------------------------------------------------------------------


def test_the_bank_is_deterministic_and_its_memo_changes_nothing() -> None:
    rng = np.random.default_rng(31)
    presets = _presets(rng, 20, 4, 10)
    answers = _answers(rng, presets[7].matrix, 50, estimate=None, spread=0.5, error=0.1, seed=6)
    live = true_matrix(rng, 4, 10)
    warm = PresetBank(presets)
    first = warm.fit(answers, live)
    again = warm.fit(answers, live)
    cold = PresetBank(presets).fit(answers[::-1], live)
    np.testing.assert_array_equal(first.presets, again.presets)
    np.testing.assert_allclose(first.presets, cold.presets, rtol=1e-12)  # the same, summed in another order
    assert int(np.argmax(first.presets)) == 7
    assert first.live == again.live and first.live == pytest.approx(cold.live, rel=1e-12)


def test_an_empty_bank_never_switches() -> None:
    rng = np.random.default_rng(32)
    answers = _answers(rng, true_matrix(rng, M, N), 10, estimate=None)
    bank = PresetBank([])
    assert bank.at_start(answers) is None and bank.returned(answers) is None
    with pytest.raises(InvalidProblemError, match="none to score"):
        bank.fit(answers)


def test_the_bar_grows_with_the_number_of_presets() -> None:
    rng = np.random.default_rng(33)
    assert PresetBank(_presets(rng, 1)).bar_nats == pytest.approx(3.0)
    assert PresetBank(_presets(rng, 20)).bar_nats == pytest.approx(3.0 + math.log(20))


@dataclass
class _Record:
    plan_id: int
    answer: str
    supply: list[int]
    demand: list[int]
    flows: list[list[int]]


def test_stored_ratings_become_answers_and_skips_teach_nothing() -> None:
    flows = [[1, 0], [0, 1]]
    records = [_Record(1, "good", [1, 1], [1, 1], flows), _Record(2, "skip", [1, 1], [1, 1], flows),
               _Record(3, "bad", [1, 1], [1, 1], flows), _Record(4, "lost", [1, 1], [1, 1], flows)]
    got = from_records(records, {1: np.eye(2)})
    assert [r.good for r in got] == [True, False]
    assert got[0].estimate is not None and got[1].estimate is None


@pytest.mark.parametrize(
    ("build", "says"),
    [
        (lambda p: PresetBank(p, error=0.5), "error: expected a flip rate"),
        (lambda p: PresetBank(p, error=0.0), "error: expected a flip rate"),
        (lambda p: PresetBank(p, tolerance=-1.0), "tolerance"),
        (lambda p: PresetBank(p, threshold_nats=math.nan), "threshold_nats"),
        (lambda p: PresetBank(p, first_answers=0), "first_answers"),
        (lambda p: PresetBank(p, window=3), "window: expected an integer ≥ first_answers"),
        (lambda p: PresetBank(p, chance=-1), "chance: expected a number of random directions"),
    ],
)
def test_bad_settings_are_one_clear_error(build: object, says: str) -> None:
    presets = _presets(np.random.default_rng(41), 2)
    with pytest.raises(InvalidArgumentError, match=says):
        build(presets)  # type: ignore[operator]


def test_bad_presets_and_answers_are_one_clear_error() -> None:
    rng = np.random.default_rng(42)
    presets = _presets(rng, 2)
    with pytest.raises(InvalidProblemError, match="one shape"):
        PresetBank([*presets, Preset("big", true_matrix(rng, 4, 4))])
    with pytest.raises(InvalidProblemError, match="reduced vector is zero"):
        PresetBank([Preset("flat", np.ones((M, N)) + np.arange(N))])
    with pytest.raises(InvalidProblemError, match="finite"):
        Preset("nan", np.full((M, N), np.nan))
    with pytest.raises(InvalidProblemError, match="plan: expected non-negative integer flows"):
        Rating([1, 1, 1], [1, 1, 1, 0], -np.eye(3, 4, dtype=int), True)
    with pytest.raises(InvalidProblemError, match=r"demand: expected shape \(4,\)"):
        Rating([1, 1, 1], [1, 1, 1], np.eye(3, 4, dtype=int), True)
    bank = PresetBank(presets)
    small = Rating([1, 1], [1, 1], np.eye(2, dtype=int), True)
    with pytest.raises(InvalidProblemError, match=r"answers\[0\]: expected plans of shape \(3, 4\)"):
        bank.fit([small])
    blind = Rating([1, 1, 1], [1, 1, 1, 0], np.eye(3, 4, dtype=int), True)
    with pytest.raises(InvalidProblemError, match=r"answers\[0\].estimate"):
        bank.fit([blind])
    with pytest.raises(InvalidArgumentError, match="since"):
        bank.returned([blind], since=-1)


def test_the_live_learner_is_scored_by_its_estimate_or_its_draws_whichever_predicts_better() -> None:
    """With posterior draws, an answer half the draws predict costs ln ½ whatever it is: an experiment's plan
    is a coin toss by design, not a sure prediction gone wrong; the estimate's own verdict counts when better."""
    rng = np.random.default_rng(51)
    c = true_matrix(rng, M, N)
    a, b = situation(rng, M, N)
    plan = solve_transport(c, a, b).flows
    other = true_matrix(rng, M, N)
    assert not acceptable(other, plan)
    bank = PresetBank(_presets(rng, 2), error=0.1)
    draws = np.stack([c, other])
    missed = bank.fit([Rating(a, b, plan, True, estimate=other, draws=draws)])
    assert missed.live == pytest.approx(math.log(0.5)) and missed.live_misfits == 0
    right = bank.fit([Rating(a, b, plan, False, estimate=other, draws=draws)])
    assert right.live == pytest.approx(math.log(0.9)) and right.live_misfits == 0
    sure = bank.fit([Rating(a, b, plan, True, estimate=other)])
    assert sure.live == pytest.approx(math.log(0.1)) and sure.live_misfits == 1
    with pytest.raises(InvalidProblemError, match=r"draws: expected a stack"):
        Rating(a, b, plan, True, estimate=other, draws=other)


def test_a_learner_already_on_the_preset_is_not_switched_to_it() -> None:
    """The learner started from preset 1, the operator holds it: the preset predicts no better than the live
    estimate, however spread the learner's draws."""
    rng = np.random.default_rng(53)
    presets = _presets(rng)
    held = presets[1].matrix
    answers = [Rating(r.supply, r.demand, r.plan, r.good, estimate=held,
                      draws=held + rng.normal(0.0, 3.0, (16, M, N)))
               for r in _answers(rng, held, 40, estimate=None, error=0.05, seed=9)]
    bank = PresetBank(presets)
    assert all(bank.check(answers[:k], since=0) is None for k in range(41))


def test_one_call_per_answer_starts_then_watches_for_a_return() -> None:
    rng = np.random.default_rng(52)
    presets = _presets(rng)
    bank = PresetBank(presets, window=10)
    prior = true_matrix(rng, M, N)
    answers = _answers(rng, presets[5].matrix, 30, estimate=prior, seed=8)
    verdicts = {k: bank.check(answers[:k]) for k in range(31)}
    said = {k: (v.reason, v.first, v.count) for k, v in verdicts.items() if v is not None}
    assert any(k <= 10 for k in said) and any(k > 10 for k in said)
    assert all(said[k] == ("start", 0, k) for k in said if k <= 10)
    assert all(said[k] == ("return", k - 10, 10) for k in said if k > 10)
    assert bank.check(answers, since=30) is None  # just switched: nothing to judge yet
