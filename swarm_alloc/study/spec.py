"""Study files: many replays described once — missions × configurations (a parameter grid) × seeds.

A study file (TOML, ``schema = "swarm-alloc/study"``, version 1)::

    schema = "swarm-alloc/study"
    version = 1
    name = "estimators"                  # required
    description = "..."
    missions = ["demo", "drift.toml"]    # built-in mission names, or paths relative to this file
    seeds = [1, 2, 3]                    # or { first = 1, count = 10 }
    duration_s = 600                     # optional: replay only the first S s of mission time
    retries = 1                          # a failed replay is tried this many more times (default 1)
    timeout_s = 900                      # optional: a replay still running after this many wall seconds has
                                         # its fleet stopped, so that it fails (and is retried) instead of hanging
    keep = "reports"                     # what a finished replay leaves: "reports" (mission.toml, report.json,
                                         # report.html) or "all" (also session.tlog, station.db, fleet files)

    [set]                                # overrides for every replay: mission-file fields, dotted
    "timing.decision_period_s" = 30.0

    [grid]                               # every combination of these values is one configuration
    "learning.estimator" = ["seed", "bayes"]
    "learning.mode" = ["normal", "experiment"]
    "faults.loss" = [0.0, 0.1]
    error = [                            # an axis of linked fields: each value a table (with a label)
        { label = "0", "operator.type_i" = 0.0, "operator.type_ii" = 0.0 },
        { label = "0.1", "operator.type_i" = 0.1, "operator.type_ii" = 0.1 },
    ]

    [[variants]]                         # optional named configurations, each crossed with the grid
    name = "bayes-500"
    set = { "learning.estimator" = "bayes", "learning.options.particles" = 500 }

A field is any mission-file field (``missions/README.md``): ``learning.estimator``, ``learning.options.*``,
``learning.mode``, ``learning.prior``, ``operator.type_i``/``type_ii``/``lost_rating``/``tolerance``,
``faults.loss``/``duplicate``/``reorder``/``delay_ms``, ``fleet.drones[k].battery_wh``, ``timing.*`` …
Dotted keys may be quoted (``"learning.mode" = …``) or nested tables (``[grid.learning] mode = […]``).

Each (mission, configuration, seed) is one task. Every configuration is applied to every mission and checked
by the mission parser (and the estimator's constructor) when the study is loaded, so a typo fails at once with
one error naming the study file and field — not half way through a night of replays.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta

from swarm_alloc.errors import InputFileError
from swarm_alloc.mission.decode import convert, read_toml
from swarm_alloc.mission.schema import FLOAT_MAX
from swarm_alloc.study.overrides import OverrideError, apply_overrides, flatten

#: the value of the ``schema`` key of every study file
SCHEMA = "swarm-alloc/study"
#: the study-file schema version this module reads
SCHEMA_VERSION = 1
#: what a finished replay leaves in its folder (see ``keep`` in the module docstring)
KEEP = ("reports", "all")
#: bumped when what a task computes changes, so that finished results of an older kind are not reused
TASK_FORMAT = 1


# ------------------------------------------------------------------------------------------------ the schema


class _Table(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    """A table of the study file: unknown keys are errors."""


class SeedRange(_Table, kw_only=True, frozen=True):
    """``seeds = { first, count }``: the seeds first, first + 1, …, first + count − 1."""

    first: Annotated[int, Meta(ge=0)] = 0
    count: Annotated[int, Meta(ge=1)]


class VariantTable(_Table, kw_only=True, frozen=True):
    """A named configuration: its mission-file fields (dotted keys or nested tables)."""

    name: str | None = None
    set: dict[str, Any] = msgspec.field(default_factory=dict)


Seeds = Annotated[list[Annotated[int, Meta(ge=0)]], Meta(min_length=1)]
SEEDS = "a non-empty array of integers or { first, count }"


class StudyFile(_Table, kw_only=True, frozen=True):
    """The study file's schema (version 1; the module docstring shows it). ``seeds`` may be left to the
    command line; ``set``, ``grid`` and the variants' ``set`` are mission-file fields, checked by the mission
    parser once the overrides are applied."""

    schema: Literal["swarm-alloc/study"]
    version: Literal[1]
    name: Annotated[str, Meta(min_length=1)]
    description: str = ""
    missions: Annotated[list[Annotated[str, Meta(min_length=1)]], Meta(min_length=1,
                                                                       description="mission names or paths")]
    seeds: Annotated[Seeds | SeedRange, Meta(extra={"expected": SEEDS})] | None = None
    duration_s: Annotated[float, Meta(gt=0.0, le=FLOAT_MAX, description="s of mission time")] | None = None
    retries: Annotated[int, Meta(ge=0, le=10)] = 1
    timeout_s: Annotated[float, Meta(gt=0.0, le=FLOAT_MAX, description="wall seconds per replay")] | None = None
    keep: Literal["reports", "all"] = "reports"
    set: Annotated[dict[str, Any], Meta(description="mission-file fields")] = msgspec.field(default_factory=dict)
    grid: Annotated[dict[str, Any], Meta(description="axes")] = msgspec.field(default_factory=dict)
    variants: Annotated[list[VariantTable], Meta(description="[[variants]] with name and set")] = msgspec.field(
        default_factory=list)


@dataclass(frozen=True)
class Configuration:
    """One point of the grid: a label, the value of each axis (for the tables) and the field overrides."""

    index: int
    label: str
    params: Mapping[str, Any]
    overrides: Mapping[str, Any]


@dataclass(frozen=True)
class MissionSource:
    """A mission of the study: its reference as written, the file found and its TOML data."""

    ref: str
    path: Path
    name: str
    data: Mapping[str, Any]


@dataclass(frozen=True)
class TaskSpec:
    """One replay to run: what the worker needs (the mission's text with the overrides applied, the seed and the
    duration) and where its results go. ``key`` is a digest of everything that determines the result."""

    task_id: str
    key: str
    mission: str
    config: str
    config_index: int
    params: Mapping[str, Any]
    seed: int
    duration_s: float | None
    mission_text: str
    timeout_s: float | None = None
    keep: str = "reports"

    @property
    def folder(self) -> str:
        """The task's folder under ``DIR/replays``."""
        return self.task_id


