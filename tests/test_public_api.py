"""The public API is pinned: ``swarm_alloc.__all__`` and the error tree of ``swarm_alloc.errors``.

A name added to or dropped from either is a decision: change the list here with it.
"""

from __future__ import annotations

import ast
import pickle
import re
from pathlib import Path

import pytest

import swarm_alloc
import swarm_alloc.errors as errors

PACKAGE = Path(swarm_alloc.__file__).parent

TOP_LEVEL = [
    "AdaptiveLoop", "Audit", "AuditVerdict", "BayesEstimator", "CertificateStack", "CliOperator", "DemandReading",
    "DemandSmoother", "Drift", "DroneMission", "DroneSnapshot", "Estimator", "FleetSnapshot", "HeldOut",
    "InputFileError", "InvalidProblemError", "Mission", "MissionPlan", "Operator", "OperatorTruth",
    "PlanCertificate", "PlanEditError", "PlanReview", "Reading", "RoundRecord", "Scores", "SeedEstimator",
    "SimOperator", "SimulatedOperator", "Situation", "SituationBuilder", "Store", "StoreError", "Study",
    "StudyResult", "SwarmAllocError", "TransportPlan", "TransportSolver", "WorkUnit", "audit_power", "find_mission",
    "is_optimal", "load_mission", "load_study", "make_estimator", "operator_truth", "parse_mission",
    "plan_missions", "prior_matrix", "reduced_vector", "restore_estimator", "run_study", "solve_transport",
    "value_matrix", "work_units", "write_mission_files",
]

ERRORS = [
    "CannotCorrect", "ConsoleNotStarted", "InputFileError", "InvalidArgumentError", "InvalidProblemError",
    "LockstepError", "NoPendingQuestion", "NoPendingReview", "OverrideError", "PlanEditError", "SolverFailure",
    "StartFailed", "StationError", "StoreError", "StudyError", "SwarmAllocError",
]

#: one instance of every error, built from its fields
SAMPLES: list[errors.SwarmAllocError] = [
    errors.SwarmAllocError("something"),
    errors.InvalidProblemError("supply[2]: expected a non-negative integer, got -1.0"),
    errors.PlanEditError("drone 3 cannot do class photo", row=1, column=2),
    errors.NoPendingReview(4, 5),
    errors.NoPendingQuestion(3, 4, issued=True),
    errors.CannotCorrect("cycle 2 is neither flying nor waiting for its rating"),
    errors.InputFileError("m.toml", "fleet.drones[2].battery_wh", "a positive number", -3),
    errors.OverrideError("index [3] of an existing array"),
    errors.InvalidArgumentError("speedup", "> 0", 0.0),
    errors.SolverFailure("HiGHS", "Infeasible", 3, 4),
    errors.StoreError("s.db", "no session 7"),
    errors.StationError("no cycle was planned"),
    errors.LockstepError([1, 2]),
    errors.StartFailed(3, "arming refused: PreArm: Need Position Estimate"),
    errors.StudyError("out", "another study run (process 12) writes into this folder"),
    errors.ConsoleNotStarted("the console's URL"),
]


def test_the_top_level_names_are_pinned() -> None:
    assert sorted(swarm_alloc.__all__) == sorted(TOP_LEVEL) and len(set(swarm_alloc.__all__)) == len(TOP_LEVEL)
    for name in TOP_LEVEL:
        assert getattr(swarm_alloc, name) is not None


def test_the_console_is_not_a_top_level_name() -> None:
    assert not hasattr(swarm_alloc, "WebOperator")
    from swarm_alloc.web import WebOperator  # where it lives

    assert WebOperator.name == "web"


def test_the_error_names_are_pinned_and_defined_in_errors() -> None:
    assert sorted(errors.__all__) == sorted(ERRORS) and len(set(errors.__all__)) == len(ERRORS)
    for name in ERRORS:
        kind = getattr(errors, name)
        assert kind.__module__ == "swarm_alloc.errors" and issubclass(kind, errors.SwarmAllocError)
    assert sorted(type(e).__name__ for e in SAMPLES) == sorted(ERRORS)


