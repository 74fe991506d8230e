"""The mission file's schema, version 1: one msgspec Struct per table, with its keys' types, bounds and defaults.

The file format for users is ``missions/README.md``; in short::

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

Every number is finite; bounds are ``msgspec.Meta``; unknown keys are refused (``forbid_unknown_fields``: a typo
must not fall back to a default silently). A key whose absence means something (a drone key left to
``[fleet.defaults]``, a position given one way or the other) is ``UNSET`` when absent. What one table cannot say
alone — references to classes and drones, unique names and system ids, a position given one way only, times
within the mission — is checked by :mod:`swarm_alloc.mission.parser`.
"""

from __future__ import annotations

import sys
from typing import Annotated, Any, Literal, get_args

import msgspec
from msgspec import UNSET, Meta, UnsetType

#: the value of the ``schema`` key every mission file carries
SCHEMA = "swarm-alloc/mission"
#: the schema version this module reads (files with another version are refused)
SCHEMA_VERSION = 1

#: the largest finite float: the bound that makes a number finite (msgspec's Meta takes finite bounds only)
FLOAT_MAX = sys.float_info.max

Number = Annotated[float, Meta(ge=-FLOAT_MAX, le=FLOAT_MAX)]
NonNegative = Annotated[float, Meta(ge=0.0, le=FLOAT_MAX)]
Positive = Annotated[float, Meta(gt=0.0, le=FLOAT_MAX)]
Fraction = Annotated[float, Meta(ge=0.0, le=1.0)]
Percent = Annotated[float, Meta(ge=0.0, le=100.0)]
Latitude = Annotated[float, Meta(ge=-90.0, le=90.0)]
Longitude = Annotated[float, Meta(ge=-180.0, le=180.0)]
Count = Annotated[int, Meta(ge=0)]
SysId = Annotated[int, Meta(ge=1, le=255)]
Name = Annotated[str, Meta(min_length=1)]

Flavor = Literal["px4", "ardupilot"]
SmoothingModel = Literal["level", "trend", "count"]
Mode = Literal["normal", "experiment"]
QuestionKind = Literal["rating", "comparison"]
Prior = Literal["value-model", "none"]
#: the names of ``swarm_alloc.learning.estimators.ESTIMATORS`` (this layer is below learning; a test keeps them equal)
Estimator = Literal["seed", "bayes", "posterior", "gaussian"]

#: the flavours of autopilot a drone may have (they number mission items differently)
FLAVORS: tuple[str, ...] = get_args(Flavor)
#: the smoothing models of :mod:`swarm_alloc.planning.smoothing`
SMOOTHING_MODELS: tuple[str, ...] = get_args(SmoothingModel)
#: the learning modes (DESIGN §3)
MODES: tuple[str, ...] = get_args(Mode)
#: what the estimator's prior is
PRIORS: tuple[str, ...] = get_args(Prior)
#: the inverse-TP estimators a mission may name
ESTIMATOR_NAMES: tuple[str, ...] = get_args(Estimator)


