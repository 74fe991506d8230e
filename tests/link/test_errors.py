"""link's public API, pinned, and its exception tree: every error is a ``LinkError`` carrying its fields."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import link
from link import (
    FakeClock,
    GroundLink,
    InvalidCommand,
    InvalidMission,
    InvalidSetting,
    LinkClosed,
    LinkError,
    LinkTimeout,
    LocalProtocolError,
    TimeWentBack,
)
from link.codec import MavCodec
from link.mission_transfer import CommandTransfer

GCS = {"own_system": 255, "own_component": 190, "target_system": 1, "target_component": 1}


def test_the_public_api_is_pinned() -> None:
    assert link.__all__ == [
        "ArmedChanged", "Clock", "CodecStats", "CommandRejected", "DownloadResult", "DuplicateSystemId", "Event",
        "EventStream", "EventsDropped", "FakeClock", "GroundLink", "InvalidCommand", "InvalidMission",
        "InvalidSetting", "LinkClosed", "LinkError", "LinkTimeout", "LocalProtocolError", "MavCodec",
        "MissionCurrentChanged", "MissionItem", "MissionItemReached", "MissionRejected", "MissionType",
        "ModeChanged", "MonotonicClock", "NamedValue", "RemoteProtocolError", "StatusText", "TimeWentBack", "Timer",
        "TlogWriter", "TransferCancelled", "TransportError", "UnknownVehicle", "UploadResult", "VehicleFound",
        "VehicleLost", "VehicleTelemetry", "items_equivalent", "mavlink", "parse_url", "validate_mission",
    ]
    for name in link.__all__:
        assert hasattr(link, name), name


def test_the_tree_drawn_in_the_docstring_is_the_class_tree() -> None:
    import link.errors as errors

    assert errors.__doc__ is not None
    drawn: dict[str, str] = {}  # class → its parent in the drawing (by indentation)
    stack: list[tuple[int, str]] = []
    for line in errors.__doc__.splitlines():
        name = line.lstrip(" │├└─").split(" ", 1)[0]
        if not name or not isinstance(getattr(errors, name, None), type):
            continue
        depth = line.index(name)
        while stack and stack[-1][0] >= depth:
            stack.pop()
        if stack:
            drawn[name] = stack[-1][1]
        stack.append((depth, name))
    raised = {name for name, value in vars(errors).items()
              if isinstance(value, type) and issubclass(value, LinkError) and value is not LinkError}
    assert set(drawn) == raised
    for name, parent in drawn.items():
        cls = getattr(errors, name)
        assert getattr(errors, parent) in cls.__bases__, f"{name} is drawn under {parent}"
        assert getattr(link, name) is cls  # every error is public


def test_a_mission_rejection_carries_its_fields() -> None:
    error = link.MissionRejected(mavlink.MAV_MISSION_NO_SPACE, 3, "count")
    assert (error.result, error.sysid, error.stage) == (mavlink.MAV_MISSION_NO_SPACE, 3, "count")
    assert "NO_SPACE" in str(error)
    assert issubclass(link.LinkTimeout, link.LinkError) and issubclass(link.InvalidMission, link.LocalProtocolError)


@pytest.mark.parametrize(
    ("make", "name", "got", "match"),
    [
        (lambda: MavCodec(0, 1), "system_id", 0, r"system_id: expected 1\.\.255, got 0"),
        (lambda: MavCodec(1, 256), "component_id", 256, r"component_id: expected 0\.\.255, got 256"),
        (lambda: MavCodec(sign_key=bytes(31)), "sign_key length", 31, r"sign_key length: expected 32 bytes"),
        (lambda: GroundLink("udpin:127.0.0.1:0", heartbeat_period_s=0), "heartbeat_period_s", 0,
         "heartbeat_period_s: expected a positive number of seconds, got 0"),
        (lambda: GroundLink("udpin:127.0.0.1:0", lost_after_s=-1.0), "lost_after_s", -1.0,
         "lost_after_s: expected a positive number of seconds, got -1.0"),
    ],
)
def test_a_bad_setting_is_an_invalid_setting_and_a_value_error(make: object, name: str, got: object,
                                                                match: str) -> None:
    with pytest.raises(InvalidSetting, match=match) as caught:
        make()  # type: ignore[operator]
    assert isinstance(caught.value, ValueError) and isinstance(caught.value, LinkError)
    assert (caught.value.name, caught.value.got) == (name, got)


def test_a_signing_key_never_appears_in_its_error() -> None:
    key = bytes(range(40, 71))
    with pytest.raises(InvalidSetting) as caught:
        MavCodec(sign_key=key)
    assert key.hex() not in str(caught.value) and repr(key) not in str(caught.value)


def test_a_fake_clock_going_back_is_time_went_back() -> None:
    clock = FakeClock(5.0)
    with pytest.raises(TimeWentBack, match=r"cannot go back: from 5\.0 s to 4\.0 s") as caught:
        clock.advance(-1.0)
    assert (caught.value.now, caught.value.requested) == (5.0, 4.0) and isinstance(caught.value, ValueError)
    with pytest.raises(TimeWentBack, match=r"from 5\.0 s to 2\.5 s"):
        clock.set(2.5)
    assert clock.now() == 5.0


def test_a_command_with_eight_params_is_an_invalid_command() -> None:
    with pytest.raises(InvalidCommand, match=r"command 176: COMMAND_LONG has 7 params, got 8") as caught:
        CommandTransfer(mavlink.MAV_CMD_DO_SET_MODE, [0.0] * 8, **GCS)
    assert caught.value.command == mavlink.MAV_CMD_DO_SET_MODE and "7 params" in caught.value.reason
    assert isinstance(caught.value, LocalProtocolError) and isinstance(caught.value, ValueError)


def test_link_closed_and_link_timeout_carry_their_fields() -> None:
    closed = LinkClosed("waiting for its HEARTBEAT", 4)
    assert (closed.what, closed.sysid) == ("waiting for its HEARTBEAT", 4)
    assert str(closed) == "the link was closed while waiting for its HEARTBEAT (system 4)"
    timeout = LinkTimeout("a HEARTBEAT", 4, 1, 2.5)
    assert isinstance(timeout, TimeoutError) and (timeout.attempts, timeout.waited_s) == (1, 2.5)


def test_invalid_mission_is_still_a_value_error() -> None:
    with pytest.raises(ValueError, match="mission_type"):
        link.validate_mission([], mission_type=7)
    assert issubclass(InvalidMission, ValueError)
