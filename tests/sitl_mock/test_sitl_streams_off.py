"""Telemetry streams a ground station does not read can start switched off (``--no-stream``; replays do)."""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as M

from sitl_mock.cli import add_arguments, build
from sitl_mock.errors import ScenarioError
from sitl_mock.fleet import MAV_CMD_ADVANCE, FleetOptions

OFF = frozenset({M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_HOME_POSITION})


def kinds_in(client: Any, seconds: float, request: int) -> Counter[str]:
    client.inbox.clear()
    client.received.clear()
    client.send(M.MAVLink_command_long_message(1, 1, MAV_CMD_ADVANCE, 0, seconds, request, 0, 0, 0, 0, 0))
    ack = client.wait_for("COMMAND_ACK", lambda m: m.command == MAV_CMD_ADVANCE)
    return Counter(m.get_type() for m in client.received[: client.received.index(ack)])


def test_streams_off_are_not_sent_until_a_ground_station_asks_for_them(
    fleet_factory: Callable[..., Any], client_factory: Callable[..., Any]
) -> None:
    running = fleet_factory(sysids=[1], options=FleetOptions(lockstep=True, streams_off=OFF))
    client = client_factory(running.ports[1])
    client.hello()
    kinds = kinds_in(client, 5.0, 1)
    assert kinds["GPS_RAW_INT"] == 0 and kinds["HOME_POSITION"] == 0
    assert kinds["HEARTBEAT"] == 5 and kinds["SYS_STATUS"] == 5 and kinds["BATTERY_STATUS"] == 5
    ack = client.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT, 0)  # 0: its default rate
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert kinds_in(client, 2.0, 2)["GPS_RAW_INT"] == 2


def test_the_command_line_takes_stream_names_and_refuses_others() -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    _scenario, options, _config = build(parser.parse_args(["--no-stream", "gps_raw_int,HOME_POSITION"]))
    assert options.streams_off == OFF
    with pytest.raises(ScenarioError, match="--no-stream"):
        build(parser.parse_args(["--no-stream", "ATTITUDE"]))
