"""The architecture's arrows (DESIGN.md §6): the import contracts of ``[tool.importlinter]`` in pyproject.toml,
checked by ``lint-imports`` — the same check as ``.ci/run``'s, so the README's test command checks it too."""

from __future__ import annotations

import subprocess
import sysconfig
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = ROOT / "pyproject.toml"


def lint_imports() -> Path:
    """The ``lint-imports`` console script of the environment the tests run in (import-linter, the test extra)."""
    script = Path(sysconfig.get_path("scripts")) / "lint-imports"
    assert script.exists(), f"{script} not found: install the test extra (pip install -e '.[test]')"
    return script


def test_the_contracts_cover_the_boundaries_of_the_design() -> None:
    config = tomllib.loads(PYPROJECT.read_text())["tool"]["importlinter"]
    assert set(config["root_packages"]) == {"swarm_alloc", "link", "sitl_mock"}
    assert config["include_external_packages"] is True  # so that asyncio, sqlite3, aiohttp… can be forbidden
    forbidden = {frozenset(c["source_modules"]): set(c["forbidden_modules"])
                 for c in config["contracts"] if c["type"] == "forbidden"}
    core = frozenset({"swarm_alloc.tp", "swarm_alloc.learning", "swarm_alloc.planning", "swarm_alloc.mission"})
    assert {"asyncio", "sqlite3", "aiohttp", "link", "sitl_mock", "swarm_alloc.station", "swarm_alloc.web",
            "swarm_alloc.study", "swarm_alloc.commands", "swarm_alloc.bench"} <= forbidden[core]
    assert {"link", "swarm_alloc"} <= forbidden[frozenset({"sitl_mock"})]
    assert "swarm_alloc" in forbidden[frozenset({"link"})]
    only_commands = [sources for sources, modules in forbidden.items() if modules == {"swarm_alloc.web"}]
    assert len(only_commands) == 1
    assert core | {"swarm_alloc.station", "swarm_alloc.study", "swarm_alloc.bench", "link", "sitl_mock"} \
        <= only_commands[0]
    assert "swarm_alloc.commands" not in only_commands[0]
    assert any(c["type"] == "layers" for c in config["contracts"])


def test_every_import_contract_is_kept() -> None:
    # in the project's folder, where lint-imports reads pyproject.toml; --no-cache: nothing written there
    result = subprocess.run([str(lint_imports()), "--no-cache", "--no-logo"], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, f"lint-imports: a contract is broken\n{result.stdout}{result.stderr}"
    assert "0 broken" in result.stdout, result.stdout
