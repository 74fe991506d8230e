"""The whole decision: a learner of the field's unbalanced situations, on the extended problem (DESIGN §2).

The field's {a, b} is rarely balanced, and the plan decides two things: which work is done by whom, and which
work is left undone and which drone idles. Only the first is seen by an estimator that learns on the balanced
sub-situation a plan serves. The *extended* problem sees both: a dummy row 0 (a drone's idle capacity) and a
dummy column 0 (a class's unserved work), both worth 0::

    a⁺ = (Σb, a_1 … a_m)      b⁺ = (Σa, b_1 … b_n)      C⁺ = [[0, 0ᵀ], [0, C]]     (m + 1) × (n + 1)
    x⁺_0j = b_j − Σ_i x_ij (idle)    x⁺_i0 = a_i − Σ_j x_ij (unserved)    x⁺_00 = Σ x_ij

Every plan with row sums ≤ a and column sums ≤ b is a vertex-compatible plan of the balanced extended problem, and
it is optimal there iff no other such plan is worth more: nothing forces work worth less than nothing to be
flown. With row 0 and column 0 as the reduced vector's reference (eq. 9), c̃⁺ = C itself: the estimator learns the
direction of C in R^{m·n}, levels included — what the operator's rating of a plan "as flown" is about.

:class:`WholeDecision` wraps an (m + 1) × (n + 1) estimator as an m × n learner: situations and plans go in as the
field's, extended on the way; estimates, samples and chosen plans come out stripped of the dummies. The
arithmetic of the extended problem (pure, below the learners) is :mod:`swarm_alloc.tp.extended`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp.arrays import Floats, Ints
from swarm_alloc.tp.extended import (
    extend_matrix,
    extend_plan,
    extend_situation,
    strip_matrix,
    whole_plan,
    whole_plans,
)

__all__ = ["ExtendedLearner", "WholeDecision", "extend_matrix", "extend_plan", "extend_situation", "strip_matrix",
           "whole_plan", "whole_plans"]


class ExtendedLearner(Protocol):
    """An estimator as the decision core holds it (the methods of the estimator protocol): m × n, or the
    (m + 1) × (n + 1) one of the extended problem that :class:`WholeDecision` wraps."""

    name: str
    m: int
    n: int

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None: ...

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike,
                           other: ArrayLike) -> None: ...

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike,
                           corrected: ArrayLike) -> None: ...

    def matrix(self) -> Floats: ...

    def sample_matrices(self, count: int) -> Floats: ...

    def choose(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints]: ...

    def choose_comparison(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints, Ints]: ...

    def state(self) -> dict[str, Any]: ...


class WholeDecision:
    """An m × n learner of whole decisions over an (m + 1) × (n + 1) estimator (module docstring).

    ``inner``: the extended estimator (``make_estimator(name, m + 1, n + 1, prior=extend_matrix(C0))``).
    """

    def __init__(self, inner: ExtendedLearner) -> None:
        if inner.m < 2 or inner.n < 2:
            raise InvalidProblemError(f"inner: expected an extended estimator of m + 1, n + 1 ≥ 2, got "
                                      f"({inner.m}, {inner.n})")
        self.inner = inner
        self.name = inner.name
        self.m, self.n = inner.m - 1, inner.n - 1

    def matrix(self) -> Floats:
        """Ĉ (m, n)."""
        return strip_matrix(self.inner.matrix())

    def sample_matrices(self, count: int) -> Floats:
        """Posterior draws of C, (count, m, n)."""
        return strip_matrix(self.inner.sample_matrices(count))

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None:
        """A rating of plan X (m, n) for the field's {a, b}."""
        self.inner.observe(*extend_situation(supply, demand), extend_plan(plan, supply, demand), good)

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike,
                           other: ArrayLike) -> None:
        """The operator prefers plan ``preferred`` to ``other`` for the field's {a, b}."""
        self.inner.observe_comparison(*extend_situation(supply, demand), extend_plan(preferred, supply, demand),
                                      extend_plan(other, supply, demand))

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike,
                           corrected: ArrayLike) -> None:
        """The operator rejected ``shown`` and gave ``corrected`` for the field's {a, b}."""
        self.inner.observe_correction(*extend_situation(supply, demand), extend_plan(shown, supply, demand),
                                      extend_plan(corrected, supply, demand))

    def choose(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints]:
        """The inner estimator's experiment among the candidates, its plan stripped."""
        index, plan = self.inner.choose([extend_situation(a, b) for a, b in candidates])
        return index, np.asarray(plan, dtype=np.int64)[1:, 1:].copy()

    def choose_comparison(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints, Ints]:
        """The inner estimator's comparison among the candidates, its plans stripped."""
        index, first, second = self.inner.choose_comparison([extend_situation(a, b) for a, b in candidates])
        return (index, np.asarray(first, dtype=np.int64)[1:, 1:].copy(),
                np.asarray(second, dtype=np.int64)[1:, 1:].copy())

    def state(self) -> dict[str, Any]:
        """The inner estimator's state (the store keeps it; ``restore`` rebuilds the inner estimator)."""
        return self.inner.state()
