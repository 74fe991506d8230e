"""The result of a transportation-problem solve."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Potentials = tuple[NDArray[np.float64], NDArray[np.float64]]


class TransportPlan:
    """An optimal (or, for ``"fictitious-play"``, approximate) integral plan of a transportation problem.

    Rows are task classes (supply ``a``, shape (m,)), columns are drones (demand ``b``, shape (n,)).
    Read-only: do not modify its arrays (an assignment's all-zero ``unserved_supply`` and ``unmet_demand`` of a
    square problem are one read-only array, shared by the plans of its size up to 64×64).

    Attributes:
        flows: int64 (m, n), a vertex (basic) solution; never contains the dummy row/column that closes an
            unbalanced problem.
        objective: Σ value·flows, plus the dummy values times the unserved/unmet units (zero by default).
        row_potentials: float64 (m,), u.  For a maximization u_i + v_j ≥ value_ij everywhere, with equality where
            flows_ij > 0 (for a minimization ≤); with the dummy's potential this proves the plan optimal.
            For ``"assignment"`` they are computed on first access (scipy's matching gives none: a Bellman–Ford
            pass over the matching, about the matching's own time again).
        col_potentials: float64 (n,), v.
        method: the method that actually ran (``"network-simplex"``, ``"highs"``, ``"assignment"``,
            ``"fictitious-play"``, or ``"empty"``).
        unserved_supply: int64 (m,), units of supply a_i − Σ_j flows_ij that no column takes.
        unmet_demand: int64 (n,), units of demand b_j − Σ_i flows_ij that no row fills.
        maximize: whether ``objective`` was maximized.
        duality_gap: an upper bound on how far ``objective`` is from the optimum, in objective units: 0 for the
            exact methods; for ``"fictitious-play"`` the bound from its (feasible, approximate) potentials.
        iterations: the iterations the method ran (0 where the solver does not report them).
    """

    flows: NDArray[np.int64]
    objective: float
    method: str
    unserved_supply: NDArray[np.int64]
    unmet_demand: NDArray[np.int64]
    maximize: bool
    duality_gap: float
    iterations: int

    def __init__(
        self,
        flows: NDArray[np.int64],
        objective: float,
        row_potentials: NDArray[np.float64] | None,
        col_potentials: NDArray[np.float64] | None,
        method: str,
        unserved_supply: NDArray[np.int64],
        unmet_demand: NDArray[np.int64],
        maximize: bool = True,
        duality_gap: float = 0.0,
        iterations: int = 0,
        *,
        potentials: Callable[[], Potentials] | None = None,
    ) -> None:
        """Potentials are given directly, or (both ``None``) by ``potentials``, called once on first access."""
        if row_potentials is not None and col_potentials is not None:
            pair, source = (row_potentials, col_potentials), None
        elif potentials is not None:
            pair, source = None, (potentials,)
        else:
            raise TypeError("TransportPlan needs row_potentials and col_potentials, or potentials=")
        _SET(self, "__dict__", {
            "flows": flows, "objective": objective, "method": method, "unserved_supply": unserved_supply,
            "unmet_demand": unmet_demand, "maximize": maximize, "duality_gap": duality_gap, "iterations": iterations,
            "_potentials": pair, "_source": source,
        })  # fmt: skip

    def __reduce__(self) -> tuple[type[TransportPlan], tuple[object, ...]]:
        """Pickle with the potentials computed (a lazy source is a closure)."""
        u, v = self._get_potentials()
        return (
            TransportPlan,
            (
                self.flows,
                self.objective,
                u,
                v,
                self.method,
                self.unserved_supply,
                self.unmet_demand,
                self.maximize,
                self.duality_gap,
                self.iterations,
            ),
        )

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"TransportPlan is read-only (tried to set {name})")

    _potentials: Potentials | None
    #: (function, *its arguments) that computes the potentials on first access; None once they are known
    _source: tuple[object, ...] | None

    def _get_potentials(self) -> Potentials:
        potentials = self._potentials
        if potentials is None:
            assert self._source is not None  # __init__ sets one of the two
            function: Callable[..., Potentials] = self._source[0]  # type: ignore[assignment]
            potentials = function(*self._source[1:])
            self.__dict__["_potentials"] = potentials
            self.__dict__["_source"] = None
        return potentials

    @property
    def row_potentials(self) -> NDArray[np.float64]:
        """u, float64 (m,): see the class docstring."""
        return self._get_potentials()[0]

    @property
    def col_potentials(self) -> NDArray[np.float64]:
        """v, float64 (n,): see the class docstring."""
        return self._get_potentials()[1]

    @property
    def shape(self) -> tuple[int, int]:
        """(m, n)."""
        m, n = self.flows.shape
        return int(m), int(n)

    @property
    def exact(self) -> bool:
        """Whether the plan is proven optimal (every method but fictitious play)."""
        return self.method != "fictitious-play"

    def __repr__(self) -> str:
        m, n = self.shape
        return (
            f"TransportPlan({m}×{n}, objective={self.objective!r}, method={self.method!r}, "
            f"maximize={self.maximize}, unserved={int(self.unserved_supply.sum())}, "
            f"unmet={int(self.unmet_demand.sum())}, flows={self.flows.tolist() if m * n <= 64 else '…'})"
        )


_SET = object.__setattr__
