"""swarm_alloc: the ground station's brain and application.

The core (transportation problem, inverse TP estimators, smoothing, situations, plan → task lists) does no I/O;
the application layer (the ground-station process, the CLI, persistence, replays) composes it with ``link``.
"""

from swarm_alloc.errors import InputFileError, InvalidProblemError, SwarmAllocError
from swarm_alloc.transport import TransportPlan, TransportSolver, solve_transport

__all__ = [
    "InputFileError",
    "InvalidProblemError",
    "SwarmAllocError",
    "TransportPlan",
    "TransportSolver",
    "solve_transport",
]
