"""The fleet's scenario: vehicles, work units, sensors and faults, read from a TOML file.

Times are virtual seconds since the fleet started (``*_s``), distances metres, energies watt-hours,
angles degrees, altitudes metres above mean sea level. Every table and key is optional unless marked
*required*; unknown keys are errors (a typo must not silently fall back to a default)::

    [scenario]
    classes = 3              # number of task classes K (default: 1 + the largest unit class, at least 1)
    dt = 0.05                # physics step, virtual s (the fleet always steps by exactly this)
    seed = 7                 # seed of every random stream (``--seed`` overrides)
    flavor = "px4"           # "px4" or "ardupilot" (``--flavor`` overrides)

    [sensors]
    noise_sigma = 0.3        # standard deviation of the Gaussian noise added to the sensed demand, units
    dropout = 0.05           # probability that a vehicle sends no NAMED_VALUE_FLOAT for a class in a cycle
    rate_hz = 1.0            # demand reports per virtual second

    [vehicle_defaults]       # any key of [[vehicles]] except sysid and home; applies to every vehicle
    speed = 8.0

    [[vehicles]]             # one table per vehicle
    sysid = 1                # required, 1..255, unique
    home = { lat = 47.397742, lon = 8.545594, alt = 488.0 }   # required
    speed = 8.0              # cruise speed, m/s
    climb_rate = 3.0         # vertical speed, m/s
    battery_wh = 80.0        # capacity, Wh
    energy_per_m = 0.01      # Wh per metre flown (horizontal + vertical)
    energy_per_hover_s = 0.04  # Wh per second airborne
    reserve = 0.2            # fraction of capacity; reaching it while flying triggers RTL
    sensing = [0, 2]         # task classes this vehicle senses (default: all)
    sensing_range_m = 1e9    # only units within this horizontal distance count (default: everywhere)
    acceptance_radius_m = 2.0  # waypoint / work-unit acceptance radius, m

    [[units]]                # work units: each is one unit of demand of its class while open
    class = 0                # required, 0..classes-1
    lat = 47.3980            # required
    lon = 8.5460             # required
    appear_s = 0.0           # when it becomes open (adds one to the truth of its class)
    hold_s = 5.0             # a vehicle airborne within its radius for this long completes it
    radius_m = 3.0           # default: the vehicle's acceptance_radius_m

    [faults.uplink]          # ground station → vehicle (per vehicle, seeded per vehicle and direction)
    loss = 0.1               # probability a datagram is dropped
    dup = 0.0                # probability it is delivered twice
    reorder = 0.0            # probability it is held back behind the next datagrams
    delay_ms = 0.0           # one-way delay, wall milliseconds
    [faults.downlink]        # vehicle → ground station, same keys

    [[faults.blackouts]]     # the link is dead both ways for [start_s, end_s)
    start_s = 30.0
    end_s = 40.0
    sysids = [1, 2]          # default: every vehicle

    [[faults.deaths]]        # the vehicle stops: no telemetry, no answers, no motion
    sysid = 3
    at_s = 60.0

    [[faults.sensor_failures]]  # the vehicle stops reporting demand (of one class, or of all)
    sysid = 2
    at_s = 20.0
    class = 0                # default: every class
    until_s = 1e9            # default: forever

:func:`load_scenario` reads such a file (its schema: msgspec Structs, :class:`ScenarioFile`; every problem one
:class:`~sitl_mock.errors.ScenarioError` naming the file and the dotted field), :func:`write_scenario` writes one
with tomli-w (the ground station's replay writes its scenario with it), :func:`scenario_from_options` builds one
from command-line options.
"""

from __future__ import annotations

import math
import re
import tomllib
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import msgspec
import numpy as np
import tomli_w
from msgspec import UNSET, Meta, UnsetType

from sitl_mock.errors import ScenarioError
from sitl_mock.geo import offset

