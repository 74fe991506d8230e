"""Errors raised by link.

    LinkError                       base of everything link raises on purpose
    ├── InvalidSetting              a GroundLink or MavCodec argument is out of range (also a ValueError)
    ├── TimeWentBack                a FakeClock was asked to move backwards (also a ValueError)
    ├── LinkTimeout                 the peer stayed silent through every retry (also a TimeoutError)
    ├── LinkClosed                  the link was closed while something waited on it
    ├── MissionRejected             the vehicle answered a mission transfer with a MISSION_ACK error
    ├── CommandRejected             the vehicle answered a COMMAND_LONG with a refusing COMMAND_ACK
    ├── TransferCancelled           a mission transfer was cancelled locally
    ├── UnknownVehicle              no vehicle with that system id has been heard (also a KeyError)
    ├── TransportError              a transport URL is malformed or its endpoint cannot be opened
    ├── LocalProtocolError          we were asked to do something the protocol forbids
    │   ├── InvalidMission          a mission fails validation before its first packet (also a ValueError)
    │   └── InvalidCommand          a COMMAND_LONG that cannot be built, e.g. > 7 params (also a ValueError)
    └── RemoteProtocolError         the peer did something the protocol forbids (e.g. ACK before all items)

The errors that are also ``ValueError`` are the caller's bad arguments: ``except ValueError`` still catches
them. Every message is built from the exception's fields, which stay readable as attributes.
"""

from __future__ import annotations


class LinkError(Exception):
    """Base class of the errors link raises on purpose."""


class InvalidSetting(LinkError, ValueError):
    """Setting ``name`` of a ``GroundLink`` or ``MavCodec`` is out of range: ``expected`` says what it takes,
    ``got`` is what it was given (for a signing key, its length: the key itself is never put in a message)."""

    def __init__(self, name: str, expected: str, got: object) -> None:
        self.name = name
        self.expected = expected
        self.got = got
        super().__init__(f"{name}: expected {expected}, got {got!r}")


class TimeWentBack(LinkError, ValueError):
    """A ``FakeClock`` at ``now`` was asked to move to the earlier time ``requested`` (s)."""

    def __init__(self, now: float, requested: float) -> None:
        self.now = now
        self.requested = requested
        super().__init__(f"a clock cannot go back: from {now!r} s to {requested!r} s")


class LinkTimeout(LinkError, TimeoutError):
    """No answer from ``sysid`` while doing ``what`` after ``attempts`` attempts (``waited_s`` seconds in all)."""

    def __init__(self, what: str, sysid: int | None = None, attempts: int = 1, waited_s: float | None = None) -> None:
        self.what = what
        self.sysid = sysid
        self.attempts = attempts
        self.waited_s = waited_s
        who = "" if sysid is None else f" from system {sysid}"
        waited = "" if waited_s is None else f", {waited_s:.2f} s"
        super().__init__(f"no answer{who} to {what} after {attempts} attempt(s){waited}")


class LinkClosed(LinkError):
    """The link was closed while ``what`` (e.g. waiting for a HEARTBEAT) was under way for system ``sysid``."""

    def __init__(self, what: str, sysid: int | None = None) -> None:
        self.what = what
        self.sysid = sysid
        who = "" if sysid is None else f" (system {sysid})"
        super().__init__(f"the link was closed while {what}{who}")


class MissionRejected(LinkError):
    """The vehicle refused a mission transfer: ``result`` is the MAV_MISSION_RESULT, ``stage`` where it happened.

    ``stage`` is one of ``"count"`` (the MISSION_COUNT of an upload), ``"items"`` (during an upload),
    ``"download"``, ``"clear"``.
    """

    def __init__(self, result: int, sysid: int, stage: str, mission_type: int = 0) -> None:
        self.result = result
        self.sysid = sysid
        self.stage = stage
        self.mission_type = mission_type
        super().__init__(
            f"system {sysid} rejected the mission ({stage}, mission_type {mission_type}): "
            f"{mission_result_name(result)} ({result})"
        )


