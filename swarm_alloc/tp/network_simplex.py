"""The network simplex of POT (``ot.emd``'s C++ core): the fastest exact TP solver measured here.

``ot.emd`` itself spends ~60 µs of Python around a ~3 µs solve of a 3×4 problem, so the compiled entry point
is called with the problem already balanced and checked — through :mod:`swarm_alloc.tp.pot_adapter`, the one
module that knows POT's internals (and falls back to ``ot.emd`` when they change).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_alloc.errors import SolverFailure as SolverFailure  # defined in errors; still importable from here
from swarm_alloc.tp import pot_adapter
from swarm_alloc.tp.potentials import repair_null_potentials

Floats = NDArray[np.float64]


def max_iterations(m: int, n: int) -> int:
    """A pivot limit far above what a dense m×n problem needs (POT's default of 100 000 is hit at ≈300×300)."""
    return max(100_000, 50 * (m + n) * max(m, n))


def emd(
    cost: Floats,
    supply: Floats,
    demand: Floats,
    alpha_init: Floats | None = None,
    beta_init: Floats | None = None,
    live: bool = False,
) -> tuple[Floats, float, Callable[[], tuple[Floats, Floats]]]:
    """Solve the balanced ``min Σ cost·x`` TP; returns (flows float64 (m, n), cost, potentials() → (alpha (m,),
    beta (n,))), the potentials computed only when asked for: most solves want the plan alone, and with zero-weight
    nodes the potentials' repair costs more than the solve.

    ``cost`` must be C-contiguous float64; ``alpha_init``/``beta_init`` warm-start the simplex from previous
    potentials.  The potentials are feasible everywhere (those of zero-weight nodes are repaired).  ``live``
    says the caller knows every supply and demand is positive.
    """
    m, n = cost.shape
    if live or (supply.all() and demand.all()):
        flows, total, alpha, beta = _emd(cost, supply, demand, alpha_init, beta_init)
        return flows, total, lambda: (alpha, beta)
    # the C++ core reports zero-weight nodes infeasible: solve on the live rows and columns only
    rows = np.flatnonzero(supply)
    cols = np.flatnonzero(demand)
    sub_flows, total, sub_alpha, sub_beta = _emd(
        np.ascontiguousarray(cost[rows[:, None], cols]),
        supply[rows],
        demand[cols],
        None if alpha_init is None else alpha_init[rows],
        None if beta_init is None else beta_init[cols],
    )
    flows = np.zeros((m, n))
    flows[rows[:, None], cols] = sub_flows

    def potentials() -> tuple[Floats, Floats]:
        alpha = np.zeros(m)
        beta = np.zeros(n)
        alpha[rows] = sub_alpha
        beta[cols] = sub_beta
        return repair_null_potentials(cost, supply, demand, alpha, beta)

    return flows, total, potentials


def positive_flows(cost: Floats, supply: Floats, demand: Floats) -> Floats:
    """The flows (m, n) of the balanced ``min Σ cost·x`` TP whose every supply and demand is positive (cold start)."""
    return _emd(cost, supply, demand, None, None)[0]


def _emd(
    cost: Floats, supply: Floats, demand: Floats, alpha_init: Floats | None, beta_init: Floats | None
) -> tuple[Floats, float, Floats, Floats]:
    m, n = cost.shape
    result: Any = pot_adapter.solve_emd(supply, demand, cost, max_iterations(m, n), 1, alpha_init, beta_init)
    flows, total, alpha, beta, code = result
    if code != 1:
        raise SolverFailure("network simplex", pot_adapter.RESULTS.get(code, str(code)), m, n)
    return flows, float(total), alpha, beta
