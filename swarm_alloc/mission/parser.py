"""Mission files read and checked: TOML → :mod:`~swarm_alloc.mission.schema` → the cross-field checks →
:class:`~swarm_alloc.mission.model.Mission`; and where mission files are found (paths, built-in names).

Parsing (:func:`parse_mission`, text in) is separate from reading (:func:`load_mission`, a path in). Every
problem raises one :class:`~swarm_alloc.errors.InputFileError` naming the file, the dotted field
(``fleet.drones[2].battery_wh``) and what was expected: the schema's types, bounds and known keys through
:func:`~swarm_alloc.mission.decode.convert`, then what no single table can say, here — ``schema`` and ``version``
first, unique class names and system ids, references to classes (by name) and drones (by sysid),
``[fleet.defaults]`` merged under each drone, a position given either as ``lat``/``lon`` or as
``east_m``/``north_m`` from the origin, times within the mission, an explicit truth matrix of shape (m, n).
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from msgspec import UNSET, UnsetType

from swarm_alloc.errors import InputFileError
from swarm_alloc.mission import schema as s
from swarm_alloc.mission.decode import convert, read_toml
from swarm_alloc.mission.geodesy import GeoPoint
from swarm_alloc.mission.model import (
    Area,
    Arrival,
    Drone,
    LearningSpec,
    Mission,
    Sensing,
    SituationSpec,
    SmoothingSpec,
    TaskClass,
    Timing,
    UnitSpec,
    ValueModelSpec,
)
from swarm_alloc.mission.simulation import (
    Blackout,
    DriftSpec,
    Faults,
    OperatorSpec,
    SensorFailure,
    SimulationSpec,
    TruthSpec,
    VehicleLost,
)

#: a drone's defaults for the keys neither its table nor ``[fleet.defaults]`` sets
DRONE_DEFAULTS: dict[str, Any] = {
    "speed_mps": 10.0,
    "climb_mps": 3.0,
    "battery_wh": 100.0,
    "wh_per_km": 15.0,
    "hover_w": 200.0,
    "reserve_pct": 20.0,
    "flavor": "px4",
}


def parse_mission(text: str, path: str = "<mission>") -> Mission:
    """Parse and validate the TOML ``text`` of a mission file; ``path`` names it in errors.

    Raises :class:`InputFileError` (``"<path>: <field>: expected …, got …"``) on the first problem found.
    """
    data = read_toml(text, path)
    if data.get("schema") != s.SCHEMA:
        raise InputFileError(path, "schema", f'"{s.SCHEMA}"', data.get("schema"))
    version = data.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version != s.SCHEMA_VERSION:
        raise InputFileError(path, "version", f"{s.SCHEMA_VERSION} (the mission-file schema version this program "
                             "reads)", version)
    file = convert(data, s.MissionFile, path)
    check = _Checks(path)
    origin = GeoPoint(file.origin.lat, file.origin.lon, file.origin.alt)
    timing = Timing(file.timing.decision_period_s, file.timing.duration_s, file.timing.speedup)
    if timing.decision_period_s > timing.duration_s:
        raise check.error("timing.decision_period_s", f"at most duration_s ({timing.duration_s:g})",
                          timing.decision_period_s)
    classes = _classes(check, file.classes, origin)
    class_names = [c.name for c in classes]
    drones = _fleet(check, file.fleet, origin, class_names)
    sysids = [d.sysid for d in drones]
    for j, drone in enumerate(drones):
        if not drone.capabilities:
            raise check.error(f"fleet.drones[{j}].capabilities", "at least one class", [])
    for i, task_class in enumerate(classes):
        if not any(i in d.capabilities for d in drones):
            raise check.error(f"classes[{i}]", f"a class some drone can serve ({task_class.name!r} has none)")
    operator = _operator(check, file.operator, class_names, sysids, file.seed)
    learning = _learning(file.learning)
    faults = _faults(check, file.faults, class_names, sysids, timing.duration_s)
    return Mission(
        path=path,
        version=file.version,
        name=file.name,
        description=file.description,
        seed=file.seed,
        origin=origin,
        timing=timing,
        sensing=Sensing(file.sensing.noise_sigma, file.sensing.dropout, file.sensing.period_s),
        smoothing=SmoothingSpec(file.smoothing.model, file.smoothing.process_sigma, file.smoothing.gate_sigma),
        situation=SituationSpec(file.situation.low_battery_pct, file.situation.demand_threshold,
                                file.situation.max_units_per_drone),
        value_model=ValueModelSpec(file.value_model.distance_weight, file.value_model.energy_weight,
                                   file.value_model.incapable_value),
        drones=drones,
        classes=classes,
        learning=learning,
        simulation=SimulationSpec(operator=operator, faults=faults),
    )


def load_mission(path: str | Path) -> Mission:
    """Read and validate the mission file at ``path`` (see :func:`parse_mission`)."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(str(path), "", "an existing mission file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputFileError(str(path), "", f"a readable UTF-8 text file ({error})") from None
    return parse_mission(text, str(path))


