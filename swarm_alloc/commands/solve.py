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

Values (and the unserved/unmet values) must lie in [−1e15, 1e15] (:data:`swarm_alloc.tp.problem.MAX_VALUE`),
amounts be whole numbers up to 2**52. A big ``value`` (2000 × 2000: 27 MB) is read by a fast path — the array's
text, when it holds nothing but numbers, goes to the C JSON decoder and numpy instead of ``tomllib`` (whose
pure-Python parse of it took 12–18 s); anything else in it (comments, ``+1``, ``inf``, ``1_000``) is read by
``tomllib`` as before, so every TOML file means what it meant. A plan bigger than :data:`TABLE_ROWS` ×
:data:`TABLE_COLUMNS` is printed as a summary; ``--json`` (or ``--table``) prints all of it.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm_alloc.errors import InputFileError, InvalidProblemError
from swarm_alloc.tp.problem import MAX_TOTAL, MAX_VALUE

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
#: plans with more task classes (rows) or drones (columns) than this print as a summary, not a table
TABLE_ROWS = 50
TABLE_COLUMNS = 20
#: at most this many classes (drones) are named in the unserved-work (idle-capacity) line
NAMED = 10


@dataclass(frozen=True)
class ProblemFile:
    """A transportation problem read from a TOML file (value as (m, n) float64; the solver checks it again)."""

    path: str
    value: np.ndarray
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
    parser.add_argument("--table", action="store_true",
                        help=f"print the whole table even when the plan has more than {TABLE_ROWS} classes or "
                             f"{TABLE_COLUMNS} drones (default: a summary then)")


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
        sys.stdout.write(json_text(plan_as_dict(problem, plan)))
    elif args.table or (len(problem.supply) <= TABLE_ROWS and len(problem.demand) <= TABLE_COLUMNS):
        print_plan(problem, plan)
    else:
        print_summary(problem, plan)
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
    data = _fast_read(text)
    if data is None:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise InputFileError(name, "", f"valid TOML ({error})") from None
    return parse_problem(data, name)


#: a top-level ``value = [`` at the start of a line
_VALUE_KEY = re.compile(r"^value[ \t]*=[ \t]*(?=\[)", re.MULTILINE)
#: what the fast path leaves to tomllib: a table header or a multi-line string before the key
_TABLE_OR_LONG_STRING = re.compile(r"^[ \t]*\[|\"\"\"|\'\'\'", re.MULTILINE)
#: the first character no array of plain numbers holds (strings, comments, inf, nan, 1_000, 0x…, dates)
_NOT_NUMERIC = re.compile(r"[^0-9eE.+\-,\[\] \t\r\n]")
#: an array of arrays of plain numbers, with TOML's optional trailing commas
_MATRIX = re.compile(r"\[\s*(?:\[[^\[\]]*\]\s*(?:,\s*)?)*\]")
_TRAILING_COMMA = re.compile(r",(\s*\])")


