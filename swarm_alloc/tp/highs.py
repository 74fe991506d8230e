"""HiGHS (dual simplex, presolve off) on the TP as an LP: an exact second method.

Presolve is off because on these dense balanced problems it spends almost all its time finding the one
redundant balance row (7–26× slower).
"""

from __future__ import annotations

import highspy
import numpy as np
from numpy.typing import NDArray

from swarm_alloc.errors import SolverFailure
from swarm_alloc.tp import highs_adapter

Floats = NDArray[np.float64]


def solve_lp(cost: Floats, supply: Floats, demand: Floats) -> tuple[Floats, float, Floats, Floats]:
    """Solve the balanced ``min Σ cost·x`` TP; returns (flows float64 (m, n), cost, alpha (m,), beta (n,)).

    LP: variables x_ij (column i·n + j), rows Σ_j x_ij = a_i (i < m) and Σ_i x_ij = b_j (row m + j).
    The row duals y satisfy y_i + y_{m+j} ≤ cost_ij (reduced costs ≥ 0 at a minimum): alpha, beta = y.
    """
    m, n = cost.shape
    h = highs_adapter.new_highs()  # output off; see highs_adapter for which class
    h.setOptionValue("presolve", "off")
    h.setOptionValue("solver", "simplex")
    index = np.empty((m, n, 2), dtype=np.int32)
    index[:, :, 0] = np.arange(m, dtype=np.int32)[:, None]
    index[:, :, 1] = m + np.arange(n, dtype=np.int32)[None, :]
    bounds = np.concatenate([supply, demand])
    cells = m * n
    # passModel's array form (no HighsLp setters): column-wise, two unit entries per column
    passed = h.passModel(
        cells,
        m + n,
        2 * cells,
        int(highspy.MatrixFormat.kColwise),
        int(highspy.ObjSense.kMinimize),
        0.0,
        cost.ravel(),
        np.zeros(cells),
        np.full(cells, highspy.kHighsInf),
        bounds,
        bounds,
        np.arange(0, 2 * cells, 2, dtype=np.int32),
        index.ravel(),
        np.ones(2 * cells),
        np.zeros(cells, dtype=np.int32),
    )
    if passed != highspy.HighsStatus.kOk:
        raise SolverFailure("HiGHS", f"model rejected ({passed})", m, n)
    h.run()
    status = h.getModelStatus()
    if status != highspy.HighsModelStatus.kOptimal:
        raise SolverFailure("HiGHS", str(h.modelStatusToString(status)), m, n)
    solution = h.getSolution()
    flows = np.asarray(solution.col_value, dtype=np.float64).reshape(m, n)
    duals = np.asarray(solution.row_dual, dtype=np.float64)
    return flows, float(h.getInfo().objective_function_value), duals[:m].copy(), duals[m:].copy()
