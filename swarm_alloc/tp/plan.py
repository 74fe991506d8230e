"""The result of a transportation-problem solve."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Potentials = tuple[NDArray[np.float64], NDArray[np.float64]]


class TransportPlan:
    """An optimal (or, for ``"fictitious-play"``, approximate) integral plan of a transportation problem.

    Rows are task classes (supply ``a``, shape (m,)), columns are drones (demand ``b``, shape (n,)).
    Read-only; the arrays are the plan's own (do not modify them).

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

    __slots__ = (
        "_potentials",
        "_source",
        "duality_gap",
        "flows",
        "iterations",
        "maximize",
        "method",
        "objective",
        "unmet_demand",
        "unserved_supply",
    )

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
        setattr_ = object.__setattr__
        setattr_(self, "flows", flows)
        setattr_(self, "objective", objective)
        setattr_(self, "method", method)
        setattr_(self, "unserved_supply", unserved_supply)
        setattr_(self, "unmet_demand", unmet_demand)
        setattr_(self, "maximize", maximize)
        setattr_(self, "duality_gap", duality_gap)
        setattr_(self, "iterations", iterations)
        if row_potentials is not None and col_potentials is not None:
            setattr_(self, "_potentials", (row_potentials, col_potentials))
            setattr_(self, "_source", None)
        elif potentials is not None:
            setattr_(self, "_potentials", None)
            setattr_(self, "_source", potentials)
        else:
            raise TypeError("TransportPlan needs row_potentials and col_potentials, or potentials=")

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
    _source: Callable[[], Potentials] | None

    def _get_potentials(self) -> Potentials:
        potentials = self._potentials
        if potentials is None:
            assert self._source is not None  # __init__ sets one of the two
            potentials = self._source()
            object.__setattr__(self, "_potentials", potentials)
            object.__setattr__(self, "_source", None)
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


_SLOTS = {name: TransportPlan.__dict__[name].__set__ for name in TransportPlan.__slots__}
_SET_FLOWS, _SET_OBJECTIVE, _SET_METHOD = _SLOTS["flows"], _SLOTS["objective"], _SLOTS["method"]
_SET_UNSERVED, _SET_UNMET, _SET_MAXIMIZE = _SLOTS["unserved_supply"], _SLOTS["unmet_demand"], _SLOTS["maximize"]
_SET_GAP, _SET_ITERATIONS = _SLOTS["duality_gap"], _SLOTS["iterations"]
_SET_POTENTIALS, _SET_SOURCE = _SLOTS["_potentials"], _SLOTS["_source"]


def lazy_plan(
    flows: NDArray[np.int64],
    objective: float,
    method: str,
    unserved_supply: NDArray[np.int64],
    unmet_demand: NDArray[np.int64],
    maximize: bool,
    potentials: Callable[[], Potentials],
) -> TransportPlan:
    """``TransportPlan(flows, objective, None, None, method, …, potentials=potentials)`` for the hot path of
    small solves: the slots are set directly (half the cost of ``__init__``'s checks and ``object.__setattr__``)."""
    plan: TransportPlan = object.__new__(TransportPlan)
    _SET_FLOWS(plan, flows)
    _SET_OBJECTIVE(plan, objective)
    _SET_METHOD(plan, method)
    _SET_UNSERVED(plan, unserved_supply)
    _SET_UNMET(plan, unmet_demand)
    _SET_MAXIMIZE(plan, maximize)
    _SET_GAP(plan, 0.0)
    _SET_ITERATIONS(plan, 0)
    _SET_POTENTIALS(plan, None)
    _SET_SOURCE(plan, potentials)
    return plan
