"""What one experiment choice of the posterior learner evaluated (:attr:`BayesEstimator.last_choice`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray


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


def entropy_bits(p: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """The binary entropy H(p) in bits, elementwise."""
    q = np.clip(np.asarray(p, dtype=np.float64), 1e-12, 1.0 - 1e-12)
    out: NDArray[np.float64] = -(q * np.log2(q) + (1.0 - q) * np.log2(1.0 - q))
    return out
