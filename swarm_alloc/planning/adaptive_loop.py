"""The adaptive loop of the ATP: situation → plan → the operator's answer → the estimator, round after round.

The rounds drive the station's own decision core (:class:`~swarm_alloc.planning.decision.DecisionCore`): the plan
and what is learned from an answer come from the code that flies. One round (:meth:`AdaptiveLoop.step`)::

    normal mode       a situation arrives; the core plans the DTP with the current estimate Ĉ
    experiment mode   ``candidates`` situations are offered; the core's estimator picks one and its plan
    perception        the station plans on the *perceived* situation (true ± ``perception_noise``)
    execution         the executed plan is the shown plan fitted to the true situation (the drones keep to the
                      plan's cells as far as the real work allows), minus units lost with probability ``unit_loss``
    rating            the operator rates the executed plan on the true situation; None = lost on the way
    learning          the core learns the answer for the decision (perceived situation, shown plan) — it cannot
                      know better

Answer kinds (``answer``), one question to the operator per round:

    rating       the operator rates the executed plan good or bad (above)
    comparison   the estimator's ``choose_comparison`` picks, among the candidate situations (one in normal mode),
                 a situation and two plans A, B for it; the operator says which is better (on the situation
                 shown); the estimator learns ``observe_comparison(a, b, preferred, other)``; the preferred plan
                 is the one flown (``executed``)
    correction   the executed plan is rated; a plan rated bad comes back with the operator's own plan for the
                 situation shown, learned with ``observe_correction(a', b', shown, corrected)`` (a lost
                 correction leaves the bad rating, learned as one); a good rating is learned as in ``rating``

Comparisons and corrections go through the decision core (``compare``, ``learn_comparison``,
``learn_correction``).  When the core has no comparison to ask (the estimator's two plans are equal: it is sure of
the candidates' plans), the round asks for a rating of the core's decision for the first candidate instead (its
record says ``answer="rating"``).  An estimator without the methods a kind needs is refused at construction
(:func:`unsupported` says why).

Lost answers.  A lost answer leaves the estimate as it was: the record says how many rounds the model has gone
without an answer (``rounds_since_rating``) and flags it ``stale`` past ``stale_after`` rounds; in experiment
mode the unanswered experiment (rated plan or compared pair) is shown again in the next round (at most
``max_repeats`` times), because it was chosen as the most informative one and nothing was learned from it.

Scores (fast coincidence and angle, :mod:`swarm_alloc.learning.scores`) are taken on held-out situations every
``score_every`` rounds and exactly (DTP solved, regret too) at the ``exact_at`` rounds; when the operator's
preferences drift the held-out optimum is recomputed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators.base import Estimator
from swarm_alloc.learning.protocol import perturb_situation, situation
from swarm_alloc.learning.scores import HeldOut, Scores
from swarm_alloc.learning.simulated_operator import SimulatedOperator
from swarm_alloc.planning.decision import MODES, Answer, Decision, DecisionCore, Question
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.arrays import Floats, Ints, SupplyDemand
from swarm_alloc.tp.optimality import angle_between

#: draws one situation from a Generator
SituationSource = Callable[[np.random.Generator], SupplyDemand]
#: what the operator is asked each round
ANSWER_KINDS = ("rating", "comparison", "correction")


@runtime_checkable
class ComparisonLearner(Protocol):
    """An estimator that plans and learns comparisons."""

    def choose_comparison(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints, Ints]:
        """(the candidate's index, plan A (m, n), plan B (m, n)) to ask which is better."""
        ...

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike, other: ArrayLike) -> None:
        """Learn that ``preferred`` (m, n) was judged better than ``other`` (m, n) for {a, b}."""
        ...


@runtime_checkable
class CorrectionLearner(Protocol):
    """An estimator that learns from the operator's own plans."""

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike, corrected: ArrayLike) -> None:
        """Learn that the operator replaced ``shown`` (m, n) by ``corrected`` (m, n) for {a, b}."""
        ...