# --------------------------------------------------------------------------------------------- the checks


class _Checks:
    """The cross-field checks' error messages, for the file ``path``."""

    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, field: str, expected: str, got: object = None) -> InputFileError:
        return InputFileError(self.path, field, expected, got)

    def position(self, table: s.Position, where: str, origin: GeoPoint) -> GeoPoint:
        """A position given as lat/lon[/alt] or as east_m/north_m from the origin (alt: the origin's)."""
        geographic = table.lat is not UNSET or table.lon is not UNSET
        local = table.east_m is not UNSET or table.north_m is not UNSET
        alt = origin.alt if isinstance(table.alt, UnsetType) else table.alt
        if geographic and local:
            raise self.error(where, "either lat/lon or east_m/north_m, not both")
        if geographic:
            if isinstance(table.lat, UnsetType):
                raise self.error(f"{where}.lat", "a number in [-90, 90] (required with lon)")
            if isinstance(table.lon, UnsetType):
                raise self.error(f"{where}.lon", "a number in [-180, 180] (required with lat)")
            return GeoPoint(table.lat, table.lon, alt)
        east = 0.0 if isinstance(table.east_m, UnsetType) else table.east_m
        north = 0.0 if isinstance(table.north_m, UnsetType) else table.north_m
        point = origin.offset(east, north)
        return GeoPoint(point.lat, point.lon, alt)

    def class_refs(self, values: Sequence[str], where: str, names: Sequence[str]) -> tuple[int, ...]:
        """Class names → their indices, sorted (each a declared class, at most once)."""
        indices: list[int] = []
        for k, value in enumerate(values):
            if value not in names:
                raise self.error(f"{where}[{k}]", "a class name (one of " + ", ".join(names) + ")", value)
            if names.index(value) in indices:
                raise self.error(f"{where}[{k}]", "each class at most once", value)
            indices.append(names.index(value))
        return tuple(sorted(indices))

    def sysid_ref(self, sysid: int, where: str, sysids: Sequence[int]) -> int:
        if sysid not in sysids:
            raise self.error(where, "a system id of the fleet (" + ", ".join(map(str, sysids)) + ")", sysid)
        return sysid


def _classes(check: _Checks, entries: list[s.ClassTable], origin: GeoPoint) -> tuple[TaskClass, ...]:
    if not entries:
        raise check.error("classes", "at least one [[classes]] table")
    classes: list[TaskClass] = []
    for i, c in enumerate(entries):
        where = f"classes[{i}]"
        if any(other.name == c.name for other in classes):
            raise check.error(f"{where}.name", "a non-empty class name unique in the file", c.name)
        center = check.position(c.area, f"{where}.area", origin)
        units = tuple(
            UnitSpec(check.position(u, f"{where}.units[{k}]", origin), u.t_s) for k, u in enumerate(c.units)
        )
        classes.append(
            TaskClass(
                name=c.name,
                area=Area(center, c.area.radius_m),
                hold_s=c.hold_s,
                altitude_m=c.altitude_m,
                acceptance_m=c.acceptance_m,
                reward=c.reward,
                initial_units=c.initial_units,
                arrivals=tuple(Arrival(a.t_s, a.units) for a in c.arrivals),
                units=units,
                arrival_rate_per_min=c.arrival_rate_per_min,
            )
        )
    return tuple(classes)


