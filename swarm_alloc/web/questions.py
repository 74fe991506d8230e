"""Questions about plans that are NOT flown, as the console asks them (the ``web`` operator's :meth:`ask`).

The station asks "would this plan be good here?" (kind ``rating``: good / bad / skip) or "which of these two plans
is better here?" (kind ``comparison``: first / second / skip) beside its ratings of the flown plans
(:class:`~swarm_alloc.planning.decision.Question`). Each question the console shows gets a number (1, 2, … in
the order asked) that its answer names: ``POST /api/answer {"question": id, "answer": …}``. A number never
given out is unknown (404); one given out but no longer asked — answered, timed out — is a conflict (409).
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.planning.decision import Question

#: the answers the console takes, per kind of question ("lost" is the console's own: no answer came)
QUESTION_ANSWERS: dict[str, tuple[str, ...]] = {
    "rating": ("good", "bad", "skip"),
    "comparison": ("first", "second", "skip"),
}


@dataclass
class PendingQuestion:
    """A question the console shows, its number and the future its answer resolves."""

    id: int
    question: Question
    answer: asyncio.Future[str]

    def check(self, answer: str) -> str:
        """``answer`` if it answers this kind of question, else :class:`InvalidProblemError` saying which do."""
        allowed = QUESTION_ANSWERS.get(self.question.kind, ())
        if answer not in allowed:
            raise InvalidProblemError(
                f"answer: a {self.question.kind} question takes {', '.join(allowed)}, got {answer!r}")
        return answer

    def as_json(self, estimate: np.ndarray | None, class_names: list[str], sysids: list[int]) -> dict[str, Any]:
        """What the page draws: the situation, the plans (m, n each) and their effect L(X) under ``estimate``
        (m, n) Ĉ now (None: not shown)."""
        q = self.question
        plans = [np.asarray(x, dtype=np.int64) for x in q.plans]
        return {
            "id": self.id,
            "kind": q.kind,
            "cycle": q.cycle,
            "t": float(q.t),
            "class_names": class_names,
            "sysids": sysids,
            "supply": np.asarray(q.supply).tolist(),
            "demand": np.asarray(q.demand).tolist(),
            "plans": [x.tolist() for x in plans],
            "effects": None if estimate is None else [float((estimate * x).sum()) for x in plans],
            "expected_regret": None if q.expected_regret is None else float(q.expected_regret),
            "answers": list(QUESTION_ANSWERS.get(q.kind, ())),
        }
