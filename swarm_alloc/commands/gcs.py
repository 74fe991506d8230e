"""``swarm-alloc gcs``: the ground station against a fleet (real autopilots, SITL or ``swarm-alloc sim``).

Each decision cycle: snapshot → situation → DTP with the current estimate (or an experiment) → missions →
concurrent uploads → mission start → progress → effect → the operator's rating → estimator update → persisted.
Prints ``listening on URL`` first (with the real port when ``:0`` was asked for), then one line per cycle and
``rating N acknowledged`` once a rating's transaction has committed.
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", required=True, metavar="URL",
                        help="the link: udpin:HOST:PORT (one port for the swarm), udpout:HOST:PORT, tcp:HOST:PORT, "
                             "serial:DEVICE:BAUD")
    parser.add_argument("--mission", required=True, metavar="FILE", help="the mission file (or a built-in name)")
    parser.add_argument("--operator", choices=("sim", "cli", "web"), default="cli",
                        help="who rates the plans: the mission file's simulated operator, you at the terminal, or "
                             "you in the browser console (its URL is printed)")
    parser.add_argument("--db", default="swarm-alloc.db", metavar="PATH",
                        help="the SQLite store (default: %(default)s)")
    parser.add_argument("--resume", action="store_true",
                        help="go on learning from the estimator state of the latest session in --db")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of the estimator and operator (default: the mission's)")
    parser.add_argument("--speedup", type=float, default=1.0, metavar="K",
                        help="the fleet runs K× faster than real time (e.g. `swarm-alloc sim --speedup K`); the "
                             "station's clock follows it (default: 1)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S s of mission time (default: the mission file's duration)")
    parser.add_argument("--sign-key", default=None, metavar="HEX", help="MAVLink 2 signing key, 64 hex digits")
    parser.add_argument("--tlog", default=None, metavar="PATH", help="record all traffic to this .tlog")
    parser.add_argument("--wait", type=float, default=30.0, metavar="S",
                        help="how long to wait for the fleet's vehicles at start (default: %(default)s s)")
    from swarm_alloc.web.options import add_arguments as add_web_arguments

    add_web_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from swarm_alloc.commands.termination import terminated_as_interrupted
    from swarm_alloc.station.session import run_gcs
    from swarm_alloc.web.options import console_of

    operator, console = console_of(args, lambda line: print(line, flush=True))
    with terminated_as_interrupted():  # SIGTERM as Ctrl-C: the run unwinds, the link and the store close
        return run_gcs(args, operator=operator, console=console)
