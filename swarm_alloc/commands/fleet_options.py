"""The ``--fleet`` options that ``replay`` and ``demo`` share: which simulated fleet flies the mission."""

from __future__ import annotations

import argparse
from typing import Any


def add_fleet_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("fleet")
    group.add_argument("--fleet", choices=("sitl_mock", "arducopter"), default="sitl_mock",
                       help="who flies: the project's own simulated fleet in lockstep (repeatable; default), or "
                            "ArduCopter's SITL, one process per drone at --speedup × real time")
    group.add_argument("--arducopter", metavar="PATH", default=None,
                       help="the ArduCopter SITL binary (default: $SWARM_ALLOC_ARDUCOPTER, else "
                            "../shared/autopilots/arducopter-sitl/arducopter beside the repository)")
    group.add_argument("--speedup", type=float, default=10.0, metavar="K",
                       help="--fleet arducopter: simulated time runs K × real time (default %(default)s)")
    group.add_argument("--instance", type=int, default=0, metavar="N",
                       help="--fleet arducopter: the first vehicle's SITL instance (-I); the others follow "
                            "(each binds UDP 5501+10·I, TCP 5762+10·I, 5763+10·I; default %(default)s)")


def fleet_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``run_replay``'s fleet keywords from the parsed options."""
    return {"fleet": args.fleet, "arducopter": args.arducopter, "speedup": float(args.speedup),
            "first_instance": int(args.instance)}
