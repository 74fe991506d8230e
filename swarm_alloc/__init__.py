"""swarm_alloc: the ground station's brain and application.

The core (transportation problem, inverse TP estimators, smoothing, situations, plan → task lists) does no I/O;
the application layer (the ground-station process, the CLI, persistence, replays) composes it with ``link``.
The browser console is not imported here: only the composition root :mod:`swarm_alloc.commands` imports
:mod:`swarm_alloc.web` (``swarm_alloc.web.WebOperator``).
"""

from swarm_alloc.errors import InputFileError, InvalidProblemError, PlanEditError, StoreError, SwarmAllocError
from swarm_alloc.learning.audit import Audit, AuditVerdict, audit_power
from swarm_alloc.learning.estimators import BayesEstimator, Estimator, SeedEstimator, make_estimator
from swarm_alloc.learning.estimators import restore as restore_estimator
from swarm_alloc.learning.scores import HeldOut, Scores
from swarm_alloc.learning.simulated_operator import Drift, SimulatedOperator
from swarm_alloc.learning.value_model import OperatorTruth, operator_truth, prior_matrix, value_matrix
from swarm_alloc.mission import Mission, WorkUnit, find_mission, load_mission, parse_mission, work_units
from swarm_alloc.mission.export import write_mission_files
from swarm_alloc.planning.adaptive_loop import AdaptiveLoop, RoundRecord
from swarm_alloc.planning.routes import DroneMission, MissionPlan, plan_missions
from swarm_alloc.planning.situation import DemandReading, DroneSnapshot, FleetSnapshot, Situation, SituationBuilder
from swarm_alloc.planning.smoothing import DemandSmoother, Reading
from swarm_alloc.station.operators import CliOperator, Operator, PlanReview, SimOperator
from swarm_alloc.station.store import Store
from swarm_alloc.study import Study, StudyResult, load_study, run_study
from swarm_alloc.tp import TransportPlan, TransportSolver, solve_transport
from swarm_alloc.tp.optimality import CertificateStack, PlanCertificate, is_optimal, reduced_vector

__all__ = [
    "AdaptiveLoop",
    "Audit",
    "AuditVerdict",
    "BayesEstimator",
    "CertificateStack",
    "CliOperator",
    "DemandReading",
    "DemandSmoother",
    "Drift",
    "DroneMission",
    "DroneSnapshot",
    "Estimator",
    "FleetSnapshot",
    "HeldOut",
    "InputFileError",
    "InvalidProblemError",
    "Mission",
    "MissionPlan",
    "Operator",
    "OperatorTruth",
    "PlanCertificate",
    "PlanEditError",
    "PlanReview",
    "Reading",
    "RoundRecord",
    "Scores",
    "SeedEstimator",
    "SimOperator",
    "SimulatedOperator",
    "Situation",
    "SituationBuilder",
    "Store",
    "StoreError",
    "Study",
    "StudyResult",
    "SwarmAllocError",
    "TransportPlan",
    "TransportSolver",
    "WorkUnit",
    "audit_power",
    "find_mission",
    "is_optimal",
    "load_mission",
    "load_study",
    "make_estimator",
    "operator_truth",
    "parse_mission",
    "plan_missions",
    "prior_matrix",
    "reduced_vector",
    "restore_estimator",
    "run_study",
    "solve_transport",
    "value_matrix",
    "work_units",
    "write_mission_files",
]
