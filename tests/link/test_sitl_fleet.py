"""GroundLink against the simulated fleet (``swarm-alloc sim`` / ``python -m sitl_mock`` as a subprocess; its
MAVLink side is written independently of link).

The lossy case: 20 % loss each way, with duplication and reordering, both flavors; 100 consecutive uploads
(10 vehicles × 10 rounds, the vehicles concurrently) all succeed and every download equals its upload.
"""

from __future__ import annotations

import asyncio
import subprocess
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import sitl_mock.process as sitl_process
from link import CommandRejected, GroundLink, LocalProtocolError, MissionItem, MissionItemReached, items_equivalent

pytestmark = pytest.mark.timeout(240)


def swarm_alloc_sim(args: Sequence[str]) -> sitl_process.FleetProcess:
    """``swarm-alloc sim ARGS`` as a subprocess, once its ready line is out (sitl_mock's launcher class)."""
    popen = subprocess.Popen([sys.executable, "-m", "swarm_alloc", "sim", *args], stdin=subprocess.DEVNULL,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1)
    fleet = sitl_process.FleetProcess(popen, args)
    fleet.wait_ready(sitl_process.READY_TIMEOUT_S)
    return fleet


def _mission(rng: np.random.Generator, sysid: int) -> list[MissionItem]:
    n = int(rng.integers(2, 9))
    lat, lon = 47.3977 + 0.001 * sysid, 8.5456
    return [
        MissionItem.waypoint(i, lat + float(rng.normal(0, 2e-4)), lon + float(rng.normal(0, 2e-4)),
                             float(rng.integers(10, 40)), hold_s=float(rng.integers(0, 3)), current=int(i == 0))
        for i in range(n)
    ]


def _same(flavor: str, sent: list[MissionItem], got: list[MissionItem]) -> bool:
    first = 1 if flavor == "ardupilot" else 0  # ArduPilot returns home as item 0
    return len(sent) == len(got) and all(items_equivalent(a, b) for a, b in zip(sent[first:], got[first:], strict=True))


@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
async def test_100_uploads_over_a_lossy_link_all_succeed_and_download_equal(flavor: str) -> None:
    vehicles, rounds = 10, 10
    async with GroundLink("udpin:127.0.0.1:0", lost_after_s=30) as gl:
        args = ["--drones", str(vehicles), "--gcs", f"127.0.0.1:{gl.local_port}", "--flavor", flavor,
                "--loss", "0.2", "--dup", "0.05", "--reorder", "0.05", "--seed", "11", "--status-s", "0"]
        with swarm_alloc_sim(args):
            await asyncio.gather(*(gl.wait_vehicle(s, 30) for s in range(1, vehicles + 1)))
            failures: list[str] = []
            done = 0

            async def fly(sysid: int) -> None:
                nonlocal done
                rng = np.random.default_rng(sysid)
                for round_ in range(rounds):
                    items = _mission(rng, sysid)
                    await gl.upload_mission(sysid, items, skip_unchanged=False)
                    got = await gl.download_mission(sysid)
                    if not _same(flavor, items, got):
                        failures.append(f"vehicle {sysid} round {round_}: {items} != {got}")
                    done += 1

            await asyncio.gather(*(fly(s) for s in range(1, vehicles + 1)))
            assert done == vehicles * rounds and not failures


