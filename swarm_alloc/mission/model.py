"""Mission files: the ground station's versioned TOML description of a mission, loaded and validated.

A mission file says everything the station (and a replay of it) needs: the fleet, the task classes and their
work units, how demand is sensed, the a-priori value model that gives C0, the simulated operator, the learner,
timing and faults. The schema is documented for users in ``missions/README.md``; in short (version 1)::

    schema = "swarm-alloc/mission"      # required, exactly this
    version = 1                         # required; the schema version this file is written for
    name = "demo"                       # required
    description = "..."                 # optional
    seed = 7                            # default seed of replays (unit positions, noise, operator)

    [origin]        lat, lon (deg), alt (m AMSL)           the reference point of the mission area
    [timing]        decision_period_s, duration_s, speedup
    [sensing]       noise_sigma (units), dropout (0..1), period_s
    [smoothing]     model ("level" | "trend" | "count"), process_sigma (units/√s), gate_sigma
    [situation]     low_battery_pct, demand_threshold (units), max_units_per_drone
    [value_model]   distance_weight (per km), energy_weight (per Wh), incapable_value
    [fleet.defaults] and [[fleet.drones]]   sysid, name, home {lat, lon, alt} or {east_m, north_m},
                    speed_mps, climb_mps, battery_wh, wh_per_km, hover_w, reserve_pct, capabilities, senses,
                    flavor
    [[classes]]     name, area {east_m, north_m, radius_m}, hold_s, altitude_m, acceptance_m, reward,
                    initial_units, arrivals [{t_s, units}], arrival_rate_per_min,
                    units [{east_m, north_m, t_s}] (explicit)
    [operator]      tolerance, type_i, type_ii, lost_rating, seed, [operator.truth], [[operator.drift]]
    [learning]      estimator, mode ("normal" | "experiment"), prior ("value-model" | "none"),
                    candidates, options {…}
    [faults]        loss, duplicate, reorder, delay_ms, [[faults.vehicle_lost]], [[faults.blackouts]],
                    [[faults.sensor_failures]]

Parsing (:func:`parse_mission`, text in) is separate from reading (:func:`load_mission`, a path in). Every
problem raises one :class:`~swarm_alloc.errors.InputFileError` naming the file, the dotted field
(``fleet.drones[2].battery_wh``) and what was expected; unknown keys are errors too (a typo must not be
silently ignored). Positions are given either as ``lat``/``lon`` or as ``east_m``/``north_m`` from the origin.

Rows of every matrix are task classes (index = order of ``[[classes]]``), columns are drones (order of
``[[fleet.drones]]``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarm_alloc.errors import InputFileError

#: the value of the ``schema`` key every mission file carries
SCHEMA = "swarm-alloc/mission"
#: the schema version this module reads (files with another version are refused)
SCHEMA_VERSION = 1
#: mean Earth radius, m (spherical model; good to ~0.3 % for distances)
EARTH_RADIUS_M = 6_371_008.8
#: the flavours of autopilot a drone may have (they number mission items differently)
FLAVORS = ("px4", "ardupilot")
#: the smoothing models of :mod:`swarm_alloc.planning.smoothing`
SMOOTHING_MODELS = ("level", "trend", "count")
#: the learning modes (DESIGN §3)
MODES = ("normal", "experiment")
#: what the estimator's prior is
PRIORS = ("value-model", "none")


# --------------------------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class GeoPoint:
    """A position: latitude and longitude in degrees (WGS-84), altitude in m above mean sea level."""

    lat: float
    lon: float
    alt: float = 0.0

    def distance_to(self, other: GeoPoint) -> float:
        """Great-circle (haversine) distance to ``other`` in m, ignoring altitude."""
        phi1, phi2 = math.radians(self.lat), math.radians(other.lat)
        dphi = phi2 - phi1
        dlmb = math.radians(other.lon - self.lon)
        h = math.sin(dphi / 2) ** 2 + math.cos(phi1) * math.cos(phi2) * math.sin(dlmb / 2) ** 2
        return 2 * EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))

    def offset(self, east_m: float, north_m: float, up_m: float = 0.0) -> GeoPoint:
        """The point ``east_m`` east and ``north_m`` north of this one (local flat-earth, fine for a few km)."""
        dlat = math.degrees(north_m / EARTH_RADIUS_M)
        dlon = math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(self.lat))))
        return GeoPoint(self.lat + dlat, self.lon + dlon, self.alt + up_m)

    def local_to(self, origin: GeoPoint) -> tuple[float, float]:
        """(east, north) of this point from ``origin`` in m (the inverse of :meth:`offset`)."""
        north = math.radians(self.lat - origin.lat) * EARTH_RADIUS_M
        east = math.radians(self.lon - origin.lon) * EARTH_RADIUS_M * math.cos(math.radians(origin.lat))
        return east, north


# --------------------------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class Timing:
    """Decision period (s of mission time between planned cycles), duration (s), replay speedup (×)."""

    decision_period_s: float = 60.0
    duration_s: float = 1800.0
    speedup: float = 60.0

    @property
    def cycles(self) -> int:
        """The number of periodic decision cycles in the mission (re-plan triggers may add more)."""
        return max(1, math.floor(self.duration_s / self.decision_period_s))


@dataclass(frozen=True)
class Sensing:
    """How the drones sense demand: Gaussian noise σ (units), dropout probability per reading, period (s)."""

    noise_sigma: float = 1.0
    dropout: float = 0.1
    period_s: float = 1.0


@dataclass(frozen=True)
class SmoothingSpec:
    """Kalman smoothing of sensed demand (see :mod:`swarm_alloc.planning.smoothing`).

    ``process_sigma`` is the random-walk intensity of the true demand in units/√s; readings farther than
    ``gate_sigma`` standard deviations of the innovation are rejected as outliers (0 = no gating).
    """

    model: str = "level"
    process_sigma: float = 0.05
    gate_sigma: float = 5.0


@dataclass(frozen=True)
class SituationSpec:
    """How the situation {a, b} is built (see :mod:`swarm_alloc.planning.situation`).

    A drone below ``low_battery_pct`` takes no work; a new cycle starts when smoothed demand of a class moves
    by more than ``demand_threshold`` units; ``max_units_per_drone`` caps b_j per sortie (0 = no cap).
    """

    low_battery_pct: float = 25.0
    demand_threshold: float = 2.0
    max_units_per_drone: int = 0


@dataclass(frozen=True)
class ValueModelSpec:
    """The a-priori value model (see :mod:`swarm_alloc.learning.value_model`): weights of distance and energy.

    c0_ij = reward_i − distance_weight · d_ij/km − energy_weight · E_ij/Wh for a capable pair, and
    ``incapable_value`` where drone j cannot do class i.
    """

    distance_weight: float = 1.0
    energy_weight: float = 0.1
    incapable_value: float = -10.0


@dataclass(frozen=True)
class Drone:
    """One vehicle of the fleet.

    Energy (as ``sitl_mock`` flies it): ``hover_w`` W for every second airborne, plus ``wh_per_km`` Wh per km
    flown (horizontal and vertical); ``reserve_pct`` of the battery is never planned (reaching it while flying
    sends the drone home). Speeds: ``speed_mps`` cruise, ``climb_mps`` vertical. ``capabilities`` are the
    class indices it can serve, ``senses`` those whose demand it reports; ``flavor`` is its autopilot ("px4" or
    "ardupilot"), which changes mission numbering.
    """

    sysid: int
    name: str
    home: GeoPoint
    speed_mps: float
    battery_wh: float
    wh_per_km: float
    hover_w: float
    reserve_pct: float
    capabilities: tuple[int, ...]
    senses: tuple[int, ...]
    flavor: str = "px4"
    climb_mps: float = 3.0

    @property
    def wh_per_m(self) -> float:
        """Energy per metre of flight, Wh."""
        return self.wh_per_km / 1000.0

    @property
    def wh_per_hover_s(self) -> float:
        """Energy per second of hovering, Wh."""
        return self.hover_w / 3600.0


@dataclass(frozen=True)
class Area:
    """A circular task area: centre and radius in m."""

    center: GeoPoint
    radius_m: float


@dataclass(frozen=True)
class Arrival:
    """``units`` new work units of a class appear at mission time ``t_s``."""

    t_s: float
    units: int


@dataclass(frozen=True)
class UnitSpec:
    """One explicitly placed work unit of a class: a position and the time it appears (s)."""

    position: GeoPoint
    t_s: float = 0.0


@dataclass(frozen=True)
class TaskClass:
    """A task class: its area, what one work unit is (a visit holding ``hold_s`` s within ``acceptance_m``
    at ``altitude_m`` above home), its a-priori reward per unit, and how its work appears over time:
    ``initial_units`` at t = 0, scheduled ``arrivals``, a Poisson stream of ``arrival_rate_per_min`` units per
    minute over the mission's duration (all placed uniformly at random in the area), plus explicit ``units``.
    """

    name: str
    area: Area
    hold_s: float
    altitude_m: float
    acceptance_m: float
    reward: float
    initial_units: int
    arrivals: tuple[Arrival, ...] = ()
    units: tuple[UnitSpec, ...] = ()
    arrival_rate_per_min: float = 0.0


@dataclass(frozen=True)
class TruthSpec:
    """The simulated operator's true matrix: explicit, or C0 recomputed with other ``weights``/``rewards``,
    plus per-cell ``cells`` deltas ((class index, drone index) → delta) and seeded Gaussian noise of
    ``perturbation_sigma``.
    """

    matrix: tuple[tuple[float, ...], ...] | None = None
    weights: Mapping[str, float] = field(default_factory=dict)
    rewards: Mapping[int, float] = field(default_factory=dict)
    cells: Mapping[tuple[int, int], float] = field(default_factory=dict)
    perturbation_sigma: float = 0.0


@dataclass(frozen=True)
class DriftSpec:
    """At decision cycle ``at_cycle`` the operator's true matrix becomes ``truth``."""

    at_cycle: int
    truth: TruthSpec


