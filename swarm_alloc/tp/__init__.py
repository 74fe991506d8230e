"""The direct transportation problem (DTP): exact solvers, a warm-started re-solver, and the plan they return.

Rows are task classes (supply a, shape (m,)), columns are drones (demand b, shape (n,)); ``value`` (m, n) is
what one unit of class i done by drone j is worth.  See :func:`solve_transport`.

    solver            solve_transport (auto / assignment / network-simplex / highs / fictitious-play), the
                      warm-started TransportSolver
    plan, problem     the plan with its dual certificate; argument checks and balancing by a dummy row/column
    assignment        all amounts 0/1: scipy's linear_sum_assignment
    network_simplex   POT's network simplex (through pot_adapter), potentials for warm starts (potentials)
    highs             HiGHS with presolve off (through highs_adapter)
    pot_adapter, highs_adapter   the one place each private entry point is used, with a tested public fallback
    reduced_lpp       the seed's reduced LPP (eqs. 6–13); fictitious_play its matrix-game route
    optimality        "is plan X optimal for direction c?" for many c at once (DESIGN §4)
    extended          the extended problem of an unbalanced situation (dummy row and column worth 0)

Pure core: imports nothing of swarm_alloc but ``errors``.
"""

from swarm_alloc.tp.plan import TransportPlan
from swarm_alloc.tp.solver import METHODS, TransportSolver, solve_transport

__all__ = ["METHODS", "TransportPlan", "TransportSolver", "solve_transport"]