def unsupported(estimator: object, answer: str) -> str | None:
    """Why ``estimator`` cannot take answers of kind ``answer`` (None: it can)."""
    if answer == "comparison" and not isinstance(estimator, ComparisonLearner):
        return f"{getattr(estimator, 'name', type(estimator).__name__)} has no choose_comparison/observe_comparison"
    if answer == "correction" and not isinstance(estimator, CorrectionLearner):
        return f"{getattr(estimator, 'name', type(estimator).__name__)} has no observe_correction"
    return None


@dataclass(frozen=True)
class RoundRecord:
    """What happened in one round.

    ``supply``/``demand`` are the true situation, ``perceived`` what the station saw; ``plan`` the plan shown
    (plan A of a comparison), ``executed`` what was done; ``rating`` the operator's rating (None: lost, or not
    asked — a comparison round); ``other`` plan B of a comparison, ``preferred_first`` the operator's choice
    (None: lost or not a comparison); ``corrected`` the operator's own plan after a bad rating (None: none or
    lost); ``answered``: an answer arrived; ``estimate`` the unit reduced
    direction after the round; ``coincidence``/``angle`` the fast held-out scores (None when not scored this
    round); ``exact`` the exact scores at the ``exact_at`` rounds.
    """

    round: int
    mode: str
    answer: str
    supply: Ints
    demand: Ints
    perceived: SupplyDemand
    plan: Ints
    executed: Ints
    rating: bool | None
    repeated: bool
    rounds_since_rating: int
    stale: bool
    estimate: Floats
    coincidence: float | None
    angle: float | None
    exact: Scores | None
    other: Ints | None = None
    preferred_first: bool | None = None
    corrected: Ints | None = None

    @property
    def answered(self) -> bool:
        """Whether the operator's answer of this round arrived."""
        return self.rating is not None or self.preferred_first is not None


@dataclass(frozen=True)
class _Asked:
    """What one question and its answer were (the round's record without the scores)."""

    answer: str
    true: SupplyDemand
    perceived: SupplyDemand
    plan: Ints
    executed: Ints
    rating: bool | None
    repeated: bool
    other: Ints | None = None
    preferred_first: bool | None = None
    corrected: Ints | None = None


def protocol_source(m: int, n: int) -> SituationSource:
    """The benchmark protocol's situations (DESIGN §5) as a source."""

    def draw(rng: np.random.Generator) -> SupplyDemand:
        return situation(rng, m, n)

    return draw


def fit_to_situation(plan: Ints, supply: Ints, demand: Ints) -> Ints:
    """The plan as the drones can fly it in the true situation: a vertex keeping as many planned units as possible.

    The DTP with value = the planned flows (plus a tiny preference for larger planned cells) on the true totals.
    """
    if np.array_equal(plan.sum(axis=1), supply) and np.array_equal(plan.sum(axis=0), demand):
        return plan
    value = plan.astype(np.float64) + 1e-3 * (plan > 0)
    return solve_transport(value, supply, demand).flows