@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
async def test_verify_skip_and_fly_a_mission(flavor: str, wait_until: Any) -> None:
    async with GroundLink("udpin:127.0.0.1:0") as gl:
        events = gl.events()
        args = ["--drones", "1", "--gcs", f"127.0.0.1:{gl.local_port}", "--flavor", flavor, "--speedup", "10",
                "--status-s", "0"]
        with sitl_process.start_fleet(args):
            await gl.wait_vehicle(1, 30)
            await wait_until(lambda: gl.telemetry(1).lat_deg is not None)
            home = gl.telemetry(1)
            assert home.lat_deg is not None and home.lon_deg is not None
            items = [MissionItem.waypoint(i, home.lat_deg + 1e-4 * i, home.lon_deg, 10.0, current=int(i == 0))
                     for i in range(4)]
            result = await gl.upload_mission(1, items, verify=True)
            assert result.verified and result.opaque_id != 0
            await wait_until(lambda: gl.telemetry(1).mission_opaque_id == result.opaque_id)
            again = await gl.upload_mission(1, items)
            assert again.skipped and again.opaque_id == result.opaque_id
            changed = await gl.upload_mission(1, [*items[:3], MissionItem.waypoint(3, home.lat_deg, home.lon_deg, 12,)])
            assert not changed.skipped and changed.opaque_id != result.opaque_id
            with pytest.raises(CommandRejected) as refused:
                await gl.command(1, 42999)  # no such command
            assert refused.value.result == mavlink.MAV_RESULT_UNSUPPORTED
            with pytest.raises(LocalProtocolError):
                await gl.set_mode(1, "WARP_DRIVE")
            if flavor == "ardupilot":  # ArduCopter: GUIDED, arm, take off, then MISSION_START flies AUTO
                await gl.set_mode(1, "GUIDED")  # (sitl_mock models GUIDED as its hold mode)
            await gl.arm(1)
            await gl.takeoff(1, 10)
            await gl.start_mission(1)
            await wait_until(lambda: gl.telemetry(1).mode == ("AUTO" if flavor == "ardupilot" else "MISSION"))
            await wait_until(lambda: len(gl.telemetry(1).items_reached) >= 2, timeout=60)
            reached = [e for e in events.pending() if isinstance(e, MissionItemReached)]
            assert reached and reached[0].sysid == 1


async def test_a_signed_fleet_talks_only_with_the_right_key(wait_until: Any) -> None:
    key = bytes(range(100, 132))
    async with GroundLink("udpin:127.0.0.1:0", sign_key=key) as gl, \
            GroundLink("udpin:127.0.0.1:0", sign_key=bytes(32)) as wrong:
        signed = ["--drones", "2", "--sign-key", key.hex(), "--status-s", "0"]
        with swarm_alloc_sim([*signed, "--gcs", f"127.0.0.1:{gl.local_port}"]), \
                sitl_process.start_fleet([*signed, "--gcs", f"127.0.0.1:{wrong.local_port}"]):
            await asyncio.gather(gl.wait_vehicle(1, 30), gl.wait_vehicle(2, 30))
            items = [MissionItem.waypoint(i, 47.0, 8.0 + 1e-4 * i, 10, current=int(i == 0)) for i in range(30)]
            await asyncio.gather(*(gl.upload_mission(s, items, verify=True) for s in (1, 2)))
            assert gl.stats().bad_signatures == 0
            await wait_until(lambda: wrong.stats().bad_signatures >= 4)
            assert wrong.vehicles() == {}


async def test_fence_and_rally_types_and_clear() -> None:
    async with GroundLink("udpin:127.0.0.1:0") as gl:
        with sitl_process.start_fleet(["--drones", "1", "--gcs", f"127.0.0.1:{gl.local_port}", "--status-s", "0"]):
            await gl.wait_vehicle(1, 30)
            corners = [(47.39, 8.54), (47.40, 8.54), (47.40, 8.55), (47.39, 8.55)]
            fence = [MissionItem(i, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                 param1=4, x=round(lat * 1e7), y=round(lon * 1e7), mission_type=1)
                     for i, (lat, lon) in enumerate(corners)]
            rally = [MissionItem(0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_RALLY_POINT,
                                 x=473950000, y=85450000, z=30, mission_type=2)]
            mission = [MissionItem.waypoint(0, 47.395, 8.545, 20, current=1)]
            await gl.upload_mission(1, fence, mission_type=1, verify=True)
            await gl.upload_mission(1, rally, mission_type=2, verify=True)
            await gl.upload_mission(1, mission, verify=True)
            await gl.clear_mission(1, mission_type=1)
            assert await gl.download_mission(1, mission_type=1) == []
            assert len(await gl.download_mission(1, mission_type=2)) == 1  # the others stay
            assert len(await gl.download_mission(1)) == 1
            await gl.clear_mission(1, mission_type=255)
            assert await gl.download_mission(1) == [] and await gl.download_mission(1, mission_type=2) == []