@dataclass(frozen=True)
class OperatorSpec:
    """The simulated operator (DESIGN §5): indifference tolerance (share of L*), type-I (bad rated good) and
    type-II (good rated bad) error rates, the probability a rating is lost, its seed, truth and drift."""

    tolerance: float = 0.0
    type_i: float = 0.0
    type_ii: float = 0.0
    lost_rating: float = 0.0
    seed: int = 0
    truth: TruthSpec = field(default_factory=TruthSpec)
    drift: tuple[DriftSpec, ...] = ()


@dataclass(frozen=True)
class LearningSpec:
    """The estimator (``make_estimator(estimator, m, n, **options)``), the mode, the prior and, in experiment
    mode, how many candidate plans the estimator may choose among per cycle."""

    estimator: str = "bayes"
    mode: str = "normal"
    prior: str = "value-model"
    candidates: int = 20
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class VehicleLost:
    """Vehicle ``sysid`` dies (stops sending anything) at mission time ``at_s``."""

    sysid: int
    at_s: float


@dataclass(frozen=True)
class Blackout:
    """No link traffic with ``sysids`` (empty = every vehicle) from ``start_s`` for ``duration_s``."""

    start_s: float
    duration_s: float
    sysids: tuple[int, ...] = ()


@dataclass(frozen=True)
class SensorFailure:
    """Vehicle ``sysid`` stops sensing ``classes`` (empty = all) at ``at_s``."""

    sysid: int
    at_s: float
    classes: tuple[int, ...] = ()


