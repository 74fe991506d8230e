"""The ``swarm-alloc`` command line.

Each subcommand lives in its own module that defines ``configure(parser)`` (arguments only, no heavy imports)
and ``run(args) -> int`` (the work; exit status). Register a subcommand by adding one line to ``COMMANDS``.
Any :class:`~swarm_alloc.errors.SwarmAllocError` reaching here is printed as one line, exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from types import ModuleType

from swarm_alloc.errors import SwarmAllocError

#: subcommand name → (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "bench": ("swarm_alloc.commands.bench", "run a benchmark side by side with its peers"),
    "plot": ("swarm_alloc.commands.plot", "draw figures: the 2×3 reduced LPP's feasible region (rof)"),
    "fleet": ("swarm_alloc.commands.fleet", "start a mission's fleet of ArduCopter SITL vehicles, one per drone"),
    "sim": ("swarm_alloc.commands.sim", "run a simulated MAVLink fleet (PX4/ArduPilot flavors, faults, lockstep)"),
    "solve": ("swarm_alloc.commands.solve", "solve a transportation problem from a TOML file and print the plan"),
    "gcs": ("swarm_alloc.commands.gcs", "run the ground station against a fleet (learns from the operator's ratings)"),
    "replay": ("swarm_alloc.commands.replay", "replay a mission end to end: simulated fleet, station and operator"),
    "demo": ("swarm_alloc.commands.demo", "replay the built-in demo mission into ./swarm-alloc-demo/ with a summary"),
    "study": ("swarm_alloc.commands.study", "run many replays (missions × parameter grid × seeds) as tasks on Dask"),
}


def load_command(module_name: str) -> ModuleType:
    """Import a command module and check it has ``configure`` and ``run``."""
    module = importlib.import_module(module_name)
    for attribute in ("configure", "run"):
        if not callable(getattr(module, attribute, None)):
            raise TypeError(f"command module {module_name} has no {attribute}()")
    return module


def add_commands(
    parser: argparse.ArgumentParser, table: dict[str, tuple[str, str]], dest: str, key: str = "_module"
) -> None:
    """Add one subparser per entry of ``table``; the chosen module is stored in ``args.<key>``."""
    subparsers = parser.add_subparsers(dest=dest, required=True, metavar="COMMAND")
    for name, (module_name, help_text) in table.items():
        module = load_command(module_name)
        sub = subparsers.add_parser(name, help=help_text, description=help_text)
        module.configure(sub)
        sub.set_defaults(**{key: module})


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarm-alloc",
        description="A ground station for drone swarms that learns what its operator wants.",
    )
    add_commands(parser, COMMANDS, "command")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args._module.run(args)
    except SwarmAllocError as error:
        print(f"swarm-alloc: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # the reader went away (``swarm-alloc … | head``): say nothing more, as other command-line tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    return status


if __name__ == "__main__":
    sys.exit(main())
