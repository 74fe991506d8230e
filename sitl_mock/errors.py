"""Errors raised by sitl_mock.

    SitlMockError            base of everything the package raises on purpose
    ├── ScenarioError        a scenario file (or option) with a bad or missing field (also a ValueError)
    └── FleetStartError      a fleet subprocess that exited or stayed silent before it was ready

``sitl_mock`` never imports ``swarm_alloc``; the ``swarm-alloc sim`` command turns a ``ScenarioError`` into
the ground station's own ``InputFileError`` (same fields).
"""

from __future__ import annotations


class SitlMockError(Exception):
    """Base class of the errors sitl_mock raises on purpose."""


class ScenarioError(SitlMockError, ValueError):
    """A scenario has a bad field: ``"<path>: <field>: expected <expected>[, got <got>]"``.

    ``field`` is a dotted path into the file (``"vehicles[2].battery_wh"``), or ``""`` for the whole file;
    ``path`` is the file, or ``"<options>"`` when the scenario was built from command-line options.
    """

    def __init__(self, path: str, field: str, expected: str, got: object = None) -> None:
        self.path = path
        self.field = field
        self.expected = expected
        self.got = got
        where = f"{path}: {field}" if field else path
        tail = "" if got is None else f", got {got!r}"
        super().__init__(f"{where}: expected {expected}{tail}")


class FleetStartError(SitlMockError, RuntimeError):
    """The fleet process did not become ready; the message carries its exit status and the tail of stderr."""
