"""What one experiment choice of the posterior learner evaluated (:attr:`BayesEstimator.last_choice`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class ChoiceReport:
    """What one :meth:`BayesEstimator.choose` evaluated.

    ``candidates`` situations offered, ``candidates_planned`` of them given plans (fewer only when the time budget
    ran out first); ``plans`` distinct candidate plans made, ``plans_evaluated`` of them scored (the first ones,
    in candidate order); ``particles`` tested per scored plan (:data:`CHOOSE_PARTICLES` unless a
    budget cut it); ``evaluated`` = plans_evaluated × particles; ``cells`` the reduced costs that takes (the
    budget's unit); ``budget_hit`` whether ``choose_budget`` or ``choose_budget_s`` cut the work; ``wall_s`` the
    seconds the choice took; ``chosen`` the index of the candidate shown.
    """

    candidates: int
    candidates_planned: int
    plans: int
    plans_evaluated: int
    particles: int
    evaluated: int
    cells: int
    budget_hit: bool
    wall_s: float
    chosen: int

    def as_dict(self) -> dict[str, Any]:
        """The report as a JSON-serializable dict."""
        return asdict(self)
