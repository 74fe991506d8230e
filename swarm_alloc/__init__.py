"""swarm_alloc: the ground station's brain and application.

The core (transportation problem, inverse TP estimators, smoothing, situations, plan → task lists) does no I/O;
the application layer (the ground-station process, the CLI, persistence, replays) composes it with ``link``.
"""

from swarm_alloc.errors import InputFileError, InvalidProblemError, SwarmAllocError
from swarm_alloc.mission_file import Mission, WorkUnit, find_mission, load_mission, parse_mission, work_units
from swarm_alloc.missions import DroneMission, MissionPlan, plan_missions, write_mission_files
from swarm_alloc.operators_io import CliOperator, Operator, PlanReview, SimOperator
from swarm_alloc.situation import DemandReading, DroneSnapshot, FleetSnapshot, Situation, SituationBuilder
from swarm_alloc.smoothing import DemandSmoother, Reading
from swarm_alloc.store import Store, StoreError
from swarm_alloc.study import Study, StudyResult, load_study, run_study
from swarm_alloc.transport import TransportPlan, TransportSolver, solve_transport
from swarm_alloc.value_model import OperatorTruth, operator_truth, prior_matrix, value_matrix
from swarm_alloc.web.operator import PlanEditError, WebOperator

__all__ = [
    "CliOperator",
    "DemandReading",
    "DemandSmoother",
    "DroneMission",
    "DroneSnapshot",
    "FleetSnapshot",
    "InputFileError",
    "InvalidProblemError",
    "Mission",
    "MissionPlan",
    "Operator",
    "OperatorTruth",
    "PlanEditError",
    "PlanReview",
    "Reading",
    "SimOperator",
    "Situation",
    "SituationBuilder",
    "Store",
    "StoreError",
    "Study",
    "StudyResult",
    "SwarmAllocError",
    "TransportPlan",
    "TransportSolver",
    "WebOperator",
    "WorkUnit",
    "find_mission",
    "load_mission",
    "load_study",
    "operator_truth",
    "parse_mission",
    "plan_missions",
    "prior_matrix",
    "run_study",
    "solve_transport",
    "value_matrix",
    "work_units",
    "write_mission_files",
]
