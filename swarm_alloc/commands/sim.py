"""``swarm-alloc sim``: a simulated MAVLink fleet (delegates to sitl_mock's own options and main loop).

sitl_mock never imports swarm_alloc; this command only forwards, turning sitl_mock's ``ScenarioError`` into the
ground station's ``InputFileError`` (same path, field, expected, got) so the CLI prints it as one line.
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    from sitl_mock.cli import add_arguments

    add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from sitl_mock.cli import run as run_fleet
    from sitl_mock.errors import ScenarioError
    from swarm_alloc.errors import InputFileError

    try:
        status: int = run_fleet(args)
    except ScenarioError as error:
        raise InputFileError(error.path, error.field, error.expected, error.got) from None
    return status
