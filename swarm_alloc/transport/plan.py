"""The result of a transportation-problem solve."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, eq=False)
class TransportPlan:
    """An optimal (or, for ``"fictitious-play"``, approximate) integral plan of a transportation problem.

    Rows are task classes (supply ``a``, shape (m,)), columns are drones (demand ``b``, shape (n,)).

    Attributes:
        flows: int64 (m, n), a vertex (basic) solution; never contains the dummy row/column that closes an
            unbalanced problem.
        objective: Σ value·flows, plus the dummy values times the unserved/unmet units (zero by default).
        row_potentials: float64 (m,), u.  For a maximization u_i + v_j ≥ value_ij everywhere, with equality where
            flows_ij > 0 (for a minimization ≤); with the dummy's potential this proves the plan optimal.
        col_potentials: float64 (n,), v.
        method: the method that actually ran (``"network-simplex"``, ``"highs"``, ``"assignment"``,
            ``"fictitious-play"``, or ``"empty"``).
        unserved_supply: int64 (m,), units of supply a_i − Σ_j flows_ij that no column takes.
        unmet_demand: int64 (n,), units of demand b_j − Σ_i flows_ij that no row fills.
        maximize: whether ``objective`` was maximized.
        duality_gap: an upper bound on how far ``objective`` is from the optimum, in objective units: 0 for the
            exact methods; the game's bound gap for ``"fictitious-play"`` (whose potentials are approximate).
        iterations: the iterations the method ran (simplex pivots are not reported by every solver: 0 there).
    """

    flows: NDArray[np.int64]
    objective: float
    row_potentials: NDArray[np.float64]
    col_potentials: NDArray[np.float64]
    method: str
    unserved_supply: NDArray[np.int64]
    unmet_demand: NDArray[np.int64]
    maximize: bool = True
    duality_gap: float = 0.0
    iterations: int = 0

    @property
    def shape(self) -> tuple[int, int]:
        """(m, n)."""
        m, n = self.flows.shape
        return int(m), int(n)

    @property
    def exact(self) -> bool:
        """Whether the plan is proven optimal (every method but fictitious play)."""
        return self.method != "fictitious-play"