@dataclass(frozen=True)
class Faults:
    """Link faults per direction (probabilities, delay in ms) and scheduled failures."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    vehicle_lost: tuple[VehicleLost, ...] = ()
    blackouts: tuple[Blackout, ...] = ()
    sensor_failures: tuple[SensorFailure, ...] = ()


@dataclass(frozen=True)
class Mission:
    """A validated mission file. ``classes`` are the rows (m), ``drones`` the columns (n) of every matrix."""

    path: str
    version: int
    name: str
    description: str
    seed: int
    origin: GeoPoint
    timing: Timing
    sensing: Sensing
    smoothing: SmoothingSpec
    situation: SituationSpec
    value_model: ValueModelSpec
    drones: tuple[Drone, ...]
    classes: tuple[TaskClass, ...]
    operator: OperatorSpec
    learning: LearningSpec
    faults: Faults

    @property
    def m(self) -> int:
        """The number of task classes (rows)."""
        return len(self.classes)

    @property
    def n(self) -> int:
        """The number of drones (columns)."""
        return len(self.drones)

    def class_index(self, name: str) -> int:
        """The row of the class called ``name``; KeyError if none."""
        for i, task_class in enumerate(self.classes):
            if task_class.name == name:
                return i
        raise KeyError(name)

    def drone_index(self, sysid: int) -> int:
        """The column of the drone with system id ``sysid``; KeyError if none."""
        for j, drone in enumerate(self.drones):
            if drone.sysid == sysid:
                return j
        raise KeyError(sysid)


@dataclass(frozen=True)
class WorkUnit:
    """One concrete work unit: a visit of ``hold_s`` s at ``position`` (``altitude_m`` above home), appearing
    at mission time ``appear_s``. ``uid`` is unique in the mission and stable for a seed."""

    uid: int
    class_index: int
    position: GeoPoint
    appear_s: float
    hold_s: float
    altitude_m: float
    acceptance_m: float


def work_units(mission: Mission, seed: int | None = None) -> tuple[WorkUnit, ...]:
    """Every work unit of the mission, placed deterministically for ``seed`` (default: the mission's seed).

    Randomly placed units are uniform over their class's disc (one generator per class, so adding a class
    does not move the others). Explicit units come first in each class, then initial, then scheduled and
    Poisson arrivals in time order.
    """
    base = mission.seed if seed is None else seed
    units: list[WorkUnit] = []
    for i, task_class in enumerate(mission.classes):
        rng = np.random.default_rng([base, i])
        placed: list[tuple[GeoPoint, float]] = [(u.position, u.t_s) for u in task_class.units]
        times = [0.0] * task_class.initial_units
        arrivals = [a.t_s for a in task_class.arrivals for _ in range(a.units)]
        if task_class.arrival_rate_per_min > 0:
            # a Poisson process: exponential gaps of mean 60/rate s, up to the mission's end
            t = float(rng.exponential(60.0 / task_class.arrival_rate_per_min))
            while t < mission.timing.duration_s:
                arrivals.append(t)
                t += float(rng.exponential(60.0 / task_class.arrival_rate_per_min))
        times += sorted(arrivals)
        for t in times:
            radius = task_class.area.radius_m * math.sqrt(float(rng.random()))
            angle = 2 * math.pi * float(rng.random())
            point = task_class.area.center.offset(radius * math.sin(angle), radius * math.cos(angle))
            placed.append((point, t))
        for position, t in placed:
            units.append(
                WorkUnit(
                    uid=len(units),
                    class_index=i,
                    position=position,
                    appear_s=t,
                    hold_s=task_class.hold_s,
                    altitude_m=task_class.altitude_m,
                    acceptance_m=task_class.acceptance_m,
                )
            )
    return tuple(units)


# --------------------------------------------------------------------------------------------- the reader


class _Table:
    """A TOML table being read: typed getters that raise InputFileError naming the dotted field."""

    def __init__(self, path: str, where: str, data: Mapping[str, Any]) -> None:
        self.path = path
        self.where = where
        self.data = data
        self.used: set[str] = set()
        self.known: list[str] = []  # every key asked for, present or not (for the unknown-key message)

    def name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str, expected: str, got: object = None) -> InputFileError:
        return InputFileError(self.path, self.name(key) if key else self.where, expected, got)

    def has(self, key: str) -> bool:
        self._ask(key)
        return key in self.data

    def _ask(self, key: str) -> None:
        if key not in self.known:
            self.known.append(key)

    def raw(self, key: str) -> Any:
        self.used.add(key)
        return self.data[key]

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
    ) -> float:
        self._ask(key)
        if key not in self.data:
            if default is None:
                raise self.error(key, "a number (required)")
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.error(key, "a finite number", value)
        bounds = _bounds_text(lo, hi, lo_open)
        if lo is not None and (value < lo or (lo_open and value == lo)):
            raise self.error(key, f"a number {bounds}", value)
        if hi is not None and value > hi:
            raise self.error(key, f"a number {bounds}", value)
        return float(value)

    def integer(self, key: str, default: int | None = None, *, lo: int | None = None, hi: int | None = None) -> int:
        self._ask(key)
        if key not in self.data:
            if default is None:
                raise self.error(key, "an integer (required)")
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, "an integer", value)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise self.error(key, f"an integer {_bounds_text(lo, hi, False)}", value)
        return value

    def text(self, key: str, default: str | None = None, *, choices: Sequence[str] | None = None) -> str:
        self._ask(key)
        if key not in self.data:
            if default is None:
                raise self.error(key, "a string (required)")
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise self.error(key, "a string", value)
        if choices is not None and value not in choices:
            raise self.error(key, "one of " + ", ".join(f'"{c}"' for c in choices), value)
        return value

    def table(self, key: str, *, required: bool = False) -> _Table:
        self._ask(key)
        if key not in self.data:
            if required:
                raise self.error(key, "a table (required)")
            return _Table(self.path, self.name(key), {})
        value = self.raw(key)
        if not isinstance(value, dict):
            raise self.error(key, "a table", value)
        return _Table(self.path, self.name(key), value)

    def tables(self, key: str, *, required: bool = False) -> list[_Table]:
        self._ask(key)
        if key not in self.data:
            if required:
                raise self.error(key, "an array of tables (required)")
            return []
        value = self.raw(key)
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, "an array of tables", value)
        return [_Table(self.path, f"{self.name(key)}[{k}]", v) for k, v in enumerate(value)]

    def array(self, key: str) -> list[Any] | None:
        self._ask(key)
        if key not in self.data:
            return None
        value = self.raw(key)
        if not isinstance(value, list):
            raise self.error(key, "an array", value)
        return value

    def done(self, allowed_extra: Sequence[str] = ()) -> None:
        """Refuse unknown keys (typos must not pass silently)."""
        known = [*self.known, *(k for k in allowed_extra if k not in self.known)]
        for key in self.data:
            if key not in self.used and key not in allowed_extra:
                expected = "one of " + ", ".join(known) if known else "no keys here"
                raise InputFileError(self.path, self.name(key), f"a known key ({expected})", key)


def _bounds_text(lo: float | None, hi: float | None, lo_open: bool) -> str:
    left = "(" if lo_open else "["
    if lo is not None and hi is not None:
        return f"in {left}{lo:g}, {hi:g}]"
    if lo is not None:
        return f"> {lo:g}" if lo_open else f">= {lo:g}"
    if hi is not None:
        return f"<= {hi:g}"
    return ""


def _position(table: _Table, origin: GeoPoint, *, alt_default: float) -> GeoPoint:
    """A position given as lat/lon[/alt] or as east_m/north_m from the origin."""
    geographic = table.has("lat") or table.has("lon")
    local = table.has("east_m") or table.has("north_m")
    if geographic and local:
        raise table.error("", "either lat/lon or east_m/north_m, not both")
    if geographic:
        lat = table.number("lat", lo=-90.0, hi=90.0)
        lon = table.number("lon", lo=-180.0, hi=180.0)
        return GeoPoint(lat, lon, table.number("alt", alt_default))
    east = table.number("east_m", 0.0)
    north = table.number("north_m", 0.0)
    point = origin.offset(east, north)
    return GeoPoint(point.lat, point.lon, table.number("alt", alt_default))


def _class_refs(table: _Table, key: str, names: Sequence[str], default: tuple[int, ...]) -> tuple[int, ...]:
    """A list of class names → their indices (each name must be a declared class)."""
    values = table.array(key)
    if values is None:
        return default
    indices: list[int] = []
    for k, value in enumerate(values):
        if not isinstance(value, str) or value not in names:
            raise InputFileError(
                table.path, f"{table.name(key)}[{k}]", "a class name (one of " + ", ".join(names) + ")", value
            )
        if names.index(value) in indices:
            raise InputFileError(table.path, f"{table.name(key)}[{k}]", "each class at most once", value)
        indices.append(names.index(value))
    return tuple(sorted(indices))


def _sysid_refs(table: _Table, key: str, sysids: Sequence[int]) -> tuple[int, ...]:
    values = table.array(key)
    if values is None:
        return ()
    for k, value in enumerate(values):
        if isinstance(value, bool) or value not in sysids:
            raise InputFileError(table.path, f"{table.name(key)}[{k}]", "a system id of the fleet", value)
    return tuple(int(v) for v in values)


def _sysid_ref(table: _Table, key: str, sysids: Sequence[int]) -> int:
    sysid = table.integer(key, lo=1, hi=255)
    if sysid not in sysids:
        raise table.error(key, "a system id of the fleet (" + ", ".join(map(str, sysids)) + ")", sysid)
    return sysid


# --------------------------------------------------------------------------------------------- sections


def _read_timing(root: _Table) -> Timing:
    t = root.table("timing")
    timing = Timing(
        decision_period_s=t.number("decision_period_s", 60.0, lo=0.0, lo_open=True),
        duration_s=t.number("duration_s", 1800.0, lo=0.0, lo_open=True),
        speedup=t.number("speedup", 60.0, lo=0.0, lo_open=True),
    )
    t.done()
    if timing.decision_period_s > timing.duration_s:
        raise t.error("decision_period_s", f"at most duration_s ({timing.duration_s:g})", timing.decision_period_s)
    return timing


_DRONE_KEYS = (
    "speed_mps",
    "climb_mps",
    "battery_wh",
    "wh_per_km",
    "hover_w",
    "reserve_pct",
    "capabilities",
    "senses",
    "flavor",
    "home",
)


def _read_fleet(root: _Table, origin: GeoPoint, class_names: Sequence[str]) -> tuple[Drone, ...]:
    fleet = root.table("fleet", required=True)
    defaults = fleet.table("defaults")
    entries = fleet.tables("drones", required=True)
    fleet.done()
    if not entries:
        raise fleet.error("drones", "at least one drone")
    every_class = tuple(range(len(class_names)))
    drones: list[Drone] = []
    seen: dict[int, int] = {}
    for k, entry in enumerate(entries):
        # a key missing in the drone's table falls back to [fleet.defaults]
        merged = dict(defaults.data)
        merged.update(entry.data)
        for key in entry.data:
            if key not in (*_DRONE_KEYS, "sysid", "name"):
                raise InputFileError(entry.path, entry.name(key), "a known key (" + ", ".join(_DRONE_KEYS) + ")", key)
        for key in defaults.data:
            if key not in _DRONE_KEYS:
                raise defaults.error(key, "a known key (" + ", ".join(_DRONE_KEYS) + ")", key)
        d = _Table(entry.path, entry.where, merged)
        sysid = d.integer("sysid", lo=1, hi=255)
        if sysid in seen:
            raise d.error("sysid", f"a system id unique in the fleet (drone {seen[sysid]} has it too)", sysid)
        seen[sysid] = k
        if not d.has("home"):
            raise d.error("home", "a table {lat, lon, alt} or {east_m, north_m} (required)")
        home_table = d.table("home")
        home = _position(home_table, origin, alt_default=origin.alt)
        home_table.done()
        capabilities = _class_refs(d, "capabilities", class_names, every_class)
        drone = Drone(
            sysid=sysid,
            name=d.text("name", f"drone-{sysid}"),
            home=home,
            speed_mps=d.number("speed_mps", 10.0, lo=0.0, lo_open=True),
            battery_wh=d.number("battery_wh", 100.0, lo=0.0, lo_open=True),
            wh_per_km=d.number("wh_per_km", 15.0, lo=0.0),
            hover_w=d.number("hover_w", 200.0, lo=0.0),
            reserve_pct=d.number("reserve_pct", 20.0, lo=0.0, hi=100.0),
            capabilities=capabilities,
            senses=_class_refs(d, "senses", class_names, capabilities),
            flavor=d.text("flavor", "px4", choices=FLAVORS),
            climb_mps=d.number("climb_mps", 3.0, lo=0.0, lo_open=True),
        )
        d.done()
        drones.append(drone)
    return tuple(drones)


def _read_classes(root: _Table, origin: GeoPoint) -> tuple[TaskClass, ...]:
    entries = root.tables("classes", required=True)
    if not entries:
        raise root.error("classes", "at least one [[classes]] table")
    classes: list[TaskClass] = []
    names: list[str] = []
    for c in entries:
        name = c.text("name")
        if not name or name in names:
            raise c.error("name", "a non-empty class name unique in the file", name)
        names.append(name)
        area_table = c.table("area", required=True)
        center = _position(area_table, origin, alt_default=origin.alt)
        area = Area(center, area_table.number("radius_m", lo=0.0))
        area_table.done()
        arrivals = []
        for a in c.tables("arrivals"):
            arrivals.append(Arrival(a.number("t_s", lo=0.0), a.integer("units", lo=0)))
            a.done()
        explicit = []
        for u in c.tables("units"):
            explicit.append(UnitSpec(_position(u, origin, alt_default=origin.alt), u.number("t_s", 0.0, lo=0.0)))
            u.done()
        task_class = TaskClass(
            name=name,
            area=area,
            hold_s=c.number("hold_s", 10.0, lo=0.0),
            altitude_m=c.number("altitude_m", 30.0, lo=0.0, lo_open=True),
            acceptance_m=c.number("acceptance_m", 5.0, lo=0.0, lo_open=True),
            reward=c.number("reward", 10.0),
            initial_units=c.integer("initial_units", 0, lo=0),
            arrivals=tuple(arrivals),
            units=tuple(explicit),
            arrival_rate_per_min=c.number("arrival_rate_per_min", 0.0, lo=0.0),
        )
        c.done()
        classes.append(task_class)
    return tuple(classes)


def _read_truth(
    t: _Table, class_names: Sequence[str], sysids: Sequence[int], *, allowed_extra: Sequence[str] = ()
) -> TruthSpec:
    m, n = len(class_names), len(sysids)
    matrix: tuple[tuple[float, ...], ...] | None = None
    rows = t.array("matrix")
    if rows is not None:
        if len(rows) != m or not all(isinstance(r, list) and len(r) == n for r in rows):
            raise t.error("matrix", f"{m} rows (classes) of {n} numbers (drones)", _shape_text(rows))
        for i, row in enumerate(rows):
            for j, value in enumerate(row):
                if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                    raise t.error(f"matrix[{i}][{j}]", "a finite number", value)
        matrix = tuple(tuple(float(v) for v in row) for row in rows)
    weights_table = t.table("weights")
    weights = {}
    for key in ("distance_weight", "energy_weight", "incapable_value"):
        if weights_table.has(key):
            weights[key] = weights_table.number(key)
    weights_table.done()
    rewards_table = t.table("rewards")
    rewards = {}
    for key in list(rewards_table.data):
        if key not in class_names:
            raise rewards_table.error(key, "a class name (one of " + ", ".join(class_names) + ")", key)
        rewards[class_names.index(key)] = rewards_table.number(key)
    rewards_table.done()
    cells: dict[tuple[int, int], float] = {}
    for cell in t.tables("cells"):
        name = cell.text("class", choices=class_names)
        sysid = _sysid_ref(cell, "drone", sysids)
        cells[(class_names.index(name), list(sysids).index(sysid))] = cell.number("delta")
        cell.done()
    spec = TruthSpec(
        matrix=matrix,
        weights=weights,
        rewards=rewards,
        cells=cells,
        perturbation_sigma=t.number("perturbation_sigma", 0.0, lo=0.0),
    )
    t.done(allowed_extra)
    if matrix is not None and (weights or rewards or cells or spec.perturbation_sigma):
        raise t.error("matrix", "either an explicit matrix or weights/rewards/cells/perturbation_sigma, not both")
    return spec


def _shape_text(rows: list[Any]) -> str:
    return "[" + ", ".join(str(len(r)) if isinstance(r, list) else type(r).__name__ for r in rows) + "]"


def _read_operator(root: _Table, class_names: Sequence[str], sysids: Sequence[int], seed: int) -> OperatorSpec:
    o = root.table("operator")
    spec_truth = _read_truth(o.table("truth"), class_names, sysids)
    drift: list[DriftSpec] = []
    for d in o.tables("drift"):
        at_cycle = d.integer("at_cycle", lo=1)
        if drift and at_cycle <= drift[-1].at_cycle:
            raise d.error("at_cycle", f"a cycle after the previous drift's ({drift[-1].at_cycle})", at_cycle)
        drift.append(DriftSpec(at_cycle, _read_truth(d, class_names, sysids, allowed_extra=("at_cycle",))))
    spec = OperatorSpec(
        tolerance=o.number("tolerance", 0.0, lo=0.0, hi=1.0),
        type_i=o.number("type_i", 0.0, lo=0.0, hi=1.0),
        type_ii=o.number("type_ii", 0.0, lo=0.0, hi=1.0),
        lost_rating=o.number("lost_rating", 0.0, lo=0.0, hi=1.0),
        seed=o.integer("seed", seed),
        truth=spec_truth,
        drift=tuple(drift),
    )
    o.done()
    return spec


def _read_learning(root: _Table) -> LearningSpec:
    ln = root.table("learning")
    options = ln.table("options")
    spec = LearningSpec(
        estimator=ln.text("estimator", "bayes"),
        mode=ln.text("mode", "normal", choices=MODES),
        prior=ln.text("prior", "value-model", choices=PRIORS),
        candidates=ln.integer("candidates", 20, lo=1),
        options=dict(options.data),
    )
    from swarm_alloc.learning.estimators import ESTIMATORS

    if spec.estimator not in ESTIMATORS:
        raise ln.error("estimator", "one of " + ", ".join(f'"{name}"' for name in ESTIMATORS), spec.estimator)
    ln.done()
    return spec


def _read_faults(root: _Table, sysids: Sequence[int], class_names: Sequence[str], duration_s: float) -> Faults:
    f = root.table("faults")
    lost = []
    for v in f.tables("vehicle_lost"):
        lost.append(VehicleLost(_sysid_ref(v, "sysid", sysids), v.number("at_s", lo=0.0, hi=duration_s)))
        v.done()
    blackouts = []
    for b in f.tables("blackouts"):
        start = b.number("start_s", lo=0.0)
        length = b.number("duration_s", lo=0.0, lo_open=True)
        blackouts.append(Blackout(start, length, _sysid_refs(b, "sysids", sysids)))
        b.done()
    sensors = []
    for s in f.tables("sensor_failures"):
        sysid = _sysid_ref(s, "sysid", sysids)
        sensors.append(SensorFailure(sysid, s.number("at_s", lo=0.0), _class_refs(s, "classes", class_names, ())))
        s.done()
    faults = Faults(
        loss=f.number("loss", 0.0, lo=0.0, hi=1.0),
        duplicate=f.number("duplicate", 0.0, lo=0.0, hi=1.0),
        reorder=f.number("reorder", 0.0, lo=0.0, hi=1.0),
        delay_ms=f.number("delay_ms", 0.0, lo=0.0),
        vehicle_lost=tuple(lost),
        blackouts=tuple(blackouts),
        sensor_failures=tuple(sensors),
    )
    f.done()
    return faults


# --------------------------------------------------------------------------------------------- entry points


def parse_mission(text: str, path: str = "<mission>") -> Mission:
    """Parse and validate the TOML ``text`` of a mission file; ``path`` names it in errors.

    Raises :class:`InputFileError` (``"<path>: <field>: expected …, got …"``) on the first problem found.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputFileError(path, "", f"valid TOML ({error})") from None
    root = _Table(path, "", data)
    schema = root.text("schema")
    if schema != SCHEMA:
        raise root.error("schema", f'"{SCHEMA}"', schema)
    version = root.integer("version")
    if version != SCHEMA_VERSION:
        raise root.error("version", f"{SCHEMA_VERSION} (the mission-file schema version this program reads)", version)
    name = root.text("name")
    if not name:
        raise root.error("name", "a non-empty mission name", name)
    description = root.text("description", "")
    seed = root.integer("seed", 0, lo=0)
    origin_table = root.table("origin", required=True)
    origin = GeoPoint(
        origin_table.number("lat", lo=-90.0, hi=90.0),
        origin_table.number("lon", lo=-180.0, hi=180.0),
        origin_table.number("alt", 0.0),
    )
    origin_table.done()
    timing = _read_timing(root)

    s = root.table("sensing")
    sensing = Sensing(
        noise_sigma=s.number("noise_sigma", 1.0, lo=0.0),
        dropout=s.number("dropout", 0.1, lo=0.0, hi=1.0),
        period_s=s.number("period_s", 1.0, lo=0.0, lo_open=True),
    )
    s.done()
    sm = root.table("smoothing")
    smoothing = SmoothingSpec(
        model=sm.text("model", "level", choices=SMOOTHING_MODELS),
        process_sigma=sm.number("process_sigma", 0.05, lo=0.0, lo_open=True),
        gate_sigma=sm.number("gate_sigma", 5.0, lo=0.0),
    )
    sm.done()
    st = root.table("situation")
    situation = SituationSpec(
        low_battery_pct=st.number("low_battery_pct", 25.0, lo=0.0, hi=100.0),
        demand_threshold=st.number("demand_threshold", 2.0, lo=0.0),
        max_units_per_drone=st.integer("max_units_per_drone", 0, lo=0),
    )
    st.done()
    vm = root.table("value_model")
    value_model = ValueModelSpec(
        distance_weight=vm.number("distance_weight", 1.0),
        energy_weight=vm.number("energy_weight", 0.1),
        incapable_value=vm.number("incapable_value", -10.0),
    )
    vm.done()

    classes = _read_classes(root, origin)
    class_names = [c.name for c in classes]
    drones = _read_fleet(root, origin, class_names)
    sysids = [d.sysid for d in drones]
    for j, drone in enumerate(drones):
        if not drone.capabilities:
            raise InputFileError(path, f"fleet.drones[{j}].capabilities", "at least one class", [])
    for i, task_class in enumerate(classes):
        if not any(i in d.capabilities for d in drones):
            raise InputFileError(path, f"classes[{i}]", f"a class some drone can serve ({task_class.name!r} has none)")
    operator = _read_operator(root, class_names, sysids, seed)
    learning = _read_learning(root)
    faults = _read_faults(root, sysids, class_names, timing.duration_s)
    root.done()
    return Mission(
        path=path,
        version=version,
        name=name,
        description=description,
        seed=seed,
        origin=origin,
        timing=timing,
        sensing=sensing,
        smoothing=smoothing,
        situation=situation,
        value_model=value_model,
        drones=drones,
        classes=classes,
        operator=operator,
        learning=learning,
        faults=faults,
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
