"""What the ArduCopter SITL tests share: the binary (skip with how to point at one, or fail under CI=true),
MISSION_ITEM_REACHED per vehicle from a tlog, and small missions made from the demo's."""

from __future__ import annotations

import collections
import os
import re
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarm_alloc.station.arducopter_fleet import ENV_VAR, REPO_RELATIVE, default_arducopter

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def arducopter_binary() -> Path:
    """The ArduCopter SITL binary; skips (fails with ``CI=true``) when there is none."""
    path = default_arducopter()
    if path.is_file() and os.access(path, os.X_OK):
        return path
    why = (f"no ArduCopter SITL binary at {path}: set {ENV_VAR}=PATH to one, or put it at {REPO_RELATIVE} "
           "beside the repository")
    if os.environ.get("CI") == "true":
        pytest.fail(why)
    pytest.skip(why)


def items_reached(tlog: Path) -> dict[int, list[int]]:
    """Per vehicle system id, the seqs of its MISSION_ITEM_REACHED in the tlog, in order."""
    data = tlog.read_bytes()
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    reached: dict[int, list[int]] = collections.defaultdict(list)
    i = 0
    while i + 9 < len(data):
        i += 8  # the timestamp
        if data[i] == 0xFD:
            size = data[i + 1] + 12 + (13 if data[i + 2] & 1 else 0)
        elif data[i] == 0xFE:
            size = data[i + 1] + 8
        else:
            raise AssertionError(f"{tlog}: no MAVLink packet at byte {i}")
        for message in parser.parse_buffer(data[i:i + size]) or []:
            if message.get_type() == "MISSION_ITEM_REACHED":
                reached[message.get_srcSystem()].append(message.seq)
        i += size
    return dict(reached)


def ardupilot_demo(folder: Path, drones: int) -> Path:
    """The demo mission with its first ``drones`` drones, every one an ArduPilot vehicle."""
    text = (MISSIONS / "demo.toml").read_text()
    text = text.replace('flavor = "px4"', 'flavor = "ardupilot"')
    head, _, rest = text.partition("[[fleet.drones]]")
    blocks, _, tail = rest.partition("[[classes]]")
    kept = "[[fleet.drones]]".join(blocks.split("[[fleet.drones]]")[:drones])
    tail = re.sub(r"^cells = .*\n", "", tail, flags=re.MULTILINE)  # the operator's likes name other drones
    path = folder / f"ardupilot-{drones}.toml"
    path.write_text(head + "[[fleet.drones]]" + kept + "[[classes]]" + tail)
    return path
