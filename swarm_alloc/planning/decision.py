"""The decision core: situation in, plan and review out, answer in, estimate out — and when to decide again.

Pure and typed: no asyncio, no sockets, no sqlite. The ground station's async shell
(:mod:`swarm_alloc.station.shell`) and the learning benchmark's rounds (:mod:`swarm_alloc.planning.adaptive_loop`)
both drive this one :class:`DecisionCore`, so a learning figure is a figure of the code that flies.

One cycle::

    decide(a, b)          {a, b} (m,), (n,) → a Decision: the plan X (m, n) and the balanced situation it serves
    review(decision)      → the PlanReview the operator is shown (X, its effect L(X) = Σ ĉ_ij x_ij under Ĉ now)
    learn(decision, q)    the operator's Answer → the estimator (good / bad); skip and lost teach nothing

``decide``.  The field's {a, b} is rarely balanced. With ``whole_decision`` (the station) the estimator learns the
whole decision on the extended problem (:mod:`swarm_alloc.planning.whole_decision`): the plan is the extended
problem's optimum under Ĉ — which work is done by whom, and which is left undone — and it is shown, rated and
learned on the field's {a, b}. Without it (the DESIGN §5 benchmark, whose situations are balanced) the DTP under Ĉ
closes {a, b} with a dummy worth 0 and the situation shown and learned is the balanced one the plan serves:
a' = X·1, b' = Xᵀ·1.

Normal mode: X = the best plan under Ĉ. Experiment mode (the seed's time-sharing mode): the estimator's ``choose``
picks, among ``[{a, b} (or {a', b'}), *variants]``, the situation and plan whose rating it expects to teach most
(the variants default to sub-situations of {a, b}, :func:`sub_situations`; a benchmark passes its own). It is flown
only when its expected regret under the posterior — E_c[(L_c(X*_c) − L_c(X)) / |L_c(X*_c)|] over
``regret_samples`` draws of the estimator, on the field's {a, b} — is within ``experiment_budget`` (None: always,
the benchmark's protocol); otherwise the best plan flies and the experiment becomes ``Decision.question``, a
question about a plan that is not flown ("would this plan be good here?"), which the station asks within the
operator's time budget. When the station asks no rating questions, an experiment is chosen only if some plan's
expected regret can be within the budget (:meth:`DecisionCore.least_expected_regret`, one solve beyond the draws').

Richer answers (:meth:`DecisionCore.compare`, :meth:`~DecisionCore.learn_comparison`,
:meth:`~DecisionCore.learn_correction`): a comparison of two plans for one situation, and a correction — the
operator's own plan for a decision's situation, which is then flown.

When to decide again (:class:`TriggerRule`, the one rule the station uses; first that holds wins)::

    vehicle_lost   a drone was lost since the last check (at once, whatever the cycle's age)
    period         the mission's decision period has passed since the cycle was planned
    — none of the rest before the cycle is min_cycle_s old —
    battery        a drone's battery fell below the mission's low-battery level
    demand         |ℓ_i + done_i − ℓ_i(plan)| > demand_threshold for some class i: the smoothed open work ℓ moved
                   beyond what the fleet's own completions done_i since the plan explain
    idle           every unit of the plan is done while open work remains
    work           nothing could be planned last time, and now something can

Events seen while a cycle is younger than min_cycle_s stay pending until it is old enough.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.planning.planning_estimate import PlanningEstimate
from swarm_alloc.planning.whole_decision import ExtendedLearner, WholeDecision, whole_plan, whole_plans
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.arrays import Floats, Ints, SupplyDemand

#: balanced experiment situations offered beside the one the DTP serves, from (a', b') it serves
Variants = Callable[[Ints, Ints], Sequence[SupplyDemand]]

#: what an operator may answer about a plan; only good and bad reach the estimator
Answer = Literal["good", "bad", "skip", "lost"]
ANSWERS: tuple[Answer, ...] = ("good", "bad", "skip", "lost")
#: what an operator may answer to a comparison: the first plan is better, the second, or no answer
ComparisonAnswer = Literal["first", "second", "skip", "lost"]
COMPARISON_ANSWERS: tuple[ComparisonAnswer, ...] = ("first", "second", "skip", "lost")
#: the kinds of :class:`Question` about plans that are not flown
QUESTION_KINDS = ("rating", "comparison")
MODES = ("normal", "experiment")
#: posterior draws that estimate an experiment's expected regret
REGRET_SAMPLES = 32
#: what may start a new cycle (``Decision.trigger``), besides the first ("start") and a resumed session's
TRIGGERS = ("vehicle_lost", "period", "battery", "demand", "idle", "work")


class Learner(Protocol):
    """The part of an inverse-TP estimator (:mod:`swarm_alloc.learning.estimators`) the core uses."""

    m: int
    n: int

    def matrix(self) -> Floats: ...

    def sample_matrices(self, count: int) -> Floats: ...

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None: ...

    def observe_comparison(
        self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike, other: ArrayLike
    ) -> None: ...

    def observe_correction(
        self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike, corrected: ArrayLike
    ) -> None: ...

    def choose(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints]: ...

    def choose_comparison(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints, Ints]: ...


@dataclass(frozen=True)
class Question:
    """A question about plans that are not flown, for the situation ``supply`` (m,) / ``demand`` (n,).

    ``kind`` ``"rating"``: "would plan ``plans[0]`` be good here?" (answered good / bad / skip / lost);
    ``"comparison"``: "which of ``plans[0]`` and ``plans[1]`` is better here?" (first / second / skip / lost).
    ``cycle`` the cycle it was asked in, ``t`` station-clock s; ``expected_regret``: for a rating question, a
    lower bound of its plan's expected regret under the posterior, above the experiment budget (why it was not
    flown), None if not estimated.
    """

    kind: str
    cycle: int
    t: float
    supply: Ints
    demand: Ints
    plans: tuple[Ints, ...]
    expected_regret: float | None = None


@dataclass(frozen=True)
class Decision:
    """One plan and what it was made from.

    ``field_supply`` (m,) / ``field_demand`` (n,): the situation {a, b} as sensed; ``supply`` (m,) / ``demand``
    (n,): the balanced situation the plan serves (rows and columns of ``flows``), shown, rated and learned;
    ``flows`` (m, n) X in units; ``estimate`` (m, n) Ĉ it was planned with; ``objective`` L(X) under Ĉ;
    ``unserved`` (m,) the field's work the plan leaves; ``t`` station-clock s; ``choice``: when an experiment
    flies, the index of the chosen candidate (0: the decision's own situation, k ≥ 1: the k-th variant), else
    None; ``expected_regret`` the flown plan's expected regret under the posterior (experiment mode with a
    budget; else None); ``question``: the experiment that was over the budget, to ask about instead of flying.
    """

    cycle: int
    t: float
    trigger: str
    mode: str
    field_supply: Ints
    field_demand: Ints
    supply: Ints
    demand: Ints
    flows: Ints
    estimate: Floats
    objective: float
    unserved: Ints
    choice: int | None = None
    expected_regret: float | None = None
    question: Question | None = None

    @property
    def units(self) -> int:
        """Units planned, Σ x_ij."""
        return int(self.flows.sum())


@dataclass(frozen=True)
class PlanReview:
    """What the operator is shown about one plan.

    Shapes: m task classes (rows), n drones (columns). ``supply`` (m,) is a (open work units per class),
    ``demand`` (n,) is b (units each drone can take), ``flows`` (m, n) the plan X (units of class i for drone
    j), ``effect`` = L(X) = Σ ĉ_ij x_ij under the station's current estimate ``estimate`` (m, n).
    ``done`` (m, n) counts the units actually completed while the plan flew (all zeros if not known).
    The situation rated is the balanced one the plan serves (Σa = Σb = Σx); ``open_units`` (m,) is the
    field's open work it was taken from and ``unserved`` (m,) what the plan leaves of that.
    """

    cycle: int
    t: float
    trigger: str
    mode: str
    class_names: tuple[str, ...]
    sysids: tuple[int, ...]
    supply: np.ndarray
    demand: np.ndarray
    flows: np.ndarray
    effect: float
    estimate: np.ndarray
    done: np.ndarray
    unserved: np.ndarray
    lost: tuple[int, ...] = ()
    notes: tuple[str, ...] = field(default=())
    #: the field's open work per class (m,) when the plan serves a sub-situation of it (``supply`` ≤ it)
    open_units: np.ndarray | None = None


def sub_situations(rng: np.random.Generator, supply: Ints, demand: Ints, units: int, count: int) -> list[SupplyDemand]:
    """``count`` balanced situations the fleet could fly now: as many units as the best plan serves (``units``),
    spread differently over the classes (a' ≤ a drawn without replacement from the open units) and over the drones
    (b' ≤ b likewise) — every third one with up to a third fewer units."""
    total = int(units)
    found: list[SupplyDemand] = []
    for k in range(count):
        units = total if k % 3 else max(1, total - int(rng.integers(0, max(1, total // 3) + 1)))
        a = rng.multivariate_hypergeometric(supply.astype(np.int64), units).astype(np.int64)
        b = rng.multivariate_hypergeometric(demand.astype(np.int64), units).astype(np.int64)
        found.append((a, b))
    return found


class DecisionCore:
    """Plans, reviews and learns for one m × n problem (see the module docstring).

    ``estimator``: the learner — with ``whole_decision`` an (m + 1) × (n + 1) estimator of the extended problem
    (wrapped in :class:`~swarm_alloc.planning.whole_decision.WholeDecision`), else an m × n one; ``mode``:
    ``"normal"`` or ``"experiment"``; ``candidates``: situations offered to the estimator's ``choose`` per
    experiment (the decision's own included); ``experiment_budget``: the expected regret (a share) up to which an
    experiment is flown (None: always); ``regret_samples``: posterior draws for that estimate; ``rng``: draws the
    default variants; ``first_cycle``: the number of the first decision (a resumed session goes on counting);
    ``conservative``: plan with the estimate the posterior expects to decide best among the prior (``prior``, (m, n)
    or None), the estimate so far, the estimator's newest and a few draws
    (:mod:`~swarm_alloc.planning.planning_estimate`) — else with the estimator's own point estimate;
    ``rating_questions``: an experiment over the budget is asked about as a rating question (else, when even the
    least expected regret of any plan — :meth:`least_expected_regret` — is over the budget, no experiment is chosen).
    """

    def __init__(
        self,
        estimator: ExtendedLearner,
        *,
        mode: str = "normal",
        candidates: int = 30,
        rng: np.random.Generator | None = None,
        first_cycle: int = 0,
        whole_decision: bool = False,
        experiment_budget: float | None = None,
        regret_samples: int = REGRET_SAMPLES,
        conservative: bool = False,
        prior: ArrayLike | None = None,
        rating_questions: bool = True,
    ) -> None:
        if mode not in MODES:
            raise InvalidProblemError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        if candidates < 1:
            raise InvalidProblemError(f"candidates: expected at least 1, got {candidates}")
        if experiment_budget is not None and not experiment_budget >= 0.0:
            raise InvalidProblemError(f"experiment_budget: expected a share ≥ 0 or None, got {experiment_budget!r}")
        if regret_samples < 1:
            raise InvalidProblemError(f"regret_samples: expected at least 1, got {regret_samples}")
        self.estimator = estimator
        self.whole_decision = whole_decision
        self.learner: Learner = WholeDecision(estimator) if whole_decision else estimator
        self.m, self.n = self.learner.m, self.learner.n
        self.mode = mode
        self.candidates = candidates
        self.experiment_budget = experiment_budget
        self.regret_samples = regret_samples
        self.rating_questions = rating_questions
        #: experiments not chosen because no plan's expected regret could be within the budget
        self.skipped_experiments = 0
        self.rng = rng if rng is not None else np.random.default_rng()
        self.next_cycle = first_cycle
        self.planning = (
            PlanningEstimate(self.m, self.n, prior, self.best_plans, np.random.default_rng(self.rng.integers(2**63)))
            if conservative
            else None
        )
        # the estimator changed since the estimate that plans was chosen (before the first answer the prior plans)
        self._learned = prior is None

    def estimate(self) -> Floats:
        """Ĉ (m, n) now: the estimate that plans (see ``conservative``)."""
        if self.planning is None:
            return np.asarray(self.learner.matrix(), dtype=np.float64)
        if self._learned:
            self._learned = False
            self.planning.choose(self.learner.matrix(), self._draws)
        assert self.planning.current is not None
        return self.planning.current

    def refresh(self) -> None:
        """Choose the estimate that plans now if an answer moved the estimator since it was chosen — what the next
        :meth:`estimate` would do first, with the same calls: a station calls it between cycles, so that the next
        decision need not."""
        if self.planning is not None and self._learned:
            self.estimate()

    def swap(self, estimator: ExtendedLearner) -> None:
        """Plan and learn with ``estimator`` from now on (of the same shape: a preset model the operator is back
        to); the estimate that plans is chosen afresh."""
        learner: Learner = WholeDecision(estimator) if self.whole_decision else estimator
        if (learner.m, learner.n) != (self.m, self.n):
            raise InvalidProblemError(f"estimator: expected one for {self.m} × {self.n}, got {learner.m} × {learner.n}")
        self.estimator, self.learner = estimator, learner
        if self.planning is not None:
            self.planning.current = None
        self._learned = True

    def _draws(self, count: int) -> Floats:
        """``count`` draws (count, m, n) of the learner's posterior."""
        return np.asarray(self.learner.sample_matrices(count), dtype=np.float64)

    def best_plan(self, value: ArrayLike, supply: ArrayLike, demand: ArrayLike) -> Ints:
        """The best plan (m, n) under ``value`` for {a, b}: the extended problem's with ``whole_decision``, else
        the DTP's (the smaller side shipped in full)."""
        if self.whole_decision:
            return whole_plan(value, supply, demand)
        return np.asarray(solve_transport(value, supply, demand).flows, dtype=np.int64)

    def best_plans(self, values: ArrayLike, supply: ArrayLike, demand: ArrayLike) -> Ints:
        """:meth:`best_plan` of each of ``values`` (K, m, n) on one situation: the plans (K, m, n)."""
        if self.whole_decision:
            return whole_plans(values, supply, demand)
        return np.stack([self.best_plan(value, supply, demand) for value in np.asarray(values)])

    def expected_regret(
        self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, above: float | None = None
    ) -> float:
        """E_c[(L_c(X*_c) − L_c(X)) / |L_c(X*_c)|] for plan X (m, n) on {a, b}, over ``regret_samples`` draws of
        the learner's posterior (X*_c: the best plan under draw c; a draw with L_c(X*_c) = 0 counts 0).

        With ``above``, the draws stop as soon as the mean must exceed it (every term is ≥ 0): the result is then
        a lower bound, and > ``above`` — the same verdict at a fraction of the solves for a plan far off."""
        x = np.asarray(plan, dtype=np.float64)
        draws = self._draws(self.regret_samples)
        total = 0.0
        for c in draws:
            best = float((c * self.best_plan(c, supply, demand)).sum())
            if best != 0.0:
                total += max(0.0, best - float((c * x).sum())) / abs(best)
            if above is not None and total > above * len(draws):
                break
        return total / len(draws)

    def regret_draws(self, supply: Ints, demand: Ints) -> tuple[Floats, Floats]:
        """``regret_samples`` draws (N, m, n) of the posterior and the worth L_c(X*_c) of each one's best plan on
        {a, b}, (N,)."""
        draws = self._draws(self.regret_samples)
        bests = np.array([float((c * x).sum()) for c, x in zip(draws, self.best_plans(draws, supply, demand),
                                                                  strict=True)])
        return draws, bests

    def least_expected_regret(self, supply: Ints, demand: Ints, draws: Floats, bests: Floats) -> float:
        """A lower bound, over the same ``draws`` and their ``bests`` (:meth:`regret_draws`), of the expected
        regret of every plan for {a, b} (rows ≤ a, columns ≤ b): without the clip at 0 the regret is linear in X,
        E_c[(L*_c − L_c(X)) / |L*_c|] = (Σ_c sign L*_c − Σ_ij x_ij W_ij) / N with W = Σ_c c / |L*_c| (draws with
        L*_c = 0 left out), so the least of it is one more extended solve: the best plan under W."""
        used = bests != 0.0
        if not used.any():
            return 0.0
        scale = np.abs(bests[used])
        w = np.einsum("kij,k->ij", draws[used], 1.0 / scale)
        x = whole_plan(w, supply, demand)
        return max(0.0, float(np.sign(bests[used]).sum() - (w * x).sum()) / len(draws))

    @staticmethod
    def _mean_regret(draws: Floats, bests: Floats, plan: Ints) -> float:
        """:meth:`expected_regret` of ``plan`` over given draws (N, m, n) and their ``bests`` (N,)."""
        worths = np.einsum("kij,ij->k", draws, plan.astype(np.float64))
        used = bests != 0.0
        terms = np.maximum(0.0, bests[used] - worths[used]) / np.abs(bests[used])
        return float(terms.sum()) / len(draws)

    def decide(
        self, supply: ArrayLike, demand: ArrayLike, *, t: float, trigger: str, variants: Variants | None = None
    ) -> Decision:
        """The plan for the field's {a, b} now (module docstring); numbers the decision with the next cycle."""
        a = np.asarray(supply, dtype=np.int64)
        b = np.asarray(demand, dtype=np.int64)
        if a.shape != (self.m,) or b.shape != (self.n,):
            raise InvalidProblemError(
                f"situation: expected shapes ({self.m},) and ({self.n},), got {a.shape} and {b.shape}"
            )
        if self.planning is not None:
            self.planning.remember(a, b)
        estimate = self.estimate()
        cycle = self.next_cycle
        flows, shown_a, shown_b = self._best(estimate, a, b)
        choice: int | None = None
        regret: float | None = None
        question: Question | None = None
        budget = self.experiment_budget
        experimenting = self.mode == "experiment"
        drawn: tuple[Floats, Floats] | None = None
        if experimenting and budget is not None and not self.rating_questions:
            # an experiment over the budget would be neither flown nor asked about: when no plan can be within it,
            # none is chosen
            drawn = self.regret_draws(a, b)
            if self.least_expected_regret(a, b, *drawn) > budget:
                experimenting = False
                self.skipped_experiments += 1
        experiment = self._experiment(a, b, shown_a, shown_b, int(flows.sum()), variants) if experimenting else None
        if experiment is not None:
            index, plan, exp_a, exp_b = experiment
            if budget is None:
                flows, shown_a, shown_b, choice = plan, exp_a, exp_b, index
            else:
                regret = (self.expected_regret(a, b, plan, above=budget) if drawn is None
                          else self._mean_regret(*drawn, plan))
                if regret <= budget:
                    flows, shown_a, shown_b, choice = plan, exp_a, exp_b, index
                else:
                    question = Question(
                        kind="rating",
                        cycle=cycle,
                        t=t,
                        supply=exp_a,
                        demand=exp_b,
                        plans=(plan,),
                        expected_regret=regret,
                    )
                    regret = None
        decision = Decision(
            cycle=cycle,
            t=t,
            trigger=trigger,
            mode=self.mode,
            field_supply=a,
            field_demand=b,
            supply=shown_a,
            demand=shown_b,
            flows=flows,
            estimate=estimate,
            objective=float((estimate * flows).sum()),
            unserved=(a - flows.sum(axis=1)).astype(np.int64),
            choice=choice,
            expected_regret=regret,
            question=question,
        )
        self.next_cycle += 1
        return decision

    def _best(self, estimate: Floats, a: Ints, b: Ints) -> tuple[Ints, Ints, Ints]:
        """(X, the situation it is shown and learned on): the field's with ``whole_decision``, else the balanced
        one X serves."""
        if a.sum() == 0 or b.sum() == 0:
            zero = np.zeros((self.m, self.n), dtype=np.int64)
            return (
                zero,
                (a if self.whole_decision else np.zeros(self.m, np.int64)),
                (b if self.whole_decision else np.zeros(self.n, np.int64)),
            )
        flows = self.best_plan(estimate, a, b)
        if self.whole_decision:
            return flows, a, b
        return flows, flows.sum(axis=1).astype(np.int64), flows.sum(axis=0).astype(np.int64)

    def _offered(
        self, a: Ints, b: Ints, shown_a: Ints, shown_b: Ints, units: int, variants: Variants | None
    ) -> list[SupplyDemand]:
        """The candidate situations of an experiment or a comparison: the decision's own first (the best plan
        serves ``units`` units of it)."""
        if variants is None:
            offered = sub_situations(self.rng, a, b, max(1, units), self.candidates - 1)
        else:
            offered = list(variants(shown_a, shown_b))
        return [(shown_a.copy(), shown_b.copy()), *offered]

    def _experiment(
        self, a: Ints, b: Ints, shown_a: Ints, shown_b: Ints, units: int, variants: Variants | None
    ) -> tuple[int, Ints, Ints, Ints] | None:
        """The estimator's experiment (candidate index, plan, its situation), or None when there is nothing to
        plan or the estimator's plan does not fit its situation."""
        if shown_a.sum() == 0 or shown_b.sum() == 0 or a.sum() == 0 or b.sum() == 0:
            return None
        candidates = self._offered(a, b, shown_a, shown_b, units, variants)
        index, plan = self.learner.choose(candidates)
        chosen = np.asarray(plan, dtype=np.int64)
        exp_a, exp_b = candidates[index]
        if chosen.shape != (self.m, self.n) or not self._fits(chosen, exp_a, exp_b):
            return None
        return int(index), chosen, exp_a, exp_b

    def _fits(self, plan: Ints, a: Ints, b: Ints) -> bool:
        """Whether the plan is one for {a, b}: rows and columns within it (whole decision), or equal to it."""
        rows, cols = plan.sum(axis=1), plan.sum(axis=0)
        if self.whole_decision:
            return bool((plan >= 0).all() and (rows <= a).all() and (cols <= b).all())
        return bool((rows == a).all() and (cols == b).all())

    def compare(
        self, supply: ArrayLike, demand: ArrayLike, *, t: float, variants: Variants | None = None
    ) -> Question | None:
        """A comparison question for the field's {a, b}: the situation and the two plans the estimator expects
        to teach most (``choose_comparison``), or None when nothing can be planned or the two plans are equal."""
        a = np.asarray(supply, dtype=np.int64)
        b = np.asarray(demand, dtype=np.int64)
        flows, shown_a, shown_b = self._best(self.estimate(), a, b)
        if shown_a.sum() == 0 or shown_b.sum() == 0:
            return None
        candidates = self._offered(a, b, shown_a, shown_b, int(flows.sum()), variants)
        index, first, second = self.learner.choose_comparison(candidates)
        x1, x2 = np.asarray(first, dtype=np.int64), np.asarray(second, dtype=np.int64)
        ca, cb = candidates[index]
        if np.array_equal(x1, x2) or not (self._fits(x1, ca, cb) and self._fits(x2, ca, cb)):
            return None
        return Question(kind="comparison", cycle=self.next_cycle - 1, t=t, supply=ca, demand=cb, plans=(x1, x2))

    def learn_question(self, question: Question, answer: str) -> bool:
        """Apply the answer to a question about plans not flown: good / bad for a rating, first / second for a
        comparison; skip and lost teach nothing. True if the estimate moved."""
        if question.kind == "rating":
            if answer not in ANSWERS:
                raise InvalidProblemError(f"answer: expected one of {', '.join(ANSWERS)}, got {answer!r}")
            if answer not in ("good", "bad") or not question.plans[0].sum():
                return False
            self.learner.observe(question.supply, question.demand, question.plans[0], answer == "good")
            self._learned = True
            return True
        if question.kind != "comparison":
            raise InvalidProblemError(
                f"question.kind: expected one of {', '.join(QUESTION_KINDS)}, got {question.kind!r}"
            )
        if answer not in COMPARISON_ANSWERS:
            raise InvalidProblemError(f"answer: expected one of {', '.join(COMPARISON_ANSWERS)}, got {answer!r}")
        if answer not in ("first", "second"):
            return False
        preferred, other = question.plans if answer == "first" else question.plans[::-1]
        self.learner.observe_comparison(question.supply, question.demand, preferred, other)
        self._learned = True
        return True

    def learn_comparison(self, question: Question, preferred_first: bool) -> bool:
        """The operator prefers ``question.plans[0]`` (``preferred_first``) or ``plans[1]``."""
        return self.learn_question(question, "first" if preferred_first else "second")

    def learn_correction(self, decision: Decision, corrected: ArrayLike) -> Decision:
        """The operator rejected ``decision``'s plan and gave ``corrected`` (m, n), their own plan for its
        situation: learned (``observe_correction``) and returned as the decision to fly, same cycle."""
        x = np.asarray(corrected, dtype=np.int64)
        if x.shape != (self.m, self.n) or (x < 0).any():
            raise InvalidProblemError(f"corrected: expected a non-negative ({self.m}, {self.n}) integer plan")
        if not self._fits(x, decision.supply, decision.demand):
            raise InvalidProblemError(
                "corrected: expected a plan for the decision's situation (rows "
                + ("≤" if self.whole_decision else "=")
                + " supply, columns "
                + ("≤" if self.whole_decision else "=")
                + " demand)"
            )
        if not np.array_equal(x, decision.flows):
            self.learner.observe_correction(decision.supply, decision.demand, decision.flows, x)
            self._learned = True
        estimate = decision.estimate
        return replace(
            decision,
            flows=x,
            objective=float((estimate * x).sum()),
            unserved=(decision.field_supply - x.sum(axis=1)).astype(np.int64),
            choice=None,
            expected_regret=None,
        )

    def review(
        self,
        decision: Decision,
        *,
        t: float,
        done: Ints,
        class_names: Sequence[str],
        sysids: Sequence[int],
        lost: Sequence[int] = (),
        notes: Sequence[str] = (),
    ) -> PlanReview:
        """What the operator is shown about ``decision`` at ``t``: its plan and effect under Ĉ now, and the
        units ``done`` (m, n) while it flew."""
        estimate = self.estimate()
        return PlanReview(
            cycle=decision.cycle,
            t=t,
            trigger=decision.trigger,
            mode=decision.mode,
            class_names=tuple(class_names),
            sysids=tuple(sysids),
            supply=decision.supply,
            demand=decision.demand,
            flows=decision.flows,
            effect=float((estimate * decision.flows).sum()),
            estimate=estimate,
            done=np.asarray(done, dtype=np.int64).copy(),
            unserved=decision.unserved,
            lost=tuple(lost),
            notes=tuple(notes),
            open_units=decision.field_supply,
        )

    def learn(self, decision: Decision, answer: Answer) -> bool:
        """Apply the operator's answer about ``decision`` (however late it came); True if the estimate moved
        (good or bad), False for skip and lost."""
        if answer not in ANSWERS:
            raise InvalidProblemError(f"answer: expected one of {', '.join(ANSWERS)}, got {answer!r}")
        if answer not in ("good", "bad") or decision.units == 0:
            return False
        self.learner.observe(decision.supply, decision.demand, decision.flows, answer == "good")
        self._learned = True
        return True


@dataclass(frozen=True)
class TriggerSettings:
    """The trigger rule's thresholds: ``decision_period_s`` and ``min_cycle_s`` in station-clock s,
    ``demand_threshold`` in units of smoothed demand."""

    decision_period_s: float
    min_cycle_s: float
    demand_threshold: float


@dataclass(frozen=True)
class FleetState:
    """What one look at the fleet says, for the trigger rule.

    ``events``: what fired at this look (``"vehicle_lost"``, ``"battery"``); ``levels`` (m,) the smoothed open
    work; ``done_since`` (m,) units of each class the fleet completed since the cycle was planned;
    ``plan_done``: every unit of the plan is done; ``open_work``: open units remain; ``flyable``: whether a
    plan with work would come out now. The three are called only when the rule gets to them (they walk the units
    or build a situation, so a step does not pay for them on every look).
    """

    t: float
    events: frozenset[str]
    levels: Floats
    done_since: Floats
    plan_done: Callable[[], bool]
    open_work: Callable[[], bool]
    flyable: Callable[[], bool]


class TriggerRule:
    """When a new cycle starts (the module docstring's table). Call :meth:`planned` when a cycle is planned and
    :meth:`check` at every look at the fleet."""

    def __init__(self, settings: TriggerSettings) -> None:
        self.settings = settings
        self.pending: set[str] = set()
        self.started_at: float | None = None
        self.planned_levels: Floats | None = None
        self.planned_units = 0

    def planned(self, t: float, levels: Floats, units: int) -> None:
        """A cycle was planned at ``t`` with the smoothed levels (m,) and ``units`` planned units."""
        self.started_at = t
        self.planned_levels = np.asarray(levels, dtype=np.float64).copy()
        self.planned_units = units

    def check(self, state: FleetState) -> str | None:
        """The trigger that starts a new cycle now, or None."""
        if self.started_at is None or self.planned_levels is None:
            return "start"
        s = self.settings
        age = state.t - self.started_at
        self.pending |= state.events
        if "vehicle_lost" in self.pending:
            return self._take("vehicle_lost")
        if age >= s.decision_period_s - 1e-9:
            return self._take("period")
        if age < s.min_cycle_s - 1e-9:
            return None
        if "battery" in self.pending:
            return self._take("battery")
        moved = np.abs(np.asarray(state.levels) + np.asarray(state.done_since) - self.planned_levels)
        if np.max(moved, initial=0.0) > s.demand_threshold:
            return self._take("demand")
        if self.planned_units and state.done_since.sum() and state.plan_done() and state.open_work():
            return self._take("idle")
        if not self.planned_units and state.flyable():
            return self._take("work")
        return None

    def _take(self, trigger: str) -> str:
        self.pending.clear()
        return trigger
