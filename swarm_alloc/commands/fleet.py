"""``swarm-alloc fleet arducopter --arducopter PATH --gcs HOST:PORT --mission FILE``: start a mission's fleet.

One ArduCopter SITL process per drone of the mission (its own temporary folder, the drone's system id, home
and instance ``-I``), each sending its MAVLink to the ground station at ``--gcs`` (start ``swarm-alloc gcs
--connect udpin:HOST:PORT`` first). Runs until Ctrl-C or SIGTERM, then stops every vehicle.
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("kind", choices=("arducopter",), help="which autopilot's SITL to start")
    parser.add_argument("--mission", required=True, metavar="FILE",
                        help="a mission file, or a built-in mission's name: one vehicle per drone")
    parser.add_argument("--gcs", required=True, metavar="HOST:PORT", help="where the ground station listens")
    parser.add_argument("--arducopter", metavar="PATH", default=None,
                        help="the ArduCopter SITL binary (default: $SWARM_ALLOC_ARDUCOPTER, else "
                             "../shared/autopilots/arducopter-sitl/arducopter beside the repository)")
    parser.add_argument("--speedup", type=float, default=1.0, metavar="K",
                        help="simulated time runs K × real time (default %(default)s)")
    parser.add_argument("--instance", type=int, default=0, metavar="N",
                        help="the first vehicle's SITL instance (-I N; the others follow; default %(default)s)")


def run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from swarm_alloc.errors import InputFileError
    from swarm_alloc.station.arducopter_fleet import ArduCopterFleet, find_arducopter
    from swarm_alloc.station.session import resolve_mission

    host, sep, port = str(args.gcs).rpartition(":")
    if not sep or not host or not port.isdigit():
        raise InputFileError("--gcs", "", "HOST:PORT, e.g. 127.0.0.1:14550", args.gcs)
    if not args.speedup > 0:
        raise InputFileError("--speedup", "", "a positive number", args.speedup)
    mission = resolve_mission(args.mission)
    binary = find_arducopter(args.arducopter)
    done = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        with ArduCopterFleet(binary, mission, (host, int(port)), speedup=float(args.speedup),
                             first_instance=int(args.instance)) as fleet:
            for sysid, vehicle in fleet.vehicles.items():
                print(f"drone {sysid}: ArduCopter SITL instance {vehicle.instance} (pid {vehicle.popen.pid}) "
                      f"→ {host}:{port}", flush=True)
            print(f"fleet ready: {len(fleet.vehicles)} vehicles; Ctrl-C stops them", flush=True)
            try:
                while not done.wait(0.5):
                    gone = [s for s, v in fleet.vehicles.items() if v.popen.poll() is not None]
                    if gone and len(gone) == len(fleet.vehicles):
                        print("every vehicle exited", flush=True)
                        return 1
            except KeyboardInterrupt:
                pass
    finally:
        signal.signal(signal.SIGTERM, previous)
    print("fleet stopped", flush=True)
    return 0