FLAVORS = ("px4", "ardupilot")
#: default home of vehicle 1 (PX4's SITL default, Zurich), lat/lon deg and alt m AMSL
DEFAULT_HOME = (47.397742, 8.545594, 488.0)
#: spacing of the default homes of a fleet, m (vehicles stand on an east-west line)
HOME_SPACING_M = 5.0


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle: identity, home, performance, battery, sensing."""

    sysid: int
    home_lat: float
    home_lon: float
    home_alt: float
    speed: float = 8.0
    climb_rate: float = 3.0
    battery_wh: float = 80.0
    energy_per_m: float = 0.01
    energy_per_hover_s: float = 0.04
    reserve: float = 0.2
    sensing: tuple[int, ...] | None = None
    sensing_range_m: float = math.inf
    acceptance_radius_m: float = 2.0


@dataclass(frozen=True)
class WorkUnit:
    """One open unit of demand of class ``task_class`` at (lat, lon), open from ``appear_s``."""

    task_class: int
    lat: float
    lon: float
    appear_s: float = 0.0
    hold_s: float = 5.0
    radius_m: float | None = None


@dataclass(frozen=True)
class SensorSpec:
    """How vehicles sense demand: Gaussian noise sigma (units), dropout probability, reports per second."""

    noise_sigma: float = 0.3
    dropout: float = 0.0
    rate_hz: float = 1.0


@dataclass(frozen=True)
class LinkFaults:
    """Faults of one link direction: probabilities per datagram and a one-way delay in wall ms."""

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0

    @property
    def clean(self) -> bool:
        return self.loss == 0.0 and self.dup == 0.0 and self.reorder == 0.0 and self.delay_ms == 0.0


@dataclass(frozen=True)
class Blackout:
    """The link of ``sysids`` (empty: all) is dead both ways during virtual [start_s, end_s)."""

    start_s: float
    end_s: float
    sysids: tuple[int, ...] = ()


@dataclass(frozen=True)
class VehicleDeath:
    """Vehicle ``sysid`` stops for good at virtual time ``at_s``."""

    sysid: int
    at_s: float


@dataclass(frozen=True)
class SensorFailure:
    """Vehicle ``sysid`` reports no demand of ``task_class`` (None: of any class) during [at_s, until_s)."""

    sysid: int
    at_s: float
    task_class: int | None = None
    until_s: float = math.inf


@dataclass(frozen=True)
class Faults:
    """Every fault of a scenario."""

    uplink: LinkFaults = field(default_factory=LinkFaults)
    downlink: LinkFaults = field(default_factory=LinkFaults)
    blackouts: tuple[Blackout, ...] = ()
    deaths: tuple[VehicleDeath, ...] = ()
    sensor_failures: tuple[SensorFailure, ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A whole scenario; ``classes`` is K, the number of task classes."""

    vehicles: tuple[VehicleSpec, ...]
    units: tuple[WorkUnit, ...] = ()
    classes: int = 1
    dt: float = 0.05
    seed: int = 0
    flavor: str = "px4"
    sensors: SensorSpec = field(default_factory=SensorSpec)
    faults: Faults = field(default_factory=Faults)

    def sensing_of(self, vehicle: VehicleSpec) -> tuple[int, ...]:
        """The classes ``vehicle`` senses (all classes when its spec says nothing)."""
        return tuple(range(self.classes)) if vehicle.sensing is None else vehicle.sensing


# ---------------------------------------------------------------------------------------------------- the schema
# One msgspec Struct per table of the format above: types, bounds (msgspec.Meta), known keys. A key whose default
# is the dataclass's is UNSET when absent. What no table says alone (class indices below ``classes``, sysids of
# the scenario's vehicles, an end after its start) is checked by parse_scenario.

Unset = UnsetType
NonNegative = Annotated[float, Meta(ge=0.0)]
Positive = Annotated[float, Meta(gt=0.0)]
Probability = Annotated[float, Meta(ge=0.0, le=1.0)]