def _fast_read(text: str) -> dict[str, Any] | None:
    """The file's data with ``value`` as float64 (m, n), read without tomllib's slow parse of it; None when
    the file is not of the plain shape this path reads exactly as tomllib would (tomllib then reads it all)."""
    import tomllib

    key = _VALUE_KEY.search(text)
    if key is None or _TABLE_OR_LONG_STRING.search(text, 0, key.start()):
        return None
    other = _NOT_NUMERIC.search(text, key.end())
    matrix = _MATRIX.match(text, key.end(), len(text) if other is None else other.start())
    if matrix is None:
        return None
    try:  # JSON numbers are TOML numbers of the same value; TOML's own extras (+1, 1_0) fail here → tomllib
        rows = json.loads(_TRAILING_COMMA.sub(r"\1", matrix.group()))
        rest = tomllib.loads(f"{text[:key.start()]}value = []{text[matrix.end():]}")
    except (ValueError, RecursionError):  # tomllib.TOMLDecodeError is a ValueError
        return None
    if rest.get("value") != []:
        return None
    rest["value"] = rows
    return rest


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
    m, n = value.shape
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
    """A finite int or float (not a bool); an int of any size is finite."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return False
    return isinstance(x, int) or math.isfinite(x)


#: what a value (or dummy value) must be, in words
IN_RANGE = f"a number in [-{MAX_VALUE:g}, {MAX_VALUE:g}]"


def _in_range(x: int | float) -> bool:
    return -MAX_VALUE <= x <= MAX_VALUE


def _matrix(path: str, raw: object) -> np.ndarray:
    """``value`` as float64 (m, n): one pass in numpy when it is right, the slow loop only to name a bad entry."""
    expected = "a list of rows of numbers (m task classes × n drones)"
    if not isinstance(raw, list):
        raise InputFileError(path, "value", expected, raw)
    if not raw:
        return np.zeros((0, 0))
    if all(type(row) is list for row in raw) and len({len(row) for row in raw}) == 1 \
            and all({type(x) for x in row} <= {int, float} for row in raw):  # type(): a bool is no number here
        try:
            array = np.array(raw, dtype=np.float64)
        except OverflowError:  # an integer beyond float: named below
            pass
        else:
            if array.size == 0 or (np.isfinite(array).all() and np.abs(array).max() <= MAX_VALUE):
                return array
    for i, row in enumerate(raw):
        if not isinstance(row, list):
            raise InputFileError(path, f"value[{i}]", "a list of numbers (one row)", row)
        if len(row) != len(raw[0]):
            raise InputFileError(path, f"value[{i}]", f"{len(raw[0])} numbers like value[0]", f"{len(row)} numbers")
        for j, x in enumerate(row):
            if not _is_number(x):
                raise InputFileError(path, f"value[{i}][{j}]", "a finite number", x)
            if not _in_range(x):
                raise InputFileError(path, f"value[{i}][{j}]", IN_RANGE, x)
    raise InputFileError(path, "value", expected, "a table numpy cannot read")  # not reached: named above


def _amounts(path: str, key: str, raw: object, length: int, what: str) -> list[int]:
    if not isinstance(raw, list):
        raise InputFileError(path, key, f"a list of {length} non-negative integers ({what})", raw)
    if len(raw) != length:
        raise InputFileError(path, key, f"{length} non-negative integers ({what})", f"{len(raw)} numbers")
    out: list[int] = []
    for k, x in enumerate(raw):
        if not _is_number(x) or x < 0 or not (isinstance(x, int) or float(x).is_integer()):
            raise InputFileError(path, f"{key}[{k}]", "a non-negative integer (work units)", x)
        if x > MAX_TOTAL:
            raise InputFileError(path, f"{key}[{k}]", "a non-negative integer of at most 2**52 (work units)", x)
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
        if not _in_range(raw):  # type: ignore[arg-type]
            raise InputFileError(path, key, IN_RANGE, raw)
        return float(raw)  # type: ignore[arg-type]
    if isinstance(raw, list) and len(raw) == length:
        for k, x in enumerate(raw):
            if not _is_number(x):
                raise InputFileError(path, f"{key}[{k}]", "a finite number", x)
            if not _in_range(x):
                raise InputFileError(path, f"{key}[{k}]", IN_RANGE, x)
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
    for line in _totals(problem, plan):
        console.print(line)


def print_summary(problem: ProblemFile, plan: TransportPlan) -> None:
    """A plan too big for a table: its shape and totals (``--json`` or ``--table`` print every cell)."""
    m, n = len(problem.supply), len(problem.demand)
    title = problem.description or Path(problem.path).name
    cells = int(np.count_nonzero(plan.flows))
    lines = [
        f"{title}: {m} classes × {n} drones — more than {TABLE_ROWS} × {TABLE_COLUMNS}, so a summary "
        f"(the whole plan: --json, or --table)",
        f"planned: {_units(int(plan.flows.sum()))} in {cells} of {m * n} cells",
        *_totals(problem, plan),
    ]
    sys.stdout.write("".join(f"{line}\n" for line in lines))


def _totals(problem: ProblemFile, plan: TransportPlan) -> list[str]:
    """The objective, then what is left undone (at most :data:`NAMED` classes or drones named)."""
    rows, cols = _labels(problem)
    sense = "maximum" if plan.maximize else "minimum"
    quality = "optimal" if plan.exact else f"approximate, within {plan.duality_gap:.6g} of the optimum"
    lines = [f"objective ({sense}): {plan.objective:.6g}  ({quality}; method {plan.method})"]
    undone = (("unserved work", rows, plan.unserved_supply), ("idle capacity", cols, plan.unmet_demand))
    for what, names, left in undone:
        total = int(left.sum())
        if total:
            where = np.flatnonzero(left)
            detail = ", ".join(f"{names[k]} {int(left[k])}" for k in where[:NAMED])
            more = f", … {len(where) - NAMED} more" if len(where) > NAMED else ""
            lines.append(f"{what}: {_units(total)} ({detail}{more})")
    return lines


def json_text(data: dict[str, Any]) -> str:
    """``data`` as JSON, one key per line and a matrix one row per line (indent=2 writes one line per number:
    36 MB and 2.2 s for a 2000 × 2000 plan, this 12 MB and 0.5 s)."""
    def dump(value: Any) -> str:
        if isinstance(value, list) and value and all(isinstance(row, list) for row in value):
            return "[\n    " + ",\n    ".join(json.dumps(row) for row in value) + "\n  ]"
        return json.dumps(value)

    return "{\n" + ",\n".join(f"  {json.dumps(key)}: {dump(value)}" for key, value in data.items()) + "\n}\n"


def _units(k: int) -> str:
    return f"{k} unit" if k == 1 else f"{k} units"