@dataclass(frozen=True)
class Study:
    """A loaded, validated study file."""

    path: str
    name: str
    description: str
    missions: tuple[MissionSource, ...]
    seeds: tuple[int, ...]
    configurations: tuple[Configuration, ...]
    axes: tuple[str, ...]
    duration_s: float | None
    retries: int
    tasks: tuple[TaskSpec, ...] = field(default=(), repr=False)
    timeout_s: float | None = None
    keep: str = "reports"


# ------------------------------------------------------------------------------------------------ reading


def load_study(
    path: str | Path, *, seeds: Sequence[int] | None = None, duration_s: float | None = None
) -> Study:
    """Read and validate the study file at ``path``; ``seeds`` / ``duration_s`` replace the file's (a quick
    look at a big study). Raises :class:`InputFileError` naming the file and field on the first problem."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(str(path), "", "an existing study file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputFileError(str(path), "", f"a readable UTF-8 text file ({error})") from None
    return parse_study(text, str(path), base=file.resolve().parent, seeds=seeds, duration_s=duration_s)


def parse_study(
    text: str,
    path: str = "<study>",
    *,
    base: Path | None = None,
    seeds: Sequence[int] | None = None,
    duration_s: float | None = None,
) -> Study:
    """Parse and validate a study's TOML ``text`` (``path`` names it in errors, ``base`` resolves mission paths)."""
    data = read_toml(text, path)
    if data.get("schema") != SCHEMA:
        raise InputFileError(path, "schema", f'"{SCHEMA}"', data.get("schema"))
    version = data.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version != SCHEMA_VERSION:
        raise InputFileError(path, "version", f"{SCHEMA_VERSION} (the study-file schema version this program reads)",
                             version)
    study = convert(data, StudyFile, path)
    missions = _read_missions(path, study.missions, base or Path.cwd())
    seed_list = tuple(int(s) for s in seeds) if seeds is not None else _read_seeds(path, study.seeds)
    duration = study.duration_s if duration_s is None else float(duration_s)
    timeout, keep = study.timeout_s, study.keep
    fixed = flatten(study.set)
    axes = _read_grid(path, study.grid)
    variants = _read_variants(path, study.variants)
    configurations = _configurations(fixed, axes, variants)
    axis_names = tuple(["variant"] if variants else []) + tuple(name for name, _values in axes)
    tasks = _tasks(path, missions, configurations, seed_list, duration, fixed, axes, variants)
    tasks = tuple(replace(t, timeout_s=timeout, keep=keep) for t in tasks)
    return Study(path, study.name, study.description, missions, seed_list, configurations, axis_names, duration,
                 study.retries, tasks, timeout, keep)


