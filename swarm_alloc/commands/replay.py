"""``swarm-alloc replay MISSION --seed S --out DIR``: fleet, station and simulated operator end to end.

The fleet (``sitl_mock`` as a subprocess on loopback) runs in lockstep virtual time driven by the station, so
the same seed gives the same ``report.json`` (apart from its ``timing`` section). Writes ``report.json``,
``report.html``, ``session.tlog``, ``station.db``, the fleet's scenario and summary, and each drone's last mission
as QGC WPL 110 and ``.plan`` files into DIR.
"""

from __future__ import annotations

import argparse
from typing import Any


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mission", metavar="MISSION", help="a mission file, or a built-in mission's name (demo, …)")
    parser.add_argument("--seed", type=int, default=None, help="the replay's seed (default: the mission's)")
    parser.add_argument("--out", required=True, metavar="DIR", help="the folder to write the replay into")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="replay only the first S s of mission time")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--models-from", metavar="DB", default=None,
                        help="a station database (an earlier replay's station.db, or a gcs --db) whose kept models "
                             "the session may start from or switch back to")
    parser.add_argument("--operator", choices=("sim", "web"), default="sim",
                        help="who rates the plans: the mission file's simulated operator, or you in the browser "
                             "console (its URL is printed; the fleet's virtual time waits for your answers)")
    from swarm_alloc.commands.fleet_options import add_fleet_arguments
    from swarm_alloc.web.options import add_arguments as add_web_arguments

    add_fleet_arguments(parser)
    add_web_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from swarm_alloc.commands.fleet_options import fleet_kwargs
    from swarm_alloc.commands.termination import terminated_as_interrupted
    from swarm_alloc.station.replay import print_summary, run_replay
    from swarm_alloc.web.options import console_of

    operator, console = console_of(args, lambda line: print(line, flush=True))
    with terminated_as_interrupted():  # SIGTERM as Ctrl-C: the run unwinds and stops its fleet
        result = run_replay(args.mission, seed=args.seed, out_dir=Path(args.out), duration=args.duration,
                            progress=not args.no_progress, operator=operator, console=console,
                            models_from=None if args.models_from is None else _existing(args.models_from),
                            **fleet_kwargs(args))
    print_summary(result)
    return 0


def _existing(path: str) -> Any:
    """--models-from: an existing database file (the store would create an empty one)."""
    from pathlib import Path

    from swarm_alloc.errors import InputFileError

    if not Path(path).is_file():
        raise InputFileError(path, "", "an existing station database (--models-from)")
    return Path(path)
