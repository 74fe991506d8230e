"""Errors raised by swarm_alloc: one tree, every class defined here.

    SwarmAllocError                 base of everything the package raises on purpose
    ├── InvalidProblemError         a transportation problem whose arguments are malformed (also a ValueError)
    │   ├── PlanEditError           an operator's edited plan the fleet cannot fly (problem, row, column)
    │   ├── NoPendingReview         an answer for a plan the console is not asking about (cycle, asked)
    │   ├── NoPendingQuestion       an answer for a question the console is not asking (question, asked, issued)
    │   └── CannotCorrect           a plan the console cannot take now (its cycle neither flies nor awaits its
    │                               rating, or the estimator learns no corrections)
    ├── InputFileError              a file (TOML problem, mission, study) with a bad or missing field
    │                               (path, field, expected, got; also a ValueError)
    ├── OverrideError               a study's override path that does not fit the mission's data (expected;
    │                               also a ValueError)
    ├── InvalidArgumentError        an argument out of its range (name, expected, got; also a ValueError)
    ├── SolverFailure               an exact TP solver did not reach an optimum (solver, status, m, n)
    ├── StoreError                  the station's database cannot be used (path, problem)
    ├── StationError                the ground station cannot go on (problem)
    │   ├── LockstepError           the lockstep fleet stopped answering advances (tried)
    │   └── StartFailed             a vehicle would not start its mission (sysid, reason)
    ├── StudyError                  a study could not run at all (where, problem)
    └── ConsoleNotStarted           the browser console was asked for its address before it started (asked;
                                    also a RuntimeError)

Each error keeps the fields its message is built from as attributes, so a caller can act on them without
parsing the text (a pickled copy keeps them too). The command line prints any ``SwarmAllocError`` as one
line and exits with status 2.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = [
    "CannotCorrect",
    "ConsoleNotStarted",
    "InputFileError",
    "InvalidArgumentError",
    "InvalidProblemError",
    "LockstepError",
    "NoPendingQuestion",
    "NoPendingReview",
    "OverrideError",
    "PlanEditError",
    "SolverFailure",
    "StartFailed",
    "StationError",
    "StoreError",
    "StudyError",
    "SwarmAllocError",
]


class SwarmAllocError(Exception):
    """Base class of the errors swarm_alloc raises on purpose.

    Pickling keeps the fields (a Dask worker's error reaches the client whole): the copy is rebuilt from
    ``args`` and the attributes, without calling ``__init__`` (whose parameters are the fields, not the message).
    """

    def __reduce__(self) -> tuple[Any, ...]:
        return (_unpickle, (type(self), self.args), self.__dict__)


def _unpickle(kind: type[SwarmAllocError], args: tuple[Any, ...]) -> SwarmAllocError:
    return kind.__new__(kind, *args)  # BaseException.__new__ sets ``args``; the fields come from the state


class InvalidProblemError(SwarmAllocError, ValueError):
    """A problem's arguments are malformed; the message names the argument and the offending index."""


class PlanEditError(InvalidProblemError):
    """An edited plan that the fleet cannot fly for the shown situation.

    ``problem`` (the message) says which line and why; ``row`` (a class index) and ``column`` (a drone index)
    locate the fault in the table when it is one row, one column or one cell (None otherwise).
    """

    def __init__(self, problem: str, *, row: int | None = None, column: int | None = None) -> None:
        self.problem = problem
        self.row = row
        self.column = column
        super().__init__(problem)


class NoPendingReview(InvalidProblemError):
    """An answer for a plan the console is not asking about (already answered, or another cycle).

    ``cycle`` is the cycle the answer is for, ``asked`` the cycle the console asks about (None: nothing).
    """

    def __init__(self, cycle: int, asked: int | None) -> None:
        self.cycle = cycle
        self.asked = asked
        what = "nothing" if asked is None else f"cycle {asked}"
        super().__init__(f"cycle {cycle}: no rating is asked for it (the console asks about {what})")


class NoPendingQuestion(InvalidProblemError):
    """An answer for a question the console is not asking.

    ``question`` the number the answer names; ``asked`` the number of the question asked now (None: none);
    ``issued``: whether that number was ever given out (False: an unknown question, not a late answer).
    """

    def __init__(self, question: int, asked: int | None, *, issued: bool) -> None:
        self.question = question
        self.asked = asked
        self.issued = issued
        what = "nothing" if asked is None else f"question {asked}"
        why = "is no longer asked" if issued else "was never asked"
        super().__init__(f"question {question} {why} (the console asks about {what})")


class CannotCorrect(InvalidProblemError):
    """A plan the console cannot take now: its cycle is neither flying nor waiting for its rating, or the
    estimator does not learn corrections (the message says which)."""


class InputFileError(SwarmAllocError, ValueError):
    """A file has a bad field.

    The message is built from the fields: ``"<path>: <field>: expected <expected>[, got <got>]"``.
    ``field`` is a dotted path into the file (``"fleet.drones[2].battery_wh"``), or ``""`` for the whole file.
    """

    def __init__(self, path: str, field: str, expected: str, got: object = None) -> None:
        self.path = path
        self.field = field
        self.expected = expected
        self.got = got
        where = f"{path}: {field}" if field else path
        tail = "" if got is None else f", got {got!r}"
        super().__init__(f"{where}: expected {expected}{tail}")


class OverrideError(SwarmAllocError, ValueError):
    """An override path that does not fit the mission's data; ``expected`` (the message) says what would."""

    def __init__(self, expected: str) -> None:
        self.expected = expected
        super().__init__(expected)


class InvalidArgumentError(SwarmAllocError, ValueError):
    """An argument out of its range: ``"<name>: expected <expected>, got <got>"``."""

    def __init__(self, name: str, expected: str, got: object) -> None:
        self.name = name
        self.expected = expected
        self.got = got
        super().__init__(f"{name}: expected {expected}, got {got!r}")


class SolverFailure(SwarmAllocError):
    """An exact solver did not reach an optimal solution (a bug or a limit, never the user's input).

    ``solver`` names it (``"network simplex"``, ``"HiGHS"``), ``status`` is what it reported, (m, n) the shape.
    """

    def __init__(self, solver: str, status: str, m: int, n: int) -> None:
        self.solver = solver
        self.status = status
        self.m = m
        self.n = n
        super().__init__(f"{solver} stopped: {status} on a {m}×{n} problem")


class StoreError(SwarmAllocError):
    """The database cannot be used: not SQLite, from a newer schema, or a lookup found nothing."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}")


class StationError(SwarmAllocError):
    """The ground station cannot go on: the link failed, or no vehicle of the mission answers (``problem``)."""

    def __init__(self, problem: str) -> None:
        self.problem = problem
        super().__init__(problem)


class LockstepError(StationError):
    """The lockstep fleet stopped answering ``advance`` requests; ``tried`` are the clock masters tried."""

    def __init__(self, tried: Sequence[int]) -> None:
        self.tried = tuple(tried)
        super().__init__(f"no vehicle of the fleet acknowledges lockstep advances (tried {list(self.tried)})")


class StartFailed(StationError):
    """Vehicle ``sysid`` would not start its mission; ``reason`` is the last thing it said or did."""

    def __init__(self, sysid: int, reason: str) -> None:
        self.sysid = sysid
        self.reason = reason
        super().__init__(f"drone {sysid}: mission not started: {reason}")


class StudyError(SwarmAllocError):
    """The study could not run at all: ``where`` (its folder, the scheduler's address) and ``problem``."""

    def __init__(self, where: str, problem: str) -> None:
        self.where = where
        self.problem = problem
        super().__init__(f"{where}: {problem}")


class ConsoleNotStarted(SwarmAllocError, RuntimeError):
    """The console's ``asked`` (its URL, its port) is only known once ``start()`` has bound the port."""

    def __init__(self, asked: str) -> None:
        self.asked = asked
        super().__init__(f"{asked}: the console is not started")
