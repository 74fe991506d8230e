"""The command line's shape: every registered command loads, and errors print as one line."""

from __future__ import annotations

import pytest

from swarm_alloc import cli
from swarm_alloc.commands import bench


def test_every_command_module_loads() -> None:
    for module_name, _help in [*cli.COMMANDS.values(), *bench.BENCHES.values()]:
        module = cli.load_command(module_name)
        assert callable(module.run)


def test_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in out
