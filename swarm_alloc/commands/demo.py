"""``swarm-alloc demo``: a replay of the built-in ``demo`` mission into ``./swarm-alloc-demo/``, with a summary."""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="swarm-alloc-demo", metavar="DIR",
                        help="where to write (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=None, help="the replay's seed (default: the mission's)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from swarm_alloc.commands.fleet_options import add_fleet_arguments

    add_fleet_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from swarm_alloc.commands.fleet_options import fleet_kwargs
    from swarm_alloc.station.replay import print_summary, run_replay

    result = run_replay("demo", seed=args.seed, out_dir=Path(args.out), progress=not args.no_progress,
                        **fleet_kwargs(args))
    print_summary(result)
    return 0
