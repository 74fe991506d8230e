"""The direct transportation problem (DTP): exact solvers, a warm-started re-solver, and the plan they return.

Rows are task classes (supply a, shape (m,)), columns are drones (demand b, shape (n,)); ``value`` (m, n) is
what one unit of class i done by drone j is worth.  See :func:`solve_transport`.
"""

from swarm_alloc.tp.plan import TransportPlan
from swarm_alloc.tp.solver import METHODS, TransportSolver, solve_transport

__all__ = ["METHODS", "TransportPlan", "TransportSolver", "solve_transport"]