def _read_missions(path: str, refs: Sequence[str], base: Path) -> tuple[MissionSource, ...]:
    from swarm_alloc.mission import find_mission

    found: list[MissionSource] = []
    for k, ref in enumerate(refs):
        local = base / ref
        try:
            file = local if local.is_file() else find_mission(ref)
        except InputFileError as error:
            raise InputFileError(path, f"missions[{k}]", error.expected, ref) from None
        try:
            mission_data = tomllib.loads(file.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
            raise InputFileError(path, f"missions[{k}]", f"a readable mission file ({error})", ref) from None
        mission_name = mission_data.get("name")
        label = mission_name if isinstance(mission_name, str) and mission_name else file.stem
        if any(m.name == label for m in found):
            raise InputFileError(path, f"missions[{k}]", f"missions of distinct names ({label!r} twice)", ref)
        found.append(MissionSource(ref, file, label, mission_data))
    return tuple(found)


def _read_seeds(path: str, value: list[int] | SeedRange | None) -> tuple[int, ...]:
    if value is None:
        raise InputFileError(path, "seeds", f"{SEEDS} (required)")
    if isinstance(value, SeedRange):
        return tuple(range(value.first, value.first + value.count))
    if len(set(value)) != len(value):
        raise InputFileError(path, "seeds", "distinct seeds", value)
    return tuple(value)


def _read_grid(path: str, value: Mapping[str, Any]) -> list[tuple[str, list[tuple[str, dict[str, Any]]]]]:
    """The grid's axes: (name, [(value label, overrides)]) in file order."""
    axes: list[tuple[str, list[tuple[str, dict[str, Any]]]]] = []
    for key, values in _grid_leaves(value).items():
        where = f"grid.{_quote(key)}"
        if not isinstance(values, list) or not values:
            raise InputFileError(path, where, "a non-empty array of values", values)
        points: list[tuple[str, dict[str, Any]]] = []
        linked = all(isinstance(v, dict) for v in values)
        for k, item in enumerate(values):
            if linked:
                fields = flatten({f: v for f, v in item.items() if f != "label"})
                if not fields:
                    raise InputFileError(path, f"{where}[{k}]", "a table of at least one mission-file field", item)
                label = item.get("label", ", ".join(f"{_short(f)}={_text(v)}" for f, v in fields.items()))
                points.append((str(label), fields))
            elif isinstance(item, dict):
                raise InputFileError(path, f"{where}[{k}]", "values of one kind (all tables or no table)", item)
            else:
                points.append((_text(item), {key: item}))
        labels = [p[0] for p in points]
        if len(set(labels)) != len(labels):
            raise InputFileError(path, where, "distinct values (labels)", labels)
        axes.append((key, points))
    return axes


def _grid_leaves(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested grid tables → dotted axis names; a leaf is an array (of values, or of linked tables)."""
    leaves: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            leaves.update(_grid_leaves(value, name))
        else:
            leaves[name] = value
    return leaves


def _read_variants(path: str, entries: Sequence[VariantTable]) -> list[tuple[str, dict[str, Any]]]:
    variants: list[tuple[str, dict[str, Any]]] = []
    for k, entry in enumerate(entries):
        name = entry.name
        if not name or any(n == name for n, _ in variants):
            raise InputFileError(path, f"variants[{k}].name", "a non-empty name unique among the variants", name)
        variants.append((name, flatten(entry.set)))
    return variants


def _configurations(
    fixed: dict[str, Any],
    axes: list[tuple[str, list[tuple[str, dict[str, Any]]]]],
    variants: list[tuple[str, dict[str, Any]]],
) -> tuple[Configuration, ...]:
    configurations: list[Configuration] = []
    variant_points: list[tuple[str | None, dict[str, Any]]] = list(variants) if variants else [(None, {})]
    for variant, variant_set in variant_points:
        for combo in itertools.product(*(points for _name, points in axes)):
            overrides = {**fixed, **variant_set}
            params: dict[str, Any] = {} if variant is None else {"variant": variant}
            parts = [] if variant is None else [variant]
            for (axis, _points), (label, fields) in zip(axes, combo, strict=True):
                overrides.update(fields)
                params[axis] = next(iter(fields.values())) if list(fields) == [axis] else label
                parts.append(f"{_short(axis)}={label}")
            configurations.append(Configuration(len(configurations), " ".join(parts) or "base", params, overrides))
    return tuple(configurations)


def _tasks(
    path: str,
    missions: tuple[MissionSource, ...],
    configurations: tuple[Configuration, ...],
    seeds: tuple[int, ...],
    duration: float | None,
    fixed: dict[str, Any],
    axes: list[tuple[str, list[tuple[str, dict[str, Any]]]]],
    variants: list[tuple[str, dict[str, Any]]],
) -> tuple[TaskSpec, ...]:
    import tomli_w

    tasks = []
    for mission in missions:
        for config in configurations:
            where = _where(config, fixed, axes, variants)
            mission_text = _mission_text(path, mission, config, where, tomli_w)
            slug = _slug(config.label)
            for seed in seeds:
                material = json.dumps([TASK_FORMAT, mission_text, seed, duration], sort_keys=True)
                key = hashlib.sha256(material.encode()).hexdigest()
                task_id = f"{_slug(mission.name)}--{slug}--s{seed}-{key[:8]}"
                tasks.append(TaskSpec(task_id, key, mission.name, config.label, config.index, config.params, seed,
                                      duration, mission_text))
    return tuple(tasks)


def _where(
    config: Configuration,
    fixed: dict[str, Any],
    axes: list[tuple[str, list[tuple[str, dict[str, Any]]]]],
    variants: list[tuple[str, dict[str, Any]]],
) -> dict[str, str]:
    """For each overridden field, the study field it comes from (for error messages)."""
    where = {f: f"set.{_quote(f)}" for f in fixed}
    for k, (name, fields) in enumerate(variants):
        if config.params.get("variant") == name:
            where.update({f: f"variants[{k}].set.{_quote(f)}" for f in fields})
    for axis, points in axes:
        for k, (_label, fields) in enumerate(points):
            if all(config.overrides.get(f) == v for f, v in fields.items()):
                where.update({f: f"grid.{_quote(axis)}[{k}]" for f in fields})
                break
    return where


def _mission_text(path: str, mission: MissionSource, config: Configuration, where: dict[str, str], tomli_w: Any) -> str:
    from swarm_alloc.mission import parse_mission

    def blame(field_name: str) -> str:
        for override in sorted(config.overrides, key=len, reverse=True):
            if field_name == override or field_name.startswith(override + ".") or field_name.startswith(override + "["):
                return where.get(override, f"grid ({config.label})")
        for override in config.overrides:
            if override.startswith(field_name + ".") or override.startswith(field_name + "["):
                return where.get(override, f"grid ({config.label})")
        return f"missions ({mission.ref} with {config.label})"

    try:
        data = apply_overrides(mission.data, config.overrides)
    except OverrideError as error:
        bad = next(iter(config.overrides), "")
        for override in config.overrides:
            try:
                apply_overrides(mission.data, {override: config.overrides[override]})
            except OverrideError:
                bad = override
                break
        raise InputFileError(path, where.get(bad, bad), f"{error} in mission {mission.ref}", bad) from None
    text: str = tomli_w.dumps(data)
    try:
        parsed = parse_mission(text, f"{mission.ref} with {config.label}")
    except InputFileError as error:
        value = _lookup(config.overrides, error.field)
        raise InputFileError(path, blame(error.field), f"a value mission {mission.ref} accepts "
                             f"({error.field}: expected {error.expected})", value) from None
    _check_estimator(path, parsed, mission, config, where)
    return text


def _check_estimator(path: str, mission: Any, source: MissionSource, config: Configuration,
                     where: dict[str, str]) -> None:
    """Build the estimator once, as a session does (on the whole decision's (m + 1) × (n + 1) problem), so that a
    bad ``learning.options`` entry, or a learner that cannot hold the mission's size, fails now, not in every task."""
    from swarm_alloc.errors import InvalidProblemError
    from swarm_alloc.learning.estimators import make_estimator

    learning = mission.learning
    try:
        make_estimator(learning.estimator, mission.m + 1, mission.n + 1, seed=0, **dict(learning.options))
    except (InvalidProblemError, TypeError, ValueError) as error:
        fields = [f for f in config.overrides if f.startswith("learning.")]
        field_name = where.get(fields[0], fields[0]) if fields else "missions"
        raise InputFileError(path, field_name, f"estimator options that {learning.estimator!r} accepts in mission "
                             f"{source.ref}, at its {mission.m} classes × {mission.n} drones ({error})",
                             dict(learning.options)) from None


def _lookup(overrides: Mapping[str, Any], field_name: str) -> Any:
    for override, value in overrides.items():
        if field_name == override or field_name.startswith(override):
            return value
    return None


def _short(axis: str) -> str:
    """The last component of a dotted field (``learning.estimator`` → ``estimator``)."""
    return axis.rsplit(".", 1)[-1]


def _text(value: Any) -> str:
    if isinstance(value, float):
        return format(value, "g")
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(",", ":"))


def _quote(key: str) -> str:
    return f'"{key}"' if "." in key else key


def _slug(text: str) -> str:
    slug = re.sub(r"[^A-Za-z0-9_.=+-]+", "_", text).strip("_")
    return slug[:80] or "base"
