"""``python -m sitl_mock.loadtest``: how much CPU a fleet takes, measured against a UDP sink on loopback.

Starts ``python -m sitl_mock --drones N --rate HZ --gcs 127.0.0.1:<sink>`` for ``--seconds`` of wall time, arms
every vehicle and sends it climbing (a takeoff to 1000 m AMSL keeps it flying), counts what the sink receives,
and prints the fleet's own CPU time (from its "stopped" line), the share of one core and whether virtual time
kept up (its last status line shows the lag). Numbers are noisy on a shared machine.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from collections.abc import Sequence

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.process import start_fleet


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl_mock.loadtest", description=__doc__.splitlines()[0])
    parser.add_argument("--drones", type=int, default=100)
    parser.add_argument("--rate", type=float, default=5.0, help="GLOBAL_POSITION_INT rate, Hz")
    parser.add_argument("--seconds", type=float, default=20.0, help="wall seconds to run")
    parser.add_argument("--in-memory", action="store_true",
                        help="instead: step the fleet without sockets through 60 virtual s (lockstep speed)")
    parser.add_argument("extra", nargs="*", help="more sitl_mock options (after --)")
    args = parser.parse_args(argv)
    if args.in_memory:
        return _in_memory(args.drones, args.rate)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(0.05)
    port = sink.getsockname()[1]
    received = 0
    fleet = start_fleet(["--drones", str(args.drones), "--rate", str(args.rate), "--gcs", f"127.0.0.1:{port}",
                         "--status-s", "2", *args.extra])
    codec = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    for sysid, vehicle_port in fleet.ports.items():  # arm and take off: flying vehicles cost more than parked ones
        for command, params in ((mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)),
                                (mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, 1000.0))):
            p = [*params, *([0.0] * (7 - len(params)))]
            sink.sendto(mavlink.MAVLink_command_long_message(sysid, 1, command, 0, *p).pack(codec),
                        ("127.0.0.1", vehicle_port))
            codec.seq = (codec.seq + 1) % 256
    start = time.monotonic()
    try:
        while time.monotonic() - start < args.seconds:
            try:
                sink.recv(65535)
                received += 1
            except TimeoutError:
                pass
    finally:
        wall = time.monotonic() - start
        status = fleet.stop()
        sink.close()
    stopped: dict[str, object] = next((e for e in reversed(fleet.events) if e.get("event") == "stopped"), {})
    cpu = float(str(stopped.get("cpu_s", "nan")))
    last = fleet.status_lines[-1] if fleet.status_lines else ""
    sys.stdout.write(
        f"{args.drones} vehicles, position {args.rate:g} Hz, {wall:.1f} s wall: fleet CPU {cpu:.2f} s "
        f"= {100 * cpu / wall:.0f} % of one core; sink got {received / wall:.0f} msg/s; exit {status}\n"
        f"last status: {last}\n")
    return 0 if status == 0 else 1


def _in_memory(drones: int, rate: float) -> int:
    """CPU time of 60 virtual seconds of flying vehicles, physics and telemetry built, nothing packed or sent."""
    from sitl_mock.fleet import Fleet, FleetOptions
    from sitl_mock.scenario import scenario_from_options

    scenario = scenario_from_options(sysids=list(range(1, drones + 1)), demand=[20, 20])
    fleet = Fleet(scenario, FleetOptions(lockstep=True, position_rate_hz=rate))
    fleet.start()
    for autopilot in fleet.autopilots.values():
        autopilot.vehicle.arm()
        autopilot.vehicle.takeoff(autopilot.vehicle.spec.home_alt + 20)
    start = time.process_time()
    messages = len(fleet.advance(60.0))
    cpu = time.process_time() - start
    sys.stdout.write(f"{drones} vehicles, position {rate:g} Hz: 60 virtual s in {cpu:.2f} CPU s "
                     f"({60 / cpu:.0f}x real time), {messages} messages built (not packed, not sent)\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
