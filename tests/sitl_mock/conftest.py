"""Shared pieces of the sitl_mock tests: a raw MAVLink peer on a UDP socket bound to port 0, and fleets.

``MavClient`` is the tests' own ground station written from the MAVLink specification (pymavlink's codec only),
independent of ``sitl_mock``'s code, so a misreading of the protocol on one side shows up as a failure.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.fleet import FleetOptions
from sitl_mock.runner import RunConfig, RunningFleet, start_in_process
from sitl_mock.scenario import Scenario, scenario_from_options

GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER


class MavClient:
    """A minimal ground station: sends to one vehicle port, receives everything its socket gets."""

    def __init__(self, port: int, *, sign_key: bytes | None = None, sysid: int = GCS_SYSID,
                 compid: int = GCS_COMPID) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.target = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        if sign_key is not None:
            for codec in (self.mav, self.parser):
                codec.signing.secret_key = sign_key
                codec.signing.timestamp = int((time.time() - 1_420_070_400) * 100_000)
            self.mav.signing.sign_outgoing = True
        self.received: list[Any] = []
        self.inbox: list[Any] = []  # received and not yet taken by wait_for

    def send(self, message: Any) -> None:
        self.sock.sendto(message.pack(self.mav), self.target)
        self.mav.seq = (self.mav.seq + 1) % 256

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    def hello(self) -> None:
        """A HEARTBEAT, so the vehicle learns this peer's address."""
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def poll(self, duration: float = 0.05) -> list[Any]:
        """Receive for ``duration`` s; the messages got (also appended to ``received``)."""
        end = time.monotonic() + duration
        got: list[Any] = []
        while True:
            remaining = end - time.monotonic()
            if remaining <= 0:
                break
            self.sock.settimeout(max(0.001, min(0.05, remaining)))
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, BlockingIOError):
                continue
            for message in self.parser.parse_buffer(data) or []:
                if message.get_type() != "BAD_DATA":
                    got.append(message)
        self.received.extend(got)
        self.inbox.extend(got)
        del self.inbox[:-5000]
        return got

    def wait_for(self, kind: str, condition: Callable[[Any], bool] = lambda m: True, timeout: float = 5.0) -> Any:
        """The first message of type ``kind`` meeting ``condition`` (raises AssertionError on timeout)."""
        end = time.monotonic() + timeout
        while True:
            for i, message in enumerate(self.inbox):
                if message.get_type() == kind and condition(message):
                    del self.inbox[i]
                    return message
            if time.monotonic() >= end:
                raise AssertionError(f"no {kind} within {timeout} s")
            self.poll(0.02)

    def command(self, target: int, command: int, *params: float, timeout: float = 5.0) -> Any:
        """COMMAND_LONG to ``target``; its COMMAND_ACK."""
        p = [*params, *([0.0] * (7 - len(params)))]
        self.inbox.clear()
        self.send(mavlink.MAVLink_command_long_message(target, 1, command, 0, *p))
        return self.wait_for("COMMAND_ACK", lambda m: m.command == command and m.get_srcSystem() == target,
                             timeout)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def client_factory() -> Iterator[Callable[..., MavClient]]:
    clients: list[MavClient] = []

    def make(port: int, **kwargs: Any) -> MavClient:
        client = MavClient(port, **kwargs)
        clients.append(client)
        return client

    yield make
    for client in clients:
        client.close()


@pytest.fixture
def fleet_factory() -> Iterator[Callable[..., RunningFleet]]:
    """Start in-process fleets (sockets on 127.0.0.1 port 0); stopped at the end of the test."""
    fleets: list[RunningFleet] = []

    def make(scenario: Scenario | None = None, *, options: FleetOptions | None = None,
             config: RunConfig | None = None, **scenario_options: Any) -> RunningFleet:
        if scenario is None:
            scenario = scenario_from_options(**scenario_options)
        running = start_in_process(scenario, options, config or RunConfig(gcs=None, listen=("127.0.0.1", 0),
                                                                            status_s=0))
        fleets.append(running)
        return running

    yield make
    for running in fleets:
        if not running.runner.closed:
            running.stop()