def _fleet(check: _Checks, fleet: s.FleetTable, origin: GeoPoint, class_names: Sequence[str]) -> tuple[Drone, ...]:
    if not fleet.drones:
        raise check.error("fleet.drones", "at least one drone")
    every_class = tuple(range(len(class_names)))
    drones: list[Drone] = []
    seen: dict[int, int] = {}
    for k, entry in enumerate(fleet.drones):
        where = f"fleet.drones[{k}]"

        def key(name: str, entry: s.DroneTable = entry) -> Any:
            """The drone's own value, else [fleet.defaults]'s, else the built-in default (UNSET if none)."""
            for table in (entry, fleet.defaults):
                value = getattr(table, name)
                if value is not UNSET:
                    return value
            return DRONE_DEFAULTS.get(name, UNSET)

        if entry.sysid in seen:
            raise check.error(f"{where}.sysid", f"a system id unique in the fleet (drone {seen[entry.sysid]} has it "
                              "too)", entry.sysid)
        seen[entry.sysid] = k
        home = key("home")
        if home is UNSET:
            raise check.error(f"{where}.home", "a table {lat, lon, alt} or {east_m, north_m} (required)")

        def where_of(name: str, entry: s.DroneTable = entry, where: str = where) -> str:
            """Where a drone's key was given: its own table, or [fleet.defaults]."""
            return f"{where}.{name}" if getattr(entry, name) is not UNSET else f"fleet.defaults.{name}"

        capabilities = key("capabilities")
        capable = every_class if capabilities is UNSET else check.class_refs(capabilities, where_of("capabilities"),
                                                                              class_names)
        senses = key("senses")
        drones.append(
            Drone(
                sysid=entry.sysid,
                name=f"drone-{entry.sysid}" if isinstance(entry.name, UnsetType) else entry.name,
                home=check.position(home, where_of("home"), origin),
                speed_mps=key("speed_mps"),
                battery_wh=key("battery_wh"),
                wh_per_km=key("wh_per_km"),
                hover_w=key("hover_w"),
                reserve_pct=key("reserve_pct"),
                capabilities=capable,
                senses=capable if senses is UNSET else check.class_refs(senses, where_of("senses"), class_names),
                flavor=key("flavor"),
                climb_mps=key("climb_mps"),
            )
        )
    return tuple(drones)


def _truth(
    check: _Checks, t: s.TruthTable, where: str, class_names: Sequence[str], sysids: Sequence[int]
) -> TruthSpec:
    m, n = len(class_names), len(sysids)
    matrix: tuple[tuple[float, ...], ...] | None = None
    if not isinstance(t.matrix, UnsetType):
        rows = t.matrix
        if len(rows) != m or not all(len(row) == n for row in rows):
            shape = "[" + ", ".join(str(len(row)) for row in rows) + "]"
            raise check.error(f"{where}.matrix", f"{m} rows (classes) of {n} numbers (drones)", shape)
        matrix = tuple(tuple(row) for row in rows)
    weights = {
        name: value
        for name in ("distance_weight", "energy_weight", "incapable_value")
        if not isinstance(value := getattr(t.weights, name), UnsetType)
    }
    rewards: dict[int, float] = {}
    for name, value in t.rewards.items():
        if name not in class_names:
            raise check.error(f"{where}.rewards.{name}", "a class name (one of " + ", ".join(class_names) + ")", name)
        rewards[class_names.index(name)] = value
    cells: dict[tuple[int, int], float] = {}
    for k, cell in enumerate(t.cells):
        if cell.task_class not in class_names:
            raise check.error(f"{where}.cells[{k}].class", "one of " + ", ".join(f'"{c}"' for c in class_names),
                              cell.task_class)
        sysid = check.sysid_ref(cell.drone, f"{where}.cells[{k}].drone", sysids)
        cells[(class_names.index(cell.task_class), list(sysids).index(sysid))] = cell.delta
    spec = TruthSpec(matrix=matrix, weights=weights, rewards=rewards, cells=cells,
                     perturbation_sigma=t.perturbation_sigma)
    if matrix is not None and (weights or rewards or cells or spec.perturbation_sigma):
        raise check.error(f"{where}.matrix", "either an explicit matrix or weights/rewards/cells/perturbation_sigma, "
                          "not both")
    return spec


