"""Errors raised by swarm_alloc.

    SwarmAllocError                 base of everything the package raises on purpose
    ├── InvalidProblemError         a transportation problem whose arguments are malformed (also a ValueError)
    └── InputFileError              a file (TOML problem, mission, study) with a bad or missing field
                                    (also a ValueError)

The command line prints any ``SwarmAllocError`` as one line and exits with status 2.
"""

from __future__ import annotations


class SwarmAllocError(Exception):
    """Base class of the errors swarm_alloc raises on purpose."""


class InvalidProblemError(SwarmAllocError, ValueError):
    """A problem's arguments are malformed; the message names the argument and the offending index."""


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