class _Table(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    """A table of the scenario file: unknown keys are errors."""


class HeadTable(_Table, kw_only=True, frozen=True):
    classes: Annotated[int, Meta(ge=1, le=999)] | Unset = UNSET
    dt: Annotated[float, Meta(gt=0.0, le=1.0)] | Unset = UNSET
    seed: Annotated[int, Meta(ge=0, le=2**63 - 1)] | Unset = UNSET
    flavor: Literal["px4", "ardupilot"] | Unset = UNSET


class SensorsTable(_Table, kw_only=True, frozen=True):
    noise_sigma: NonNegative | Unset = UNSET
    dropout: Probability | Unset = UNSET
    rate_hz: Annotated[float, Meta(gt=0.0, le=100.0)] | Unset = UNSET


class VehicleKeys(_Table, kw_only=True, frozen=True):
    """The keys of a vehicle that ``[vehicle_defaults]`` may set."""

    speed: Positive | Unset = UNSET
    climb_rate: Positive | Unset = UNSET
    battery_wh: Positive | Unset = UNSET
    energy_per_m: NonNegative | Unset = UNSET
    energy_per_hover_s: NonNegative | Unset = UNSET
    reserve: Annotated[float, Meta(ge=0.0, le=0.95)] | Unset = UNSET
    sensing: list[int] | Unset = UNSET
    sensing_range_m: Positive | Unset = UNSET
    acceptance_radius_m: Positive | Unset = UNSET


class HomeTable(_Table, kw_only=True, frozen=True):
    lat: Annotated[float, Meta(ge=-90.0, le=90.0)]
    lon: Annotated[float, Meta(ge=-180.0, le=180.0)]
    alt: Annotated[float, Meta(ge=-500.0, le=9000.0)] = 0.0


class VehicleTable(VehicleKeys, kw_only=True, frozen=True):
    sysid: Annotated[int, Meta(ge=1, le=255)]
    home: HomeTable


class UnitTable(_Table, kw_only=True, frozen=True):
    task_class: Annotated[int, Meta(ge=0, le=999)] = msgspec.field(name="class")
    lat: Annotated[float, Meta(ge=-90.0, le=90.0)]
    lon: Annotated[float, Meta(ge=-180.0, le=180.0)]
    appear_s: NonNegative = 0.0
    hold_s: NonNegative = 5.0
    radius_m: Positive | Unset = UNSET


class LinkTable(_Table, kw_only=True, frozen=True):
    loss: Probability | Unset = UNSET
    dup: Probability | Unset = UNSET
    reorder: Probability | Unset = UNSET
    delay_ms: Annotated[float, Meta(ge=0.0, le=60_000.0)] | Unset = UNSET


class BlackoutTable(_Table, kw_only=True, frozen=True):
    start_s: NonNegative = 0.0
    end_s: NonNegative = math.inf
    sysids: list[int] = msgspec.field(default_factory=list)


class DeathTable(_Table, kw_only=True, frozen=True):
    sysid: int
    at_s: NonNegative = 0.0


class SensorFailureTable(_Table, kw_only=True, frozen=True):
    sysid: int
    at_s: NonNegative = 0.0
    task_class: Annotated[int, Meta(ge=0)] | Unset = msgspec.field(name="class", default=UNSET)
    until_s: NonNegative = math.inf


class FaultsTable(_Table, kw_only=True, frozen=True):
    uplink: LinkTable = msgspec.field(default_factory=LinkTable)
    downlink: LinkTable = msgspec.field(default_factory=LinkTable)
    blackouts: list[BlackoutTable] = msgspec.field(default_factory=list)
    deaths: list[DeathTable] = msgspec.field(default_factory=list)
    sensor_failures: list[SensorFailureTable] = msgspec.field(default_factory=list)


class ScenarioFile(_Table, kw_only=True, frozen=True):
    """A whole scenario file."""

    scenario: HeadTable = msgspec.field(default_factory=HeadTable)
    sensors: SensorsTable = msgspec.field(default_factory=SensorsTable)
    vehicle_defaults: VehicleKeys = msgspec.field(default_factory=VehicleKeys)
    vehicles: list[VehicleTable] = msgspec.field(default_factory=list)
    units: list[UnitTable] = msgspec.field(default_factory=list)
    faults: FaultsTable = msgspec.field(default_factory=FaultsTable)


_VEHICLE_KEYS = VehicleKeys.__struct_fields__


def _given(table: msgspec.Struct) -> dict[str, Any]:
    """The keys the file gives (not UNSET), by the dataclass's field names; tuples for arrays."""
    return {name: tuple(value) if isinstance(value, list) else value
            for name in table.__struct_fields__ if (value := getattr(table, name)) is not UNSET}


# ---------------------------------------------------------------------------------------------------- reading


def parse_scenario(document: Mapping[str, Any], path: str = "<scenario>") -> Scenario:
    """Build and check a :class:`Scenario` from a parsed TOML document; ``path`` names it in errors."""
    try:
        file = msgspec.convert(document, ScenarioFile)
    except msgspec.ValidationError as error:
        raise _explain(error, document, path) from None

    def fail(where: str, expected: str, got: object = None) -> ScenarioError:
        return ScenarioError(path, where, expected, got)

    head = _given(file.scenario)
    classes_given = "classes" in head
    upper = head["classes"] - 1 if classes_given else 999
    for i, unit in enumerate(file.units):
        if unit.task_class > upper:
            raise fail(f"units[{i}].class", f"an integer in [0, {upper}]", unit.task_class)
    units = tuple(WorkUnit(task_class=u.task_class, lat=u.lat, lon=u.lon, appear_s=u.appear_s, hold_s=u.hold_s,
                           radius_m=None if isinstance(u.radius_m, UnsetType) else u.radius_m) for u in file.units)
    if not classes_given and units:
        head["classes"] = max(1, 1 + max(u.task_class for u in units))
    classes = head.get("classes", 1)

    def sensing(table: VehicleKeys, where: str) -> None:
        if isinstance(table.sensing, UnsetType):
            return
        for i, value in enumerate(table.sensing):
            if not 0 <= value <= classes - 1:
                raise fail(f"{where}.sensing[{i}]", f"a task class index in [0, {classes - 1}]", value)
        if len(set(table.sensing)) != len(table.sensing):
            raise fail(f"{where}.sensing", "distinct class indices", table.sensing)

    sensing(file.vehicle_defaults, "vehicle_defaults")
    if not file.vehicles:
        raise fail("vehicles", "at least one [[vehicles]] table")
    vehicles = []
    seen: set[int] = set()
    for i, v in enumerate(file.vehicles):
        if v.sysid in seen:
            raise fail(f"vehicles[{i}].sysid", "a system id not used by another vehicle", v.sysid)
        seen.add(v.sysid)
        sensing(v, f"vehicles[{i}]")
        options = {**_given(file.vehicle_defaults), **{k: x for k, x in _given(v).items() if k in _VEHICLE_KEYS}}
        vehicles.append(VehicleSpec(sysid=v.sysid, home_lat=v.home.lat, home_lon=v.home.lon, home_alt=v.home.alt,
                                    **options))

    def known(sysid: int, where: str) -> int:
        if sysid not in seen:
            raise fail(where, "the sysid of a vehicle of this scenario", sysid)
        return sysid

    f = file.faults
    blackouts = []
    for i, b in enumerate(f.blackouts):
        where = f"faults.blackouts[{i}]"
        if b.end_s < b.start_s:
            raise fail(f"{where}.end_s", f"a number in [{b.start_s}, inf]", b.end_s)
        sysids = tuple(known(s, f"{where}.sysids[{j}]") for j, s in enumerate(b.sysids))
        blackouts.append(Blackout(b.start_s, b.end_s, sysids))
    deaths = tuple(VehicleDeath(known(d.sysid, f"faults.deaths[{i}].sysid"), d.at_s) for i, d in enumerate(f.deaths))
    failures = []
    for i, sf in enumerate(f.sensor_failures):
        where = f"faults.sensor_failures[{i}]"
        sysid = known(sf.sysid, f"{where}.sysid")
        task_class = None if isinstance(sf.task_class, UnsetType) else sf.task_class
        if task_class is not None and task_class > classes - 1:
            raise fail(f"{where}.class", f"an integer in [0, {classes - 1}]", task_class)
        if sf.until_s < sf.at_s:
            raise fail(f"{where}.until_s", f"a number in [{sf.at_s}, inf]", sf.until_s)
        failures.append(SensorFailure(sysid=sysid, at_s=sf.at_s, task_class=task_class, until_s=sf.until_s))
    faults = Faults(uplink=LinkFaults(**_given(f.uplink)), downlink=LinkFaults(**_given(f.downlink)),
                    blackouts=tuple(blackouts), deaths=deaths, sensor_failures=tuple(failures))
    return Scenario(vehicles=tuple(vehicles), units=units, sensors=SensorSpec(**_given(file.sensors)), faults=faults,
                    **head)


def load_scenario(path: str) -> Scenario:
    """Read and check a scenario file; raises :class:`ScenarioError` naming the file and the field."""
    try:
        with open(path, "rb") as stream:
            document = tomllib.load(stream)
    except FileNotFoundError as error:
        raise ScenarioError(path, "", "an existing TOML file", str(error)) from None
    except OSError as error:
        raise ScenarioError(path, "", "a readable TOML file", str(error)) from None
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(path, "", "valid TOML", str(error)) from None
    return parse_scenario(document, path)


_LOCATION = re.compile(r"^(?P<message>.*?)(?: - at `\$(?P<at>[^`]*)`)?$", re.DOTALL)
_STEP = re.compile(r"\.([^.\[]+)|\[(\d+)\]")
_NAMED = re.compile(r"^Object (?P<what>contains unknown|missing required) field `(?P<key>[^`]*)`")


def _explain(error: msgspec.ValidationError, document: Any, path: str) -> ScenarioError:
    """msgspec's first problem (``Expected `float` > 0.0 - at `$.vehicles[0].speed```) as a ScenarioError:
    the dotted field, what the schema expects there in words, the value the file has."""
    match = _LOCATION.match(str(error))
    message, at = (match.group("message"), match.group("at") or "") if match else (str(error), "")
    kind: Any = ScenarioFile
    value: Any = document
    where = ""
    for key, index in _STEP.findall(at):
        kind = _strip(kind)[0]
        if key:
            kind = _field_types(kind).get(key, Any)
            value = value.get(key) if isinstance(value, Mapping) else None
            where = f"{where}.{key}" if where else key
        else:
            kind = (get_args(kind) or (Any,))[0]
            value = value[int(index)] if isinstance(value, list) and int(index) < len(value) else None
            where = f"{where}[{index}]"
    named = _NAMED.match(message)
    if named:
        key = named.group("key")
        fields = _field_types(_strip(kind)[0])
        name = f"{where}.{key}" if where else key
        if named.group("what") == "contains unknown":
            return ScenarioError(path, name, "one of the keys " + ", ".join(fields), key)
        return ScenarioError(path, name, f"{_words(fields.get(key, Any))} (required)")
    if message.startswith("Expected") or message.startswith("Invalid enum value"):
        return ScenarioError(path, where, _words(kind), value)
    return ScenarioError(path, where, message[:1].lower() + message[1:], value)


def _strip(kind: Any) -> tuple[Any, list[Meta]]:
    """The type under ``Annotated`` and ``| UnsetType``, and its Meta."""
    metas: list[Meta] = []
    while True:
        if get_origin(kind) is Annotated:
            kind, *extra = get_args(kind)
            metas += [m for m in extra if isinstance(m, Meta)]
        elif get_origin(kind) in (Union, types.UnionType):
            kind = next(m for m in get_args(kind) if m is not UnsetType)
        else:
            return kind, metas


def _field_types(cls: Any) -> dict[str, Any]:
    """A Struct's keys as the file spells them → their types."""
    if not (isinstance(cls, type) and issubclass(cls, msgspec.Struct)):
        return {}
    hints = typing.get_type_hints(cls, include_extras=True)
    return {encoded: hints[name] for name, encoded in zip(cls.__struct_fields__, cls.__struct_encode_fields__,
                                                           strict=True)}


def _words(kind: Any) -> str:
    """``a number in (0.0, inf]``, ``an integer in [1, 255]``, ``a table {lat, lon, alt}``, ``one of px4, …``."""
    base, metas = _strip(kind)
    low = next((m.gt if m.gt is not None else m.ge for m in metas if m.gt is not None or m.ge is not None), None)
    high = next((m.le for m in metas if m.le is not None), None)
    if base is float:
        bracket = "(" if any(m.gt is not None for m in metas) else "["
        lowest, highest = float(-math.inf if low is None else low), float(math.inf if high is None else high)
        return f"a number in {bracket}{lowest}, {highest}]"
    if base is int:
        return "an integer" if low is None else f"an integer in [{low}, {high}]"
    if get_origin(base) is Literal:
        return "one of " + ", ".join(map(str, get_args(base)))
    if get_origin(base) is list:
        return "an array"
    if isinstance(base, type) and issubclass(base, msgspec.Struct):
        return "a table {" + ", ".join(_field_types(base)) + "}"
    return "a value"


# ---------------------------------------------------------------------------------------------------- writing


def _document(scenario: Scenario) -> dict[str, Any]:
    """The scenario as TOML-ready data, in the format's keys (empty arrays of tables left out)."""
    def plain(value: Any) -> Any:
        return list(value) if isinstance(value, tuple) else value

    vehicles = [
        {"sysid": v.sysid, "home": {"lat": v.home_lat, "lon": v.home_lon, "alt": v.home_alt},
         **{key: plain(value) for key in _VEHICLE_KEYS if (value := getattr(v, key)) is not None}}
        for v in scenario.vehicles
    ]
    units = [
        {"class": u.task_class, "lat": u.lat, "lon": u.lon, "appear_s": u.appear_s, "hold_s": u.hold_s,
         **({} if u.radius_m is None else {"radius_m": u.radius_m})}
        for u in scenario.units
    ]
    f = scenario.faults
    faults: dict[str, Any] = {
        "uplink": asdict(f.uplink),
        "downlink": asdict(f.downlink),
        "blackouts": [{"start_s": b.start_s, "end_s": b.end_s, "sysids": list(b.sysids)} for b in f.blackouts],
        "deaths": [{"sysid": d.sysid, "at_s": d.at_s} for d in f.deaths],
        "sensor_failures": [
            {"sysid": s.sysid, "at_s": s.at_s, "until_s": s.until_s,
             **({} if s.task_class is None else {"class": s.task_class})}
            for s in f.sensor_failures
        ],
    }
    document: dict[str, Any] = {
        "scenario": {"classes": scenario.classes, "dt": scenario.dt, "seed": scenario.seed, "flavor": scenario.flavor},
        "sensors": asdict(scenario.sensors),
        "vehicles": vehicles,
        "units": units,
        "faults": {key: value for key, value in faults.items() if value != []},
    }
    return {key: value for key, value in document.items() if value != []}


def format_scenario(scenario: Scenario) -> str:
    """The scenario as TOML text (written by tomli-w) that :func:`parse_scenario` reads back to an equal
    :class:`Scenario`."""
    return "# sitl_mock scenario (format: the docstring of sitl_mock.scenario)\n" + tomli_w.dumps(_document(scenario))


def write_scenario(scenario: Scenario, path: str) -> None:
    """Write ``scenario`` to ``path`` as TOML (see :func:`format_scenario`)."""
    with open(path, "w", encoding="utf-8") as stream:
        stream.write(format_scenario(scenario))


# ---------------------------------------------------------------------------------------------------- options


def default_vehicles(sysids: Sequence[int], home: tuple[float, float, float] = DEFAULT_HOME) -> tuple[VehicleSpec, ...]:
    """Vehicles with default performance standing ``HOME_SPACING_M`` apart on an east-west line from ``home``."""
    out = []
    for i, sysid in enumerate(sysids):
        lat, lon = offset(home[0], home[1], 0.0, i * HOME_SPACING_M)
        out.append(VehicleSpec(sysid=sysid, home_lat=lat, home_lon=lon, home_alt=home[2]))
    return tuple(out)


def random_units(
    demand: Sequence[int], centre: tuple[float, float], area_m: float, hold_s: float, seed: int
) -> tuple[WorkUnit, ...]:
    """``demand[k]`` units of class k, uniform in a square of side ``area_m`` around ``centre``, open at t=0."""
    rng = np.random.default_rng([seed, 0x756E697473])  # its own stream: "units"
    units = []
    for task_class, count in enumerate(demand):
        for _ in range(count):
            north, east = rng.uniform(-area_m / 2, area_m / 2, size=2)
            lat, lon = offset(centre[0], centre[1], float(north), float(east))
            units.append(WorkUnit(task_class=task_class, lat=lat, lon=lon, appear_s=0.0, hold_s=hold_s))
    return tuple(units)


def scenario_from_options(
    base: Scenario | None = None,
    *,
    sysids: Sequence[int] | None = None,
    home: tuple[float, float, float] | None = None,
    demand: Sequence[int] | None = None,
    area_m: float = 200.0,
    hold_s: float = 5.0,
    seed: int | None = None,
    dt: float | None = None,
    flavor: str | None = None,
    sensors: SensorSpec | None = None,
    faults: Faults | None = None,
) -> Scenario:
    """A scenario from a file's (``base``) with options laid over it; without ``base``, defaults.

    ``sysids`` (without ``base``) gives default vehicles; ``demand`` replaces the work units by random ones
    (``demand[k]`` units of class k in a square of ``area_m`` around the first home, seeded).
    """
    if base is None:
        vehicles = default_vehicles(sysids or [1], home or DEFAULT_HOME)
        scenario = Scenario(vehicles=vehicles)
    else:
        scenario = base
    if seed is not None:
        scenario = replace(scenario, seed=seed)
    if dt is not None:
        scenario = replace(scenario, dt=dt)
    if flavor is not None:
        scenario = replace(scenario, flavor=flavor)
    if sensors is not None:
        scenario = replace(scenario, sensors=sensors)
    if faults is not None:
        scenario = replace(scenario, faults=faults)
    if demand is not None:
        first = scenario.vehicles[0]
        units = random_units(demand, (first.home_lat, first.home_lon), area_m, hold_s, scenario.seed)
        scenario = replace(scenario, units=units, classes=max(scenario.classes, len(demand)))
    return scenario
