"""swarm-alloc plot rof: the 2×3 reduced LPP's region, its numbered constraints and its optimum."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm_alloc.cli import main
from swarm_alloc.commands.plot import draw_rof, region_vertices


def test_region_vertices_of_a_square() -> None:
    # x ≤ 2, y ≤ 1 (and x, y ≥ 0)
    vertices = region_vertices(np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([2.0, 1.0]))
    assert sorted(map(tuple, vertices.tolist())) == [(0.0, 0.0), (0.0, 1.0), (2.0, 0.0), (2.0, 1.0)]


def test_draws_the_region_and_the_optimum(tmp_path: Path) -> None:
    out = tmp_path / "rof.png"
    drawn = draw_rof([4, 5], [3, 2, 4], np.array([[6.0, 2.0, 3.0], [1.0, 5.0, 4.0]]), str(out))
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert len(drawn["constraints"]) == 6
    # x̃ = (x22, x23) ∈ {x22 ≤ 2, x23 ≤ 4, x22 + x23 ≤ 5, x22 + x23 ≥ 2}: five vertices
    assert len(drawn["vertices"]) == 5
    assert drawn["optimum"] == [2.0, 3.0]


def test_command_rejects_unbalanced_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", "rof", "--supply", "1,1", "--demand", "1,1,1", "--out", str(tmp_path / "x.png")]) == 2
    assert "--supply" in capsys.readouterr().err
    assert main(["plot", "rof", "--no-value", "--out", str(tmp_path / "y.png")]) == 0