class Table(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    """A TOML table of the file: unknown keys are errors."""


# --------------------------------------------------------------------------------------------- positions


class Position(Table, kw_only=True, frozen=True):
    """Either ``lat``/``lon`` (deg) [and ``alt``, m AMSL], or ``east_m``/``north_m`` (m) from ``[origin]``;
    ``alt`` defaults to the origin's."""

    lat: Latitude | UnsetType = UNSET
    lon: Longitude | UnsetType = UNSET
    alt: Number | UnsetType = UNSET
    east_m: Number | UnsetType = UNSET
    north_m: Number | UnsetType = UNSET


class AreaTable(Position, kw_only=True, frozen=True):
    """A class's area: a position and the radius (m) of the disc its work units lie in."""

    radius_m: NonNegative


class UnitTable(Position, kw_only=True, frozen=True):
    """An explicitly placed work unit: a position and when it appears (s of mission time)."""

    t_s: NonNegative = 0.0


class OriginTable(Table, kw_only=True, frozen=True):
    """The reference point of the mission area: lat, lon (deg), alt (m AMSL)."""

    lat: Latitude
    lon: Longitude
    alt: Number = 0.0


# --------------------------------------------------------------------------------------------- the station


class TimingTable(Table, kw_only=True, frozen=True):
    """Decision period and duration (s of mission time), replay speedup (×)."""

    decision_period_s: Positive = 60.0
    duration_s: Positive = 1800.0
    speedup: Positive = 60.0


class SensingTable(Table, kw_only=True, frozen=True):
    """Noise σ of a demand reading (units), probability a reading is missing, time between readings (s)."""

    noise_sigma: NonNegative = 1.0
    dropout: Fraction = 0.1
    period_s: Positive = 1.0


class SmoothingTable(Table, kw_only=True, frozen=True):
    """Kalman smoothing of demand: the model, the process noise (units/√s), the outlier gate (σ, 0 = none)."""

    model: SmoothingModel = "level"
    process_sigma: Positive = 0.05
    gate_sigma: NonNegative = 5.0


class SituationTable(Table, kw_only=True, frozen=True):
    """Battery (%) below which a drone takes no work, demand move (units) that starts a cycle, units per sortie."""

    low_battery_pct: Percent = 25.0
    demand_threshold: NonNegative = 2.0
    max_units_per_drone: Count = 0


class ValueModelTable(Table, kw_only=True, frozen=True):
    """The a-priori value model's weights: per km, per Wh, and the value of an incapable pair."""

    distance_weight: Number = 1.0
    energy_weight: Number = 0.1
    incapable_value: Number = -10.0


class LearningTable(Table, kw_only=True, frozen=True):
    """The estimator, the mode, the prior, the candidate plans per cycle in experiment mode, the expected regret
    up to which an experiment is flown, the operator-time budget and kinds of questions about plans not flown,
    whether the operator corrects flown plans, the estimator's options (passed as they are)."""

    estimator: Estimator = "bayes"
    mode: Mode = "normal"
    prior: Prior = "value-model"
    candidates: Annotated[int, Meta(ge=1)] = 20
    experiment_budget: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.02
    questions_per_hour: Annotated[float, Meta(ge=0.0)] = 60.0
    questions: list[QuestionKind] | None = None
    corrections: bool = False
    options: dict[str, Any] = msgspec.field(default_factory=dict)


# --------------------------------------------------------------------------------------------- fleet, classes


class DroneKeys(Table, kw_only=True, frozen=True):
    """The keys of a drone that ``[fleet.defaults]`` may set (every one UNSET when absent): speeds (m/s), battery
    (Wh), energy per km (Wh) and hover power (W), reserve (%), class names it serves and senses, autopilot, home."""

    speed_mps: Positive | UnsetType = UNSET
    climb_mps: Positive | UnsetType = UNSET
    battery_wh: Positive | UnsetType = UNSET
    wh_per_km: NonNegative | UnsetType = UNSET
    hover_w: NonNegative | UnsetType = UNSET
    reserve_pct: Percent | UnsetType = UNSET
    capabilities: list[str] | UnsetType = UNSET
    senses: list[str] | UnsetType = UNSET
    flavor: Flavor | UnsetType = UNSET
    home: Position | UnsetType = UNSET


class DroneTable(DroneKeys, kw_only=True, frozen=True):
    """One ``[[fleet.drones]]`` entry: a MAVLink system id, a name, and any drone key."""

    sysid: SysId
    name: str | UnsetType = UNSET


class FleetTable(Table, kw_only=True, frozen=True):
    """``[fleet.defaults]`` and the ``[[fleet.drones]]`` (columns of every matrix, in order)."""

    drones: list[DroneTable]
    defaults: DroneKeys = msgspec.field(default_factory=DroneKeys)


class ArrivalTable(Table, kw_only=True, frozen=True):
    """``units`` new work units appear at ``t_s`` (s of mission time)."""

    t_s: NonNegative
    units: Count


class ClassTable(Table, kw_only=True, frozen=True):
    """One ``[[classes]]`` entry (a row of every matrix): its area, one unit's visit (hold s, altitude m above
    home, acceptance radius m), its a-priori reward, and how its units appear."""

    name: Name
    area: AreaTable
    hold_s: NonNegative = 10.0
    altitude_m: Positive = 30.0
    acceptance_m: Positive = 5.0
    reward: Number = 10.0
    initial_units: Count = 0
    arrivals: list[ArrivalTable] = msgspec.field(default_factory=list)
    units: list[UnitTable] = msgspec.field(default_factory=list)
    arrival_rate_per_min: NonNegative = 0.0


# --------------------------------------------------------------------------------------------- simulation only


class WeightsTable(Table, kw_only=True, frozen=True):
    """The value model's weights the simulated operator really uses (each UNSET: the mission's own)."""

    distance_weight: Number | UnsetType = UNSET
    energy_weight: Number | UnsetType = UNSET
    incapable_value: Number | UnsetType = UNSET


class CellTable(Table, kw_only=True, frozen=True):
    """A personal like (delta > 0) or dislike of the simulated operator for one (class name, drone sysid)."""

    task_class: str = msgspec.field(name="class")
    drone: SysId
    delta: Number


class TruthTable(Table, kw_only=True, frozen=True):
    """The simulated operator's truth: an explicit matrix (m rows of n numbers), or the value model with its own
    weights and per-class rewards, per-cell deltas and seeded noise σ."""

    matrix: list[list[Number]] | UnsetType = UNSET
    weights: WeightsTable = msgspec.field(default_factory=WeightsTable)
    rewards: dict[str, Number] = msgspec.field(default_factory=dict)
    cells: list[CellTable] = msgspec.field(default_factory=list)
    perturbation_sigma: NonNegative = 0.0


class DriftTable(TruthTable, kw_only=True, frozen=True):
    """From decision cycle ``at_cycle`` on, the truth is this entry's."""

    at_cycle: Annotated[int, Meta(ge=1)]


class OperatorTable(Table, kw_only=True, frozen=True):
    """The simulated operator: tolerance (share of the best value), error rates, lost ratings, seed (default:
    the file's), truth and drift."""

    tolerance: Fraction = 0.0
    type_i: Fraction = 0.0
    type_ii: Fraction = 0.0
    lost_rating: Fraction = 0.0
    seed: int | UnsetType = UNSET
    truth: TruthTable = msgspec.field(default_factory=TruthTable)
    drift: list[DriftTable] = msgspec.field(default_factory=list)


class VehicleLostTable(Table, kw_only=True, frozen=True):
    """Vehicle ``sysid`` dies at ``at_s`` (s of mission time, within the mission)."""

    sysid: SysId
    at_s: NonNegative


class BlackoutTable(Table, kw_only=True, frozen=True):
    """No link with ``sysids`` (none: every vehicle) from ``start_s`` for ``duration_s`` (s)."""

    start_s: NonNegative
    duration_s: Positive
    sysids: list[int] = msgspec.field(default_factory=list)


class SensorFailureTable(Table, kw_only=True, frozen=True):
    """Vehicle ``sysid`` stops sensing ``classes`` (names; none: every class) at ``at_s`` (s)."""

    sysid: SysId
    at_s: NonNegative
    classes: list[str] = msgspec.field(default_factory=list)


class FaultsTable(Table, kw_only=True, frozen=True):
    """Link faults (probabilities per packet, each direction; one-way delay in ms) and scheduled failures."""

    loss: Fraction = 0.0
    duplicate: Fraction = 0.0
    reorder: Fraction = 0.0
    delay_ms: NonNegative = 0.0
    vehicle_lost: list[VehicleLostTable] = msgspec.field(default_factory=list)
    blackouts: list[BlackoutTable] = msgspec.field(default_factory=list)
    sensor_failures: list[SensorFailureTable] = msgspec.field(default_factory=list)


# --------------------------------------------------------------------------------------------- the file


class MissionFile(Table, kw_only=True, frozen=True):
    """A whole mission file. ``schema`` and ``version`` are checked before the rest (a file of another kind or
    version is refused by them, not by its first unknown key)."""

    schema: Literal["swarm-alloc/mission"]
    version: Literal[1]
    name: Name
    description: str = ""
    seed: Count = 0
    origin: OriginTable
    timing: TimingTable = msgspec.field(default_factory=TimingTable)
    sensing: SensingTable = msgspec.field(default_factory=SensingTable)
    smoothing: SmoothingTable = msgspec.field(default_factory=SmoothingTable)
    situation: SituationTable = msgspec.field(default_factory=SituationTable)
    value_model: ValueModelTable = msgspec.field(default_factory=ValueModelTable)
    fleet: FleetTable
    classes: list[ClassTable]
    operator: OperatorTable = msgspec.field(default_factory=OperatorTable)
    learning: LearningTable = msgspec.field(default_factory=LearningTable)
    faults: FaultsTable = msgspec.field(default_factory=FaultsTable)
