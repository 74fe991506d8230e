"""sitl_mock's own MAVLink 2 framing gives pymavlink's bytes for every message the fleet sends."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as M

from sitl_mock.fleet import Fleet, FleetOptions
from sitl_mock.framing import Framer
from sitl_mock.mavext import MissionAck, MissionCount, MissionCurrent
from sitl_mock.scenario import Scenario, SensorSpec, default_vehicles


def _flown_messages() -> list[Any]:
    """What a 2-drone fleet sends while it arms, takes off and flies a few seconds."""
    scenario = Scenario(vehicles=default_vehicles([1, 7]), classes=3, seed=2,
                        sensors=SensorSpec(noise_sigma=0.4, dropout=0.0, rate_hz=1.0))
    fleet = Fleet(scenario, FleetOptions(lockstep=True))
    out = list(fleet.start())
    for sysid in (1, 7):
        for command, params in ((M.MAV_CMD_COMPONENT_ARM_DISARM, (1,)), (M.MAV_CMD_NAV_TAKEOFF, (0,) * 6 + (9.0,)),
                                (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,))):
            p = [*params, *([0.0] * (7 - len(params)))]
            out += fleet.receive(M.MAVLink_command_long_message(sysid, 1, command, 0, *p), sysid, 0.0)
        out += fleet.receive(M.MAVLink_param_request_list_message(sysid, 1), sysid, 0.0)
    out += fleet.advance(12.0)
    return [message for _sysid, message in out]


def test_every_message_the_fleet_sends_is_framed_as_pymavlink_frames_it() -> None:
    messages = [
        *_flown_messages(),
        M.MAVLink_statustext_message(M.MAV_SEVERITY_INFO, b"unit 3 class 1 done", 0, 0),
        M.MAVLink_mission_item_int_message(1, 190, 4, 6, 16, 0, 1, 2.0, 0.0, 0.0, float("nan"), 473977420,
                                           85455940, 25.0, 0),
        M.MAVLink_mission_request_int_message(255, 190, 0, 0),  # an all-zero payload keeps one byte
        M.MAVLink_command_ack_message(31010, 0, 0, 77, 255, 190),
        M.MAVLink_timesync_message(0, -5),
        MissionAck(255, 190, 0, 0, 0xDEADBEEF), MissionCount(255, 190, 5, 0, 0), MissionCurrent(2, 5, 3, 1, 9, 0, 1),
    ]
    framer = Framer()
    kinds = {m.get_type() for m in messages}
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "BATTERY_STATUS", "NAMED_VALUE_FLOAT", "PARAM_VALUE",
            "AUTOPILOT_VERSION", "MISSION_CURRENT", "COMMAND_ACK"} <= kinds
    for sysid, seq in ((1, 0), (7, 200), (250, 255)):
        ours = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
        theirs = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
        ours.seq = theirs.seq = seq
        for message in messages:
            assert framer.pack(message, ours) == bytes(message.pack(theirs)), message.get_type()
    slow = [kind.__name__ for kind, builder in framer.payloads.items() if builder is None]
    assert slow == []  # every one of them went the fast way


def test_a_signing_encoder_gets_pymavlinks_own_signed_packets() -> None:
    message = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)
    codecs = [M.MAVLink(None, srcSystem=3, srcComponent=1) for _ in range(2)]
    for codec in codecs:
        codec.signing.secret_key = bytes(range(32))
        codec.signing.sign_outgoing = True
        codec.signing.timestamp = 1000
    assert Framer().pack(message, codecs[0]) == bytes(message.pack(codecs[1]))
    packet = Framer().pack(message, codecs[0])
    assert packet[2] & M.MAVLINK_IFLAG_SIGNED and len(packet) == 10 + 9 + 2 + 13  # header, payload, CRC, signature