class AdaptiveLoop:
    """The loop of the module docstring.

    Args:
        estimator: the inverse-TP learner (:func:`~swarm_alloc.learning.estimators.make_estimator`).
        operator: rates plans against its hidden matrix.
        source: draws situations (default: the benchmark protocol's for the estimator's shape).
        mode: ``"normal"`` or ``"experiment"``.
        answer: ``"rating"``, ``"comparison"`` or ``"correction"`` (module docstring).
        candidates: situations offered to ``choose`` per experiment round.
        held_out: held-out situations for the scores (None: no scores).
        score_every: fast scores every this many rounds (1: every round).
        exact_at: rounds (1-based counts of completed rounds) at which exact scores are taken.
        perception_noise: std of the perception error of each a_i, b_j (units; 0: perfect sensing).
        unit_loss: probability that each planned unit is not done.
        stale_after: rounds without a rating after which the model is flagged stale.
        max_repeats: how often an unanswered experiment is shown again.
        seed: seeds the situations, perception and execution.
    """

    def __init__(
        self,
        estimator: Estimator,
        operator: SimulatedOperator,
        *,
        source: SituationSource | None = None,
        mode: str = "experiment",
        answer: str = "rating",
        candidates: int = 30,
        held_out: Sequence[SupplyDemand] | None = None,
        score_every: int = 1,
        exact_at: Sequence[int] = (),
        perception_noise: float = 0.0,
        unit_loss: float = 0.0,
        stale_after: int = 5,
        max_repeats: int = 3,
        seed: int = 0,
    ) -> None:
        if mode not in MODES:
            raise InvalidProblemError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        if answer not in ANSWER_KINDS:
            raise InvalidProblemError(f"answer: expected one of {', '.join(ANSWER_KINDS)}, got {answer!r}")
        reason = unsupported(estimator, answer)
        if reason is not None:
            raise InvalidProblemError(f"estimator: cannot take {answer}s ({reason})")
        if candidates < 1 or score_every < 1:
            raise InvalidProblemError("candidates and score_every: expected at least 1")
        if operator.shape != (estimator.m, estimator.n):
            raise InvalidProblemError(
                f"operator: expected a ({estimator.m}, {estimator.n}) matrix, got {operator.shape}"
            )
        if not 0.0 <= unit_loss < 1.0 or perception_noise < 0.0:
            raise InvalidProblemError("unit_loss: expected [0, 1); perception_noise: expected ≥ 0")
        self.estimator = estimator
        self.operator = operator
        self.source = source or protocol_source(estimator.m, estimator.n)
        self.mode = mode
        self.answer = answer
        self.candidates = candidates
        self.score_every = score_every
        self.exact_at = frozenset(int(r) for r in exact_at)
        self.perception_noise = perception_noise
        self.unit_loss = unit_loss
        self.stale_after = stale_after
        self.max_repeats = max_repeats
        self._rng = np.random.default_rng([seed, 0xADA])
        self._cases = list(held_out) if held_out is not None else None
        self._held: HeldOut | None = None
        self.core = DecisionCore(estimator, mode=mode, candidates=candidates, rng=self._rng)
        self._pending: tuple[SupplyDemand, Decision, int] | None = None
        self._pending_comparison: tuple[SupplyDemand, Question, int] | None = None
        #: (true, perceived) situation of a comparison round with no comparison to ask: rated instead
        self._fallback: tuple[SupplyDemand, SupplyDemand] | None = None
        self.rounds = 0
        self.rounds_since_rating = 0
        self.records: list[RoundRecord] = []

    def _held_out(self) -> HeldOut | None:
        if self._cases is None:
            return None
        true = self.operator.true_matrix
        if self._held is None or not np.array_equal(self._held.true, true):
            self._held = HeldOut(true, self._cases)
        return self._held

    def _perceive(self, true: SupplyDemand) -> SupplyDemand:
        if self.perception_noise == 0.0:
            return true
        return perturb_situation(self._rng, true[0], true[1], self.perception_noise)

    def _next_plan(self) -> tuple[SupplyDemand, Decision, int]:
        """(true situation, the core's decision on the perceived one, how often it was shown unanswered before)."""
        if self._pending is not None:
            pending = self._pending
            self._pending = None
            return pending
        t = float(self.rounds)
        if self.mode == "normal":
            true = self.source(self._rng)
            return true, self.core.decide(*self._perceive(true), t=t, trigger="round"), 0
        trues = [self.source(self._rng) for _ in range(self.candidates)]
        seens = [self._perceive(s) for s in trues]
        decision = self.core.decide(*seens[0], t=t, trigger="round", variants=lambda _a, _b: seens[1:])
        return trues[decision.choice or 0], decision, 0

    def _execute(self, plan: Ints, true: SupplyDemand) -> Ints:
        executed = fit_to_situation(plan, *true)
        if self.unit_loss > 0.0:
            executed = executed - self._rng.binomial(executed, self.unit_loss)
        return executed

    def _next_comparison(self) -> tuple[SupplyDemand, Question | None, int]:
        """(true situation, the core's comparison on the perceived one — None: none to ask —, how often it was
        asked unanswered before)."""
        if self._pending_comparison is not None:
            pending = self._pending_comparison
            self._pending_comparison = None
            return pending
        count = 1 if self.mode == "normal" else self.candidates
        trues = [self.source(self._rng) for _ in range(count)]
        seens = [self._perceive(s) for s in trues]
        question = self.core.compare(*seens[0], t=float(self.rounds), variants=lambda _a, _b: seens[1:])
        if question is None:
            self._fallback = (trues[0], seens[0])
            return trues[0], None, 0
        # the candidates are [the first one as its best plan serves it, *the others]: find the chosen one's truth
        chosen = next((k for k in range(1, count) if np.array_equal(seens[k][0], question.supply)
                       and np.array_equal(seens[k][1], question.demand)), 0)
        return trues[chosen], question, 0

    def _ask_comparison(self) -> _Asked:
        true, question, repeats = self._next_comparison()
        if question is None:
            return self._ask_rating()
        first, second = question.plans
        preferred = self.operator.compare(question.supply, question.demand, first, second)
        if preferred is None:
            if self.mode == "experiment" and repeats < self.max_repeats:
                self._pending_comparison = (true, question, repeats + 1)
        else:
            self.core.learn_comparison(question, preferred)
        flown = second if preferred is False else first
        return _Asked(
            "comparison", true, (question.supply, question.demand), first, self._execute(flown, true), None,
            repeats > 0, other=second, preferred_first=preferred,
        )

    def _ask_rating(self) -> _Asked:
        if self._fallback is not None:
            true, seen = self._fallback
            self._fallback = None
            # the rating replaces the comparison of the first candidate: no other situations offered
            decision = self.core.decide(*seen, t=float(self.rounds), trigger="round", variants=lambda _a, _b: [])
            repeats = 0
        else:
            true, decision, repeats = self._next_plan()
        plan = decision.flows
        executed = self._execute(plan, true)
        rating = self.operator.rate(true[0], true[1], executed)
        if rating is None and self.mode == "experiment" and repeats < self.max_repeats and self.answer != "comparison":
            self._pending = (true, decision, repeats + 1)
        corrected = None
        if rating is False and self.answer == "correction" and decision.units > 0:
            corrected = self.operator.correct(decision.supply, decision.demand, plan)
        if corrected is not None:
            self.core.learn_correction(decision, corrected)
        else:
            answer: Answer = "lost" if rating is None else ("good" if rating else "bad")
            self.core.learn(decision, answer)
        return _Asked(
            "rating", true, (decision.supply, decision.demand), plan, executed, rating, repeats > 0,
            corrected=corrected,
        )

    def step(self) -> RoundRecord:
        """Run one round and return its record."""
        asked = self._ask_comparison() if self.answer == "comparison" else self._ask_rating()
        self.rounds += 1
        answered = asked.rating is not None or asked.preferred_first is not None
        self.rounds_since_rating = 0 if answered else self.rounds_since_rating + 1
        direction = self.estimator.direction()
        held = self._held_out()
        coincidence = angle = None
        exact = None
        if held is not None and (self.rounds % self.score_every == 0 or self.rounds in self.exact_at):
            coincidence = held.coincidence_of(direction)
            angle = angle_between(direction, self.operator.true_matrix)
        if held is not None and self.rounds in self.exact_at:
            exact = held.scores(self.estimator.matrix())
        record = RoundRecord(
            round=self.rounds,
            mode=self.mode,
            answer=asked.answer if self.answer == "comparison" else self.answer,
            supply=asked.true[0],
            demand=asked.true[1],
            perceived=asked.perceived,
            plan=asked.plan,
            executed=asked.executed,
            rating=asked.rating,
            repeated=asked.repeated,
            rounds_since_rating=self.rounds_since_rating,
            stale=self.rounds_since_rating >= self.stale_after,
            estimate=direction,
            coincidence=coincidence,
            angle=angle,
            exact=exact,
            other=asked.other,
            preferred_first=asked.preferred_first,
            corrected=asked.corrected,
        )
        self.records.append(record)
        return record

    def run(self, rounds: int, progress: Callable[[int], None] | None = None) -> list[RoundRecord]:
        """Run ``rounds`` rounds; ``progress(k)`` is called after each.  Returns this run's records."""
        start = len(self.records)
        for _ in range(rounds):
            self.step()
            if progress is not None:
                progress(1)
        return self.records[start:]
