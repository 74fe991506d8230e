"""``swarm-alloc solve FILE``: solve one transportation problem written in a TOML file and print the plan.

The file (see ``missions/examples/tp-2x3.toml``)::

    schema = "swarm-alloc/tp"        # optional
    description = "…"                # optional
    value = [[4.0, 1.0, 2.5], [2.0, 3.0, 1.0]]   # m rows (task classes) × n columns (drones)
    supply = [3, 2]                  # m non-negative integers: work units of each class
    demand = [2, 2, 2]               # n non-negative integers: work units each drone can take
    maximize = true                  # optional (default true); false minimizes (value = cost)
    classes = ["inspect", "photo"]   # optional row names
    drones = ["d1", "d2", "d3"]      # optional column names
    unserved_value = 0.0             # optional: value of one unserved unit of supply (number or m numbers)
    unmet_value = 0.0                # optional: value of one unmet unit of demand (number or n numbers)
    method = "auto"                  # optional, as --method
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm_alloc.errors import InputFileError, InvalidProblemError

if TYPE_CHECKING:
    from swarm_alloc.tp import TransportPlan

SCHEMA = "swarm-alloc/tp"
KEYS = (
    "schema",
    "description",
    "value",
    "supply",
    "demand",
    "maximize",
    "classes",
    "drones",
    "unserved_value",
    "unmet_value",
    "method",
)
METHOD_CHOICES = ("auto", "network-simplex", "highs", "assignment", "fictitious-play")


@dataclass(frozen=True)
class ProblemFile:
    """A transportation problem read from a TOML file (plain lists; the solver checks them again)."""

    path: str
    value: list[list[float]]
    supply: list[int]
    demand: list[int]
    maximize: bool = True
    classes: list[str] = field(default_factory=list)
    drones: list[str] = field(default_factory=list)
    unserved_value: float | list[float] = 0.0
    unmet_value: float | list[float] = 0.0
    method: str = "auto"
    description: str = ""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="a TOML file with value, supply, demand (and maximize, names, …)")
    parser.add_argument("--method", choices=METHOD_CHOICES, help="solver (default: the file's, else auto)")
    parser.add_argument("--json", action="store_true", help="print the plan as JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    problem = load_problem(args.file)
    method = args.method or problem.method
    if method == "assignment":
        for key, amounts in (("supply", problem.supply), ("demand", problem.demand)):
            for k, x in enumerate(amounts):
                if x > 1:
                    raise InputFileError(problem.path, f"{key}[{k}]", "0 or 1 for method 'assignment'", x)
    from swarm_alloc.tp import solve_transport

    try:
        plan = solve_transport(
            problem.value,
            problem.supply,
            problem.demand,
            maximize=problem.maximize,
            method=method,
            unserved_value=problem.unserved_value,
            unmet_value=problem.unmet_value,
        )
    except InvalidProblemError as error:  # the file's checks should have caught it; still name the file
        raise InputFileError(problem.path, "", f"a solvable problem ({error})") from None
    if args.json:
        print(json.dumps(plan_as_dict(problem, plan), indent=2))
    else:
        print_plan(problem, plan)
    return 0


def load_problem(path: str | Path) -> ProblemFile:
    """Read and check a problem file; raises :class:`InputFileError` naming the file and the field."""
    import tomllib

    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(name, "", "an existing TOML problem file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputFileError(name, "", f"a readable UTF-8 text file ({error})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputFileError(name, "", f"valid TOML ({error})") from None
    return parse_problem(data, name)


def parse_problem(data: dict[str, Any], path: str = "<problem>") -> ProblemFile:
    """Check the fields of a parsed TOML problem."""
    for key in data:
        if key not in KEYS:
            raise InputFileError(path, key, f"a known key ({', '.join(KEYS)})", key)
    for key in ("value", "supply", "demand"):
        if key not in data:
            raise InputFileError(path, key, "a value (the field is required)")
    schema = data.get("schema", SCHEMA)
    if schema != SCHEMA:
        raise InputFileError(path, "schema", repr(SCHEMA), schema)
    value = _matrix(path, data["value"])
    m = len(value)
    n = len(value[0]) if value else 0
    supply = _amounts(path, "supply", data["supply"], m, "one per row of value")
    demand = _amounts(path, "demand", data["demand"], n, "one per column of value")
    maximize = data.get("maximize", True)
    if not isinstance(maximize, bool):
        raise InputFileError(path, "maximize", "true or false", maximize)
    classes = _names(path, "classes", data.get("classes"), m, "one per row of value")
    drones = _names(path, "drones", data.get("drones"), n, "one per column of value")
    unserved = _dummy(path, "unserved_value", data.get("unserved_value", 0.0), m)
    unmet = _dummy(path, "unmet_value", data.get("unmet_value", 0.0), n)
    method = data.get("method", "auto")
    if method not in METHOD_CHOICES:
        raise InputFileError(path, "method", f"one of {', '.join(METHOD_CHOICES)}", method)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputFileError(path, "description", "a string", description)
    return ProblemFile(path, value, supply, demand, maximize, classes, drones, unserved, unmet, method, description)


def _is_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _matrix(path: str, raw: object) -> list[list[float]]:
    expected = "a list of rows of numbers (m task classes × n drones)"
    if not isinstance(raw, list):
        raise InputFileError(path, "value", expected, raw)
    rows: list[list[float]] = []
    for i, row in enumerate(raw):
        if not isinstance(row, list):
            raise InputFileError(path, f"value[{i}]", "a list of numbers (one row)", row)
        if rows and len(row) != len(rows[0]):
            raise InputFileError(path, f"value[{i}]", f"{len(rows[0])} numbers like value[0]", f"{len(row)} numbers")
        for j, x in enumerate(row):
            if not _is_number(x):
                raise InputFileError(path, f"value[{i}][{j}]", "a finite number", x)
        rows.append([float(x) for x in row])
    return rows


def _amounts(path: str, key: str, raw: object, length: int, what: str) -> list[int]:
    if not isinstance(raw, list):
        raise InputFileError(path, key, f"a list of {length} non-negative integers ({what})", raw)
    if len(raw) != length:
        raise InputFileError(path, key, f"{length} non-negative integers ({what})", f"{len(raw)} numbers")
    out: list[int] = []
    for k, x in enumerate(raw):
        if not _is_number(x) or x < 0 or not float(x).is_integer():
            raise InputFileError(path, f"{key}[{k}]", "a non-negative integer (work units)", x)
        out.append(int(x))
    return out


def _names(path: str, key: str, raw: object, length: int, what: str) -> list[str]:
    if raw is None:
        return []
    if not isinstance(raw, list) or len(raw) != length or not all(isinstance(x, str) for x in raw):
        raise InputFileError(path, key, f"a list of {length} names ({what})", raw)
    return list(raw)


def _dummy(path: str, key: str, raw: object, length: int) -> float | list[float]:
    if _is_number(raw):
        return float(raw)  # type: ignore[arg-type]
    if isinstance(raw, list) and len(raw) == length:
        for k, x in enumerate(raw):
            if not _is_number(x):
                raise InputFileError(path, f"{key}[{k}]", "a finite number", x)
        return [float(x) for x in raw]
    raise InputFileError(path, key, f"a number or a list of {length} numbers", raw)


def _labels(problem: ProblemFile) -> tuple[list[str], list[str]]:
    m, n = len(problem.supply), len(problem.demand)
    rows = problem.classes or [f"class {i}" for i in range(m)]
    cols = problem.drones or [f"drone {j}" for j in range(n)]
    return rows, cols


def plan_as_dict(problem: ProblemFile, plan: TransportPlan) -> dict[str, Any]:
    """The plan as JSON-ready data."""
    rows, cols = _labels(problem)
    return {
        "file": problem.path,
        "method": plan.method,
        "maximize": plan.maximize,
        "objective": plan.objective,
        "duality_gap": plan.duality_gap,
        "classes": rows,
        "drones": cols,
        "flows": plan.flows.tolist(),
        "unserved_supply": plan.unserved_supply.tolist(),
        "unmet_demand": plan.unmet_demand.tolist(),
        "row_potentials": plan.row_potentials.tolist(),
        "col_potentials": plan.col_potentials.tolist(),
    }


def print_plan(problem: ProblemFile, plan: TransportPlan) -> None:
    """The plan as a table (classes × drones, with supply, demand and what is left), then the objective."""
    from rich.console import Console
    from rich.table import Table

    rows, cols = _labels(problem)
    title = problem.description or Path(problem.path).name
    table = Table(title=title, show_footer=False)
    table.add_column("class \\ drone", style="bold")
    for name in cols:
        table.add_column(name, justify="right")
    table.add_column("supply", justify="right", style="dim")
    table.add_column("unserved", justify="right")
    for i, name in enumerate(rows):
        cells = [str(int(x)) if x else "·" for x in plan.flows[i]]
        unserved = int(plan.unserved_supply[i])
        table.add_row(name, *cells, str(problem.supply[i]), str(unserved) if unserved else "·")
    table.add_row("demand", *[str(b) for b in problem.demand], "", "", style="dim")
    table.add_row("unmet", *[str(int(u)) if u else "·" for u in plan.unmet_demand], "", "")
    console = Console(file=sys.stdout, highlight=False, soft_wrap=True, markup=False)
    console.print(table)
    sense = "maximum" if plan.maximize else "minimum"
    quality = "optimal" if plan.exact else f"approximate, within {plan.duality_gap:.6g} of the optimum"
    console.print(f"objective ({sense}): {plan.objective:.6g}  ({quality}; method {plan.method})")
    unserved_total = int(plan.unserved_supply.sum())
    unmet_total = int(plan.unmet_demand.sum())
    if unserved_total:
        detail = ", ".join(f"{rows[i]} {int(k)}" for i, k in enumerate(plan.unserved_supply) if k)
        console.print(f"unserved work: {_units(unserved_total)} ({detail})")
    if unmet_total:
        detail = ", ".join(f"{cols[j]} {int(k)}" for j, k in enumerate(plan.unmet_demand) if k)
        console.print(f"idle capacity: {_units(unmet_total)} ({detail})")


def _units(k: int) -> str:
    return f"{k} unit" if k == 1 else f"{k} units"