def _operator(
    check: _Checks, o: s.OperatorTable, class_names: Sequence[str], sysids: Sequence[int], seed: int
) -> OperatorSpec:
    drift: list[DriftSpec] = []
    for k, d in enumerate(o.drift):
        if drift and d.at_cycle <= drift[-1].at_cycle:
            raise check.error(f"operator.drift[{k}].at_cycle", f"a cycle after the previous drift's "
                              f"({drift[-1].at_cycle})", d.at_cycle)
        drift.append(DriftSpec(d.at_cycle, _truth(check, d, f"operator.drift[{k}]", class_names, sysids)))
    return OperatorSpec(
        tolerance=o.tolerance,
        type_i=o.type_i,
        type_ii=o.type_ii,
        lost_rating=o.lost_rating,
        seed=seed if isinstance(o.seed, UnsetType) else o.seed,
        truth=_truth(check, o.truth, "operator.truth", class_names, sysids),
        drift=tuple(drift),
    )


def _learning(ln: s.LearningTable) -> LearningSpec:
    return LearningSpec(estimator=ln.estimator, mode=ln.mode, prior=ln.prior, candidates=ln.candidates,
                        experiment_budget=ln.experiment_budget, questions_per_hour=ln.questions_per_hour,
                        questions=None if ln.questions is None else tuple(ln.questions),
                        corrections=ln.corrections, options=dict(ln.options))


def _faults(
    check: _Checks, f: s.FaultsTable, class_names: Sequence[str], sysids: Sequence[int], duration_s: float
) -> Faults:
    lost = []
    for k, v in enumerate(f.vehicle_lost):
        where = f"faults.vehicle_lost[{k}]"
        sysid = check.sysid_ref(v.sysid, f"{where}.sysid", sysids)
        if v.at_s > duration_s:
            raise check.error(f"{where}.at_s", f"a number in [0, {duration_s:g}] (within the mission)", v.at_s)
        lost.append(VehicleLost(sysid, v.at_s))
    blackouts = []
    for k, b in enumerate(f.blackouts):
        for i, sysid in enumerate(b.sysids):
            if sysid not in sysids:
                raise check.error(f"faults.blackouts[{k}].sysids[{i}]", "a system id of the fleet", sysid)
        blackouts.append(Blackout(b.start_s, b.duration_s, tuple(b.sysids)))
    sensors = []
    for k, sf in enumerate(f.sensor_failures):
        where = f"faults.sensor_failures[{k}]"
        sysid = check.sysid_ref(sf.sysid, f"{where}.sysid", sysids)
        sensors.append(SensorFailure(sysid, sf.at_s, check.class_refs(sf.classes, f"{where}.classes", class_names)))
    return Faults(
        loss=f.loss,
        duplicate=f.duplicate,
        reorder=f.reorder,
        delay_ms=f.delay_ms,
        vehicle_lost=tuple(lost),
        blackouts=tuple(blackouts),
        sensor_failures=tuple(sensors),
    )


# --------------------------------------------------------------------------------------------- finding files


def builtin_missions_dir() -> Path | None:
    """The folder of the built-in missions: the ``missions`` package data of an installed wheel, or the
    source tree's ``missions/`` beside the package; ``None`` if neither exists."""
    try:
        packaged = resources.files("swarm_alloc") / "builtin_missions"
        if packaged.is_dir():
            return Path(str(packaged))
    except (ModuleNotFoundError, NotADirectoryError):
        pass
    source = Path(__file__).resolve().parents[2] / "missions"
    return source if source.is_dir() else None


def builtin_mission_names() -> list[str]:
    """The names of the built-in missions (``demo``, ``survey-10``, …), sorted."""
    folder = builtin_missions_dir()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder else []


def find_mission(name_or_path: str | Path) -> Path:
    """The mission file for ``name_or_path``: an existing path as given, else a built-in mission by name
    (``"demo"`` → ``missions/demo.toml``). Raises InputFileError listing the built-in names if neither."""
    candidate = Path(name_or_path)
    if candidate.is_file():
        return candidate
    folder = builtin_missions_dir()
    if folder is not None and candidate.suffix in ("", ".toml") and candidate.parent == Path("."):
        builtin = folder / f"{candidate.stem}.toml"
        if builtin.is_file():
            return builtin
    names = ", ".join(builtin_mission_names()) or "none found"
    raise InputFileError(str(name_or_path), "", f"a mission file path or a built-in mission name ({names})")