class CommandRejected(LinkError):
    """The vehicle answered COMMAND_LONG ``command`` with MAV_RESULT ``result`` (not ACCEPTED)."""

    def __init__(self, command: int, result: int, sysid: int) -> None:
        self.command = command
        self.result = result
        self.sysid = sysid
        super().__init__(f"system {sysid} refused command {command}: {command_result_name(result)} ({result})")


class TransferCancelled(LinkError):
    """A mission transfer with ``sysid`` was cancelled locally."""

    def __init__(self, sysid: int, what: str) -> None:
        self.sysid = sysid
        self.what = what
        super().__init__(f"{what} with system {sysid} was cancelled")


class UnknownVehicle(LinkError, KeyError):
    """No vehicle with system id ``sysid`` has been heard on this link."""

    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        super().__init__(f"no vehicle with system id {sysid} has been heard")

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class TransportError(LinkError):
    """The transport ``url`` is malformed or cannot be opened; ``reason`` says why."""

    def __init__(self, url: str, reason: str) -> None:
        self.url = url
        self.reason = reason
        super().__init__(f"transport {url!r}: {reason}")


class LocalProtocolError(LinkError):
    """We were asked to do something the MAVLink protocol forbids; ``reason`` says what."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class InvalidMission(LocalProtocolError, ValueError):
    """A mission fails validation before anything is sent: item ``index``, ``field``, what was ``expected``."""

    def __init__(self, index: int | None, field: str, expected: str, got: object = None) -> None:
        self.index = index
        self.field = field
        self.expected = expected
        self.got = got
        where = "mission" if index is None else f"mission item {index}"
        tail = "" if got is None else f", got {got!r}"
        super().__init__(f"{where}: {field}: expected {expected}{tail}")


class InvalidCommand(LocalProtocolError, ValueError):
    """COMMAND_LONG ``command`` cannot be built as asked; ``reason`` says why (e.g. more than 7 params)."""

    def __init__(self, command: int, reason: str) -> None:
        super().__init__(f"command {command}: {reason}")
        self.command = command
        self.reason = reason


class RemoteProtocolError(LinkError):
    """System ``sysid`` did something the MAVLink protocol forbids; ``reason`` says what."""

    def __init__(self, reason: str, sysid: int | None = None) -> None:
        self.reason = reason
        self.sysid = sysid
        who = "peer" if sysid is None else f"system {sysid}"
        super().__init__(f"{who}: {reason}")


_MISSION_RESULTS = {
    0: "ACCEPTED",
    1: "ERROR",
    2: "UNSUPPORTED_FRAME",
    3: "UNSUPPORTED",
    4: "NO_SPACE",
    5: "INVALID",
    6: "INVALID_PARAM1",
    7: "INVALID_PARAM2",
    8: "INVALID_PARAM3",
    9: "INVALID_PARAM4",
    10: "INVALID_PARAM5_X",
    11: "INVALID_PARAM6_Y",
    12: "INVALID_PARAM7",
    13: "INVALID_SEQUENCE",
    14: "DENIED",
    15: "OPERATION_CANCELLED",
}

_COMMAND_RESULTS = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
    7: "COMMAND_LONG_ONLY",
    8: "COMMAND_INT_ONLY",
    9: "COMMAND_UNSUPPORTED_MAV_FRAME",
}


def mission_result_name(result: int) -> str:
    """The MAV_MISSION_RESULT name of ``result`` without its prefix (``4`` → ``"NO_SPACE"``)."""
    return _MISSION_RESULTS.get(result, "UNKNOWN")


def command_result_name(result: int) -> str:
    """The MAV_RESULT name of ``result`` without its prefix (``4`` → ``"FAILED"``)."""
    return _COMMAND_RESULTS.get(result, "UNKNOWN")
