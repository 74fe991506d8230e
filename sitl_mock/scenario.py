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

:func:`load_scenario` reads such a file, :func:`write_scenario` writes one (the ground station's replay writes
its scenario with it), :func:`scenario_from_options` builds one from command-line options.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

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


# ---------------------------------------------------------------------------------------------------- reading


class _Reader:
    """Typed field access that raises ScenarioError naming the file and the dotted field."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, where: str, expected: str, got: object = None) -> ScenarioError:
        return ScenarioError(self.path, where, expected, got)

    def table(self, value: object, where: str, allowed: Sequence[str]) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(where, "a table", value)
        for key in value:
            if key not in allowed:
                raise self.fail(f"{where}.{key}" if where else key, "one of the keys " + ", ".join(allowed), key)
        return value

    def number(
        self, table: Mapping[str, Any], key: str, where: str, default: float, low: float = -math.inf,
        high: float = math.inf, low_open: bool = False,
    ) -> float:
        value = table.get(key, default)
        name = f"{where}.{key}" if where else key
        if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
            raise self.fail(name, "a number", value)
        value = float(value)
        too_low = value <= low if low_open else value < low
        if too_low or value > high:
            bracket = "(" if low_open else "["
            raise self.fail(name, f"a number in {bracket}{low}, {high}]", value)
        return value

    def integer(self, table: Mapping[str, Any], key: str, where: str, default: int | None, low: int, high: int) -> int:
        name = f"{where}.{key}" if where else key
        if key not in table and default is None:
            raise self.fail(name, f"an integer in [{low}, {high}] (required)")
        value = table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.fail(name, f"an integer in [{low}, {high}]", value)
        return value

    def array(self, table: Mapping[str, Any], key: str, where: str) -> list[Any]:
        value = table.get(key, [])
        if not isinstance(value, list):
            raise self.fail(f"{where}.{key}" if where else key, "an array", value)
        return value


_VEHICLE_KEYS = tuple(f.name for f in fields(VehicleSpec)
                      if f.name not in ("sysid", "home_lat", "home_lon", "home_alt"))


def _vehicle_options(reader: _Reader, table: Mapping[str, Any], where: str, classes: int | None) -> dict[str, Any]:
    """The performance keys of a vehicle (or of vehicle_defaults) that are present in ``table``."""
    out: dict[str, Any] = {}
    positive = {"speed", "climb_rate", "battery_wh", "acceptance_radius_m", "sensing_range_m"}
    for key in ("speed", "climb_rate", "battery_wh", "energy_per_m", "energy_per_hover_s", "acceptance_radius_m",
                "sensing_range_m"):
        if key in table:
            out[key] = reader.number(table, key, where, 0.0, low=0.0, low_open=key in positive)
    if "reserve" in table:
        out["reserve"] = reader.number(table, "reserve", where, 0.0, 0.0, 0.95)
    if "sensing" in table:
        items = reader.array(table, "sensing", where)
        upper = (classes - 1) if classes is not None else 999
        sensing = []
        for i, value in enumerate(items):
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= upper:
                raise reader.fail(f"{where}.sensing[{i}]", f"a task class index in [0, {upper}]", value)
            sensing.append(value)
        if len(set(sensing)) != len(sensing):
            raise reader.fail(f"{where}.sensing", "distinct class indices", items)
        out["sensing"] = tuple(sensing)
    return out


def _link_faults(reader: _Reader, value: object, where: str) -> LinkFaults:
    table = reader.table(value, where, ("loss", "dup", "reorder", "delay_ms"))
    return LinkFaults(
        loss=reader.number(table, "loss", where, 0.0, 0.0, 1.0),
        dup=reader.number(table, "dup", where, 0.0, 0.0, 1.0),
        reorder=reader.number(table, "reorder", where, 0.0, 0.0, 1.0),
        delay_ms=reader.number(table, "delay_ms", where, 0.0, 0.0, 60_000.0),
    )


def parse_scenario(document: Mapping[str, Any], path: str = "<scenario>") -> Scenario:
    """Build and check a :class:`Scenario` from a parsed TOML document; ``path`` names it in errors."""
    reader = _Reader(path)
    top = reader.table(document, "", ("scenario", "sensors", "vehicle_defaults", "vehicles", "units", "faults"))
    head = reader.table(top.get("scenario", {}), "scenario", ("classes", "dt", "seed", "flavor"))
    classes_given = "classes" in head
    classes = reader.integer(head, "classes", "scenario", 1, 1, 999)
    dt = reader.number(head, "dt", "scenario", 0.05, 0.0, 1.0, low_open=True)
    seed = reader.integer(head, "seed", "scenario", 0, 0, 2**63 - 1)
    flavor = head.get("flavor", "px4")
    if flavor not in FLAVORS:
        raise reader.fail("scenario.flavor", "one of " + ", ".join(FLAVORS), flavor)

    raw_units = reader.array(top, "units", "")
    units = []
    for i, raw in enumerate(raw_units):
        where = f"units[{i}]"
        unit = reader.table(raw, where, ("class", "lat", "lon", "appear_s", "hold_s", "radius_m"))
        upper = classes - 1 if classes_given else 999
        task_class = reader.integer(unit, "class", where, None, 0, upper)
        for key in ("lat", "lon"):
            if key not in unit:
                raise reader.fail(f"{where}.{key}", "a number (required)")
        radius = unit.get("radius_m")
        units.append(WorkUnit(
            task_class=task_class,
            lat=reader.number(unit, "lat", where, 0.0, -90.0, 90.0),
            lon=reader.number(unit, "lon", where, 0.0, -180.0, 180.0),
            appear_s=reader.number(unit, "appear_s", where, 0.0, 0.0),
            hold_s=reader.number(unit, "hold_s", where, 5.0, 0.0),
            radius_m=None if radius is None else reader.number(unit, "radius_m", where, 0.0, 0.0, low_open=True),
        ))
    if not classes_given and units:
        classes = max(1, 1 + max(u.task_class for u in units))

    sensors_table = reader.table(top.get("sensors", {}), "sensors", ("noise_sigma", "dropout", "rate_hz"))
    sensors = SensorSpec(
        noise_sigma=reader.number(sensors_table, "noise_sigma", "sensors", 0.3, 0.0),
        dropout=reader.number(sensors_table, "dropout", "sensors", 0.0, 0.0, 1.0),
        rate_hz=reader.number(sensors_table, "rate_hz", "sensors", 1.0, 0.0, 100.0, low_open=True),
    )

    defaults_table = reader.table(top.get("vehicle_defaults", {}), "vehicle_defaults", _VEHICLE_KEYS)
    defaults = _vehicle_options(reader, defaults_table, "vehicle_defaults", classes)
    raw_vehicles = reader.array(top, "vehicles", "")
    if not raw_vehicles:
        raise reader.fail("vehicles", "at least one [[vehicles]] table")
    vehicles = []
    seen: set[int] = set()
    for i, raw in enumerate(raw_vehicles):
        where = f"vehicles[{i}]"
        table = reader.table(raw, where, ("sysid", "home", *_VEHICLE_KEYS))
        sysid = reader.integer(table, "sysid", where, None, 1, 255)
        if sysid in seen:
            raise reader.fail(f"{where}.sysid", "a system id not used by another vehicle", sysid)
        seen.add(sysid)
        if "home" not in table:
            raise reader.fail(f"{where}.home", "a table {lat, lon, alt} (required)")
        home = reader.table(table["home"], f"{where}.home", ("lat", "lon", "alt"))
        for key in ("lat", "lon"):
            if key not in home:
                raise reader.fail(f"{where}.home.{key}", "a number (required)")
        options = {**defaults, **_vehicle_options(reader, table, where, classes)}
        vehicles.append(VehicleSpec(
            sysid=sysid,
            home_lat=reader.number(home, "lat", f"{where}.home", 0.0, -90.0, 90.0),
            home_lon=reader.number(home, "lon", f"{where}.home", 0.0, -180.0, 180.0),
            home_alt=reader.number(home, "alt", f"{where}.home", 0.0, -500.0, 9000.0),
            **options,
        ))

    faults_table = reader.table(
        top.get("faults", {}), "faults", ("uplink", "downlink", "blackouts", "deaths", "sensor_failures")
    )
    blackouts = []
    for i, raw in enumerate(reader.array(faults_table, "blackouts", "faults")):
        where = f"faults.blackouts[{i}]"
        table = reader.table(raw, where, ("start_s", "end_s", "sysids"))
        start = reader.number(table, "start_s", where, 0.0, 0.0)
        end = reader.number(table, "end_s", where, math.inf, start)
        sysids = tuple(_known_sysid(reader, v, f"{where}.sysids[{j}]", seen)
                       for j, v in enumerate(reader.array(table, "sysids", where)))
        blackouts.append(Blackout(start, end, sysids))
    deaths = []
    for i, raw in enumerate(reader.array(faults_table, "deaths", "faults")):
        where = f"faults.deaths[{i}]"
        table = reader.table(raw, where, ("sysid", "at_s"))
        deaths.append(VehicleDeath(_known_sysid(reader, table.get("sysid"), f"{where}.sysid", seen),
                                   reader.number(table, "at_s", where, 0.0, 0.0)))
    failures = []
    for i, raw in enumerate(reader.array(faults_table, "sensor_failures", "faults")):
        where = f"faults.sensor_failures[{i}]"
        table = reader.table(raw, where, ("sysid", "at_s", "class", "until_s"))
        at = reader.number(table, "at_s", where, 0.0, 0.0)
        failures.append(SensorFailure(
            sysid=_known_sysid(reader, table.get("sysid"), f"{where}.sysid", seen),
            at_s=at,
            task_class=None if "class" not in table else reader.integer(table, "class", where, None, 0, classes - 1),
            until_s=reader.number(table, "until_s", where, math.inf, at),
        ))
    faults = Faults(
        uplink=_link_faults(reader, faults_table.get("uplink", {}), "faults.uplink"),
        downlink=_link_faults(reader, faults_table.get("downlink", {}), "faults.downlink"),
        blackouts=tuple(blackouts), deaths=tuple(deaths), sensor_failures=tuple(failures),
    )
    return Scenario(vehicles=tuple(vehicles), units=tuple(units), classes=classes, dt=dt, seed=seed,
                    flavor=flavor, sensors=sensors, faults=faults)


def _known_sysid(reader: _Reader, value: object, where: str, known: set[int]) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value not in known:
        raise reader.fail(where, "the sysid of a vehicle of this scenario", value)
    return value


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


# ---------------------------------------------------------------------------------------------------- writing


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def format_scenario(scenario: Scenario) -> str:
    """The scenario as TOML text that :func:`parse_scenario` reads back to an equal :class:`Scenario`."""
    lines = ["# sitl_mock scenario (format: the docstring of sitl_mock.scenario)", "[scenario]",
             f"classes = {scenario.classes}", f"dt = {scenario.dt!r}", f"seed = {scenario.seed}",
             f"flavor = {_toml_value(scenario.flavor)}", "", "[sensors]"]
    for f in fields(SensorSpec):
        lines.append(f"{f.name} = {_toml_value(getattr(scenario.sensors, f.name))}")
    for vehicle in scenario.vehicles:
        lines += ["", "[[vehicles]]", f"sysid = {vehicle.sysid}",
                  f"home = {{ lat = {vehicle.home_lat!r}, lon = {vehicle.home_lon!r}, alt = {vehicle.home_alt!r} }}"]
        for key in _VEHICLE_KEYS:
            value = getattr(vehicle, key)
            if value is not None:
                lines.append(f"{key} = {_toml_value(value)}")
    for unit in scenario.units:
        lines += ["", "[[units]]", f"class = {unit.task_class}", f"lat = {unit.lat!r}", f"lon = {unit.lon!r}",
                  f"appear_s = {unit.appear_s!r}", f"hold_s = {unit.hold_s!r}"]
        if unit.radius_m is not None:
            lines.append(f"radius_m = {unit.radius_m!r}")
    faults = scenario.faults
    for name, link in (("uplink", faults.uplink), ("downlink", faults.downlink)):
        lines += ["", f"[faults.{name}]"] + [f"{f.name} = {getattr(link, f.name)!r}" for f in fields(LinkFaults)]
    for blackout in faults.blackouts:
        lines += ["", "[[faults.blackouts]]", f"start_s = {_toml_value(blackout.start_s)}",
                  f"end_s = {_toml_value(blackout.end_s)}", f"sysids = {_toml_value(blackout.sysids)}"]
    for death in faults.deaths:
        lines += ["", "[[faults.deaths]]", f"sysid = {death.sysid}", f"at_s = {death.at_s!r}"]
    for failure in faults.sensor_failures:
        lines += ["", "[[faults.sensor_failures]]", f"sysid = {failure.sysid}", f"at_s = {failure.at_s!r}",
                  f"until_s = {_toml_value(failure.until_s)}"]
        if failure.task_class is not None:
            lines.append(f"class = {failure.task_class}")
    return "\n".join(lines) + "\n"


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