def _drawn_tree() -> dict[str, str | None]:
    """name → parent, read from the tree drawn in errors.py's docstring."""
    doc = errors.__doc__ or ""
    parents: dict[str, str | None] = {}
    path: list[str] = []
    root_column = None
    for line in doc.splitlines():
        root = re.match(r"^( *)(SwarmAllocError)\b", line)
        if root:
            root_column = len(root.group(1))
            parents[root.group(2)] = None
            path = [root.group(2)]
            continue
        branch = re.search(r"[├└]── (\w+)", line)
        if branch is None or root_column is None:
            continue
        depth = (branch.start(1) - root_column) // 4
        path = [*path[:depth], branch.group(1)]
        parents[branch.group(1)] = path[depth - 1]
    return parents


def test_the_tree_in_the_docstring_is_the_class_tree() -> None:
    drawn = _drawn_tree()
    assert sorted(drawn) == sorted(ERRORS)
    for name, parent in drawn.items():
        kind = getattr(errors, name)
        if parent is None:
            assert kind.__bases__ == (Exception,)
        else:
            assert kind.__bases__[0] is getattr(errors, parent), f"{name} is drawn under {parent}"


@pytest.mark.parametrize("error", SAMPLES, ids=lambda e: type(e).__name__)
def test_an_error_keeps_its_message_and_fields_through_pickle(error: errors.SwarmAllocError) -> None:
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is type(error) and str(copy) == str(error) and copy.args == error.args
    assert vars(copy) == vars(error)


def test_the_fields_make_the_message() -> None:
    assert str(errors.NoPendingReview(4, None)) == "cycle 4: no rating is asked for it (the console asks about nothing)"
    assert str(errors.LockstepError([1, 2])) == "no vehicle of the fleet acknowledges lockstep advances (tried [1, 2])"
    assert str(errors.SolverFailure("HiGHS", "Infeasible", 3, 4)) == "HiGHS stopped: Infeasible on a 3×4 problem"
    assert str(errors.StudyError("out", "locked")) == "out: locked"
    assert isinstance(errors.OverrideError("x"), ValueError)
    assert isinstance(errors.InvalidArgumentError("speedup", "> 0", 0), ValueError)
    assert isinstance(errors.ConsoleNotStarted("the console's port"), RuntimeError)


def test_the_old_import_locations_give_the_same_classes() -> None:
    from swarm_alloc.station.clock import LockstepError, StationError
    from swarm_alloc.station.store import StoreError
    from swarm_alloc.study.overrides import OverrideError
    from swarm_alloc.study.runner import StudyError
    from swarm_alloc.tp.network_simplex import SolverFailure
    from swarm_alloc.web.console_operator import NoPendingReview, PlanEditError

    assert (LockstepError, StationError, StoreError, OverrideError, StudyError, SolverFailure, NoPendingReview,
            PlanEditError) == (errors.LockstepError, errors.StationError, errors.StoreError, errors.OverrideError,
                               errors.StudyError, errors.SolverFailure, errors.NoPendingReview, errors.PlanEditError)


_RAISABLE_BASES = {"Exception", "BaseException", "ValueError", "RuntimeError", "TypeError", "KeyError",
                   "LookupError", "OSError", "ArithmeticError", *ERRORS}


def test_no_exception_class_is_defined_outside_errors() -> None:
    elsewhere = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path == PACKAGE / "errors.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef):
                bases = {b.id if isinstance(b, ast.Name) else b.attr if isinstance(b, ast.Attribute) else ""
                         for b in node.bases}
                if bases & _RAISABLE_BASES:
                    elsewhere.append(f"{path.relative_to(PACKAGE.parent)}: {node.name}")
    assert elsewhere == []
