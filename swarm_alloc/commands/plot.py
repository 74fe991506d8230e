"""``swarm-alloc plot rof``: the seed paper's Fig. 1 — the feasible region of the 2×3 reduced LPP.

For a 2×3 situation the reduced LPP (eqs. 9–13) has two free cells x̃ = (x_22, x_23).  The figure shades the
region of feasibility, draws and numbers each constraint line — 1: (10) x_11 ≥ 0, 2: (11) x_21 ≥ 0, 3–4: (12)
x_12, x_13 ≥ 0, 5–6: x_22, x_23 ≥ 0 — marks the integral points, and, given a value matrix, the objective
direction c̃ and the optimal vertex with the outward normals of its active constraints (eq. 14's NVULs).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from swarm_alloc.errors import InvalidProblemError

DEFAULT_SUPPLY = "4,5"
DEFAULT_DEMAND = "3,2,4"
DEFAULT_VALUE = "6,2,3;1,5,4"


def _ints(text: str, name: str, count: int) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise InvalidProblemError(f"--{name}: expected {count} comma-separated integers, got {text!r}") from None
    if len(values) != count or any(v < 0 for v in values):
        raise InvalidProblemError(f"--{name}: expected {count} comma-separated integers ≥ 0, got {text!r}")
    return values


def _matrix(text: str) -> np.ndarray:
    try:
        rows = [[float(v) for v in row.split(",")] for row in text.split(";")]
        c = np.array(rows, dtype=np.float64)
    except ValueError:
        raise InvalidProblemError(f"--value: expected 2 rows of 3 numbers like '6,2,3;1,5,4', got {text!r}") from None
    if c.shape != (2, 3) or not np.all(np.isfinite(c)):
        raise InvalidProblemError(f"--value: expected 2 rows of 3 finite numbers, got {text!r}")
    return c


def configure(parser: argparse.ArgumentParser) -> None:
    figures = parser.add_subparsers(dest="figure", required=True, metavar="FIGURE")
    rof = figures.add_parser("rof", help="the feasible region of the 2×3 reduced LPP (the seed's Fig. 1)")
    rof.add_argument("--supply", default=DEFAULT_SUPPLY, help=f"a_1,a_2 (default {DEFAULT_SUPPLY})")
    rof.add_argument("--demand", default=DEFAULT_DEMAND, help=f"b_1,b_2,b_3 (default {DEFAULT_DEMAND})")
    rof.add_argument("--value", default=DEFAULT_VALUE, help=f"C as 'c11,c12,c13;c21,c22,c23' (default {DEFAULT_VALUE})")
    rof.add_argument("--no-value", action="store_true", help="draw the region only")
    rof.add_argument("--out", default="rof.png", help="the PNG to write (default rof.png)")


def _xy(point: np.ndarray) -> tuple[float, float]:
    return float(point[0]), float(point[1])


def region_vertices(a_ub: np.ndarray, b_ub: np.ndarray) -> np.ndarray:
    """Vertices (k, 2), counter-clockwise, of {x ∈ R² : a_ub x ≤ b_ub, x ≥ 0}."""
    a = np.vstack([a_ub, -np.eye(2)])
    b = np.concatenate([b_ub, [0.0, 0.0]])
    points = []
    for i in range(len(a)):
        for j in range(i + 1, len(a)):
            m = a[[i, j]]
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            p = np.linalg.solve(m, b[[i, j]])
            if np.all(a @ p <= b + 1e-9):
                points.append(p)
    if not points:
        return np.zeros((0, 2))
    pts = np.unique(np.round(np.array(points), 9), axis=0)
    centre = pts.mean(axis=0)
    order = np.argsort(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]))
    out: np.ndarray = pts[order]
    return out


def draw_rof(supply: list[int], demand: list[int], value: np.ndarray | None, out: str) -> dict[str, Any]:
    """Draw the figure; returns what it drew (vertices, optimum) for the caller and tests."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarm_alloc.tp.optimality import plan_normals
    from swarm_alloc.tp.reduced_lpp import reduce_problem

    if sum(supply) != sum(demand):
        raise InvalidProblemError(f"--supply, --demand: expected equal totals, got {sum(supply)} and {sum(demand)}")
    lpp = reduce_problem(np.zeros((2, 3)) if value is None else value, supply, demand)
    vertices = region_vertices(lpp.a_ub, lpp.b_ub)
    if vertices.size == 0:
        raise InvalidProblemError("--supply, --demand: the reduced LPP has no feasible point")
    a = np.vstack([lpp.a_ub, -np.eye(2)])
    b = np.concatenate([lpp.b_ub, [0.0, 0.0]])
    names = ["(10) x₁₁ ≥ 0", "(11) x₂₁ ≥ 0", "(12) x₁₂ ≥ 0", "(12) x₁₃ ≥ 0", "x₂₂ ≥ 0", "x₂₃ ≥ 0"]
    hi = float(max(supply + demand)) + 1.0
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.fill(vertices[:, 0], vertices[:, 1], color="#cfe3f6", label="region of feasibility")
    t = np.linspace(-1.0, hi, 2)
    for k, (row, rhs) in enumerate(zip(a, b, strict=True)):
        if abs(row[1]) > 1e-12:
            xs, ys = t, (rhs - row[0] * t) / row[1]
        else:
            xs, ys = np.full(2, rhs / row[0]), t
        ax.plot(xs, ys, color="#555555", lw=1)
        # labels spread along their lines so that crossing lines keep their numbers apart
        share = 0.15 + 0.13 * k
        mid = np.clip(np.array([xs[0] + share * (xs[1] - xs[0]), ys[0] + share * (ys[1] - ys[0])]), -0.3, hi - 0.3)
        ax.annotate(
            str(k + 1),
            _xy(mid),
            fontsize=12,
            weight="bold",
            color="#aa2222",
            ha="center",
            va="center",
            bbox={"boxstyle": "circle", "fc": "white", "ec": "#aa2222"},
        )
    grid = np.array([(i, j) for i in range(int(hi) + 1) for j in range(int(hi) + 1)], dtype=np.float64)
    inside = grid[np.all(grid @ a.T <= b + 1e-9, axis=1)]
    ax.plot(inside[:, 0], inside[:, 1], "k.", ms=4)
    drawn: dict[str, Any] = {"vertices": vertices.tolist(), "constraints": names}
    if value is not None:
        from swarm_alloc.tp import solve_transport

        plan = solve_transport(value, supply, demand).flows
        best = plan[1, 1:].astype(np.float64)
        c = lpp.c_tilde.ravel()
        ax.plot(*best, "o", color="#d62728", ms=9, label=f"optimum x̃ = ({best[0]:.0f}, {best[1]:.0f})")
        scale = 0.25 * hi / max(float(np.linalg.norm(c)), 1e-12)
        ax.annotate("", _xy(best + scale * c), _xy(best), arrowprops={"arrowstyle": "->", "color": "#d62728", "lw": 2})
        tip = _xy(best + scale * c)
        ax.text(tip[0], tip[1], "  c̃", color="#d62728")
        for normal in plan_normals(plan):
            ax.annotate(
                "",
                _xy(best + 0.12 * hi * normal),
                _xy(best),
                arrowprops={"arrowstyle": "->", "color": "#2ca02c", "lw": 1.2},
            )
        ax.plot([], [], color="#2ca02c", label="active normals (eq. 14)")
        drawn["optimum"] = best.tolist()
        drawn["plan"] = plan.tolist()
    ax.set_xlim(-0.5, hi)
    ax.set_ylim(-0.5, hi)
    ax.set_xlabel("x₂₂")
    ax.set_ylabel("x₂₃")
    ax.set_aspect("equal")
    ax.set_title(f"Reduced LPP of the 2×3 TP, a = {tuple(supply)}, b = {tuple(demand)}")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return drawn


def run(args: argparse.Namespace) -> int:
    supply = _ints(args.supply, "supply", 2)
    demand = _ints(args.demand, "demand", 3)
    value = None if args.no_value else _matrix(args.value)
    drawn = draw_rof(supply, demand, value, args.out)
    print(
        f"{args.out}: region with {len(drawn['vertices'])} vertices"
        + (f", optimum x̃ = {tuple(drawn['optimum'])}" if "optimum" in drawn else "")
    )
    return 0
