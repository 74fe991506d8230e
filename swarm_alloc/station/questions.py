"""Questions about plans that are not flown, within the operator's time budget (the seed's time-sharing mode).

Each cycle the station may put one question to the operator beside the rating of the plan that flies: the kinds
the mission names (``[learning] questions``) in turn — ``"rating"``: the cycle's experiment that was over the
experiment budget (:attr:`~swarm_alloc.planning.decision.Decision.question`), ``"comparison"``: two plans for the
field's situation that the estimator expects to teach most (:meth:`~swarm_alloc.planning.decision.DecisionCore.compare`)
— as long as :class:`QuestionBudget` allows: ``per_hour`` questions per hour of station clock, one at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.estimators import ESTIMATORS
from swarm_alloc.planning.decision import QUESTION_KINDS, Decision, DecisionCore, Question


class QuestionBudget:
    """Operator time on the station clock: after ``t`` − ``start`` s, at most 1 + per_hour·(t − start)/3600
    questions have been asked (0 questions with ``per_hour`` = 0)."""

    def __init__(self, per_hour: float, start: float) -> None:
        if not per_hour >= 0.0:
            raise InvalidProblemError(f"questions_per_hour: expected a number ≥ 0, got {per_hour!r}")
        self.per_hour = float(per_hour)
        self.start = float(start)
        self.asked = 0

    def allows(self, t: float) -> bool:
        """Whether one more question may be asked at ``t``."""
        return self.per_hour > 0.0 and self.asked < 1.0 + self.per_hour * max(0.0, t - self.start) / 3600.0

    def spend(self) -> None:
        """One question was asked."""
        self.asked += 1


def default_kinds(estimator_name: str, mode: str) -> tuple[str, ...]:
    """The questions a mission that names none asks: none in normal mode (the fleet flies the best plan and the
    operator rates it); in experiment mode comparisons — one answer can halve the posterior, and people answer them
    easily — when its estimator takes them, else ratings."""
    if mode != "experiment":
        return ()
    cls = ESTIMATORS.get(estimator_name)
    return ("comparison",) if cls is None or cls.takes_comparisons else ("rating",)


class QuestionPicker:
    """Which question (if any) a cycle asks: ``kinds`` in turn (a mission that names none asks
    :func:`default_kinds`, which the station resolves before it builds its core), within ``budget``."""

    def __init__(self, core: DecisionCore, kinds: Sequence[str], budget: QuestionBudget) -> None:
        for kind in kinds:
            if kind not in QUESTION_KINDS:
                raise InvalidProblemError(f"questions: expected kinds among {', '.join(QUESTION_KINDS)}, "
                                          f"got {kind!r}")
        self.core = core
        self.kinds = tuple(kinds)
        self.budget = budget
        self._turn = 0

    def pick(self, decision: Decision, t: float) -> Question | None:
        """The question for ``decision``'s cycle at ``t``: the next kind in turn that has one, or None."""
        if not self.kinds or not self.budget.allows(t):
            return None
        for step in range(len(self.kinds)):
            kind = self.kinds[(self._turn + step) % len(self.kinds)]
            question = decision.question if kind == "rating" else self.core.compare(
                decision.field_supply, decision.field_demand, t=t)
            if question is not None:
                self._turn += step + 1
                self.budget.spend()
                return question
        return None


@dataclass
class QuestionRecord:
    """One question as ``report.json`` lists it under its cycle (arrays as lists, station-clock s).

    ``plan_regrets``: each plan's regret under the operator's truth when it is known (scores only).
    """

    kind: str
    t_asked: float
    supply: list[int]
    demand: list[int]
    plans: list[list[list[int]]]
    expected_regret: float | None
    answer: str | None = None
    t_answered: float | None = None
    plan_regrets: list[float] = field(default_factory=list)

    @classmethod
    def of(cls, question: Question) -> QuestionRecord:
        return cls(kind=question.kind, t_asked=question.t, supply=np.asarray(question.supply).tolist(),
                   demand=np.asarray(question.demand).tolist(),
                   plans=[np.asarray(x).tolist() for x in question.plans], expected_regret=question.expected_regret)

    def as_json(self) -> dict[str, Any]:
        return dict(self.__dict__)
