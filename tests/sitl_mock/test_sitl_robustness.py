"""The fleet does not crash on random messages: every odd command gets an answer, nothing raises."""

from __future__ import annotations

import math
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from sitl_mock.fleet import MAV_CMD_ADVANCE, Fleet, FleetOptions
from sitl_mock.scenario import scenario_from_options

CODEC = M.MAVLink(None, srcSystem=255, srcComponent=190)
FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), st.integers(-3, 300).map(float))
COMMANDS = st.sampled_from([
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_MISSION_START, M.MAV_CMD_DO_SET_MISSION_CURRENT, M.MAV_CMD_SET_MESSAGE_INTERVAL,
    M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_ADVANCE, 12345,
])


def arrive(message: Any) -> Any:
    """``message`` as a ground station sends it (each packet its own sequence number)."""
    (parsed,) = M.MAVLink(None).parse_buffer(message.pack(CODEC))
    CODEC.seq = (CODEC.seq + 1) % 256
    return parsed


def command_long(command: int, params: list[float], target: int) -> Any:
    return M.MAVLink_command_long_message(target, 1, command, 0, *params)


def command_int(command: int, params: list[float], target: int) -> Any:
    x, y = (0 if not math.isfinite(v) else max(-2**31, min(2**31 - 1, int(v * 1e7))) for v in params[4:6])
    return M.MAVLink_command_int_message(target, 1, M.MAV_FRAME_GLOBAL_INT, command, 0, 0, *params[:4], x, y,
                                         params[6])


MESSAGES = st.one_of(
    st.builds(command_long, COMMANDS, st.lists(FLOATS, min_size=7, max_size=7), st.sampled_from([0, 1, 2])),
    st.builds(command_int, COMMANDS, st.lists(FLOATS, min_size=7, max_size=7), st.sampled_from([0, 1])),
    st.builds(lambda mode, base: M.MAVLink_set_mode_message(1, base, mode), st.integers(0, 2**32 - 1),
              st.integers(0, 255)),
    st.builds(lambda seq: M.MAVLink_mission_set_current_message(1, 1, seq), st.integers(0, 65535)),
    st.builds(lambda name, value: M.MAVLink_param_set_message(1, 1, name, value, M.MAV_PARAM_TYPE_REAL32),
              st.sampled_from([b"MIS_TAKEOFF_ALT", b"MPC_XY_CRUISE", b"NAV_ACC_RAD", b"RTL_RETURN_ALT", b"X"]),
              FLOATS),
    st.builds(lambda index: M.MAVLink_param_request_read_message(1, 1, b"", index), st.integers(-1, 100)),
    st.builds(lambda seq, cmd, frame: M.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, 0, 0, 0, 0,
                                                                         473977420, 85455940, 10.0, 0),
              st.integers(0, 3), st.sampled_from([16, 22, 21, 20, 177, 178, 19]), st.sampled_from([0, 3, 6, 2])),
    st.builds(lambda n: M.MAVLink_mission_count_message(1, 1, n, 0), st.integers(0, 3)),
)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(MESSAGES, st.integers(0, 3)), max_size=25), st.sampled_from(["px4", "ardupilot"]),
       st.booleans())
def test_does_not_crash_on_random_messages_and_answers_every_command(
        steps: list[tuple[Any, int]], flavor: str, lockstep: bool) -> None:
    scenario = scenario_from_options(sysids=[1, 2], demand=[2, 1], flavor=flavor, seed=1)
    fleet = Fleet(scenario, FleetOptions(lockstep=lockstep, ardupilot_ready_s=0.0))
    fleet.start()
    for message, n_steps in steps:
        message = arrive(message)
        if message.get_type() == "COMMAND_LONG" and message.command == MAV_CMD_ADVANCE:
            message.param1 = min(message.param1, 5.0) if math.isfinite(message.param1) else message.param1
        out = fleet.receive(message, None, 0.0)
        if message.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
            acks = [m for _, m in out if m.get_type() == "COMMAND_ACK" and m.command == message.command]
            expected = 2 if message.target_system == 0 else 1
            assert len(acks) == expected
        for _ in range(n_steps):
            fleet.step()
        fleet.poll(1.0)
    summary = fleet.summary()
    assert all(0.0 <= v["battery_remaining"] <= 1.0 for v in summary["vehicles"])
    assert all(math.isfinite(v["lat"]) and math.isfinite(v["alt"]) for v in summary["vehicles"])
