"""The situation requiring a decision, {a, b}, from the fleet's telemetry.

The station fills a :class:`FleetSnapshot` from its telemetry view (one :class:`DroneSnapshot` per drone of
the mission) and a :class:`SituationBuilder` turns it into a :class:`Situation`:

    a_i = max(0, round(ℓ_i) − committed_i)                      (whole units of class i to plan)

with ℓ_i the Kalman-smoothed open work of class i (:mod:`swarm_alloc.planning.smoothing`) — while class i was
never sensed, the mission's known open units of class i (its sites; 0 when none are given) — and committed_i
the units of class i already in flight on busy drones (not yet done, so still sensed as open);

    b_j = 0                                      if drone j is lost, busy, not ready (its autopilot's
                                                 pre-arm checks fail), has no battery reading, or its
                                                 battery is below ``low_battery_pct``
    b_j = min(K_max, ⌊W_j / Ē_j⌋, Σ_{i ∈ cap_j} a_i)   otherwise, where
    W_j = battery_wh_j · (remaining_j − reserve_pct_j) / 100          (Wh it may spend; ≤ 0 → b_j = 0)
    Ē_j = Σ_{i ∈ cap_j} a_i E_ij / Σ_{i ∈ cap_j} a_i  (E_ij of :mod:`swarm_alloc.learning.value_model` from the drone's
          current position; the plain mean over cap_j when none of its classes has work)

K_max is ``max_units_per_drone`` (no cap when 0) and cap_j the classes drone j can serve. A drone is capped
at the work it could do at all, so that a balanced TP does not push it into classes it cannot serve.
Each b_j comes with its reason (``"ok"``, ``"lost"``, ``"busy"``, ``"not ready: <the vehicle's reason>"``,
``"low battery"``, ``"no battery data"``,
``"reserve"``, ``"no work it can do"``).
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.value_model import sortie_units, unit_energy_wh
from swarm_alloc.mission import GeoPoint, Mission
from swarm_alloc.planning.routes import distances_m
from swarm_alloc.planning.smoothing import DemandSmoother, Reading, raw_levels

#: the NAMED_VALUE_FLOAT name of sensed demand: ``demand.<k>``, k the 0-based class index (≤ 10 characters)
DEMAND_NAME = re.compile(r"^demand\.(\d{1,3})$")


def demand_name(class_index: int) -> str:
    """The NAMED_VALUE_FLOAT name a vehicle uses for class ``class_index``'s demand."""
    return f"demand.{class_index}"


@functools.lru_cache(maxsize=1024)
def parse_demand_name(name: str) -> int | None:
    """The class index of a ``demand.<k>`` name, or None for any other name (kept per name: a station reads the
    same few names from every drone at every look)."""
    match = DEMAND_NAME.match(name.rstrip("\x00"))
    return int(match.group(1)) if match else None


@dataclass(frozen=True)
class DemandReading:
    """The latest ``demand.<k>`` reading of one drone: class k, the value (open units) and when it arrived
    (s, the station's clock)."""

    class_index: int
    value: float
    time_s: float


@dataclass(frozen=True)
class DroneSnapshot:
    """What the station knows of one drone now.

    ``lat``/``lon`` in degrees, ``alt`` in m above home (NaN if no position yet); ``battery_pct`` remaining
    0–100 (NaN if unknown); ``lost`` — no heartbeat for the liveness timeout; ``busy`` — flying a mission
    the station will not replace this cycle; ``demand`` — its latest demand readings; ``not_ready`` — why its
    autopilot would not fly now (its own words), '' when ready.
    """

    sysid: int
    lat: float
    lon: float
    alt: float
    battery_pct: float
    lost: bool = False
    busy: bool = False
    demand: tuple[DemandReading, ...] = ()
    not_ready: str = ""

    @classmethod
    def from_named_values(
        cls,
        sysid: int,
        lat: float,
        lon: float,
        alt: float,
        battery_pct: float,
        named_values: Mapping[str, tuple[float, float]],
        *,
        lost: bool = False,
        busy: bool = False,
    ) -> DroneSnapshot:
        """Build a snapshot from a telemetry view's named values ``{name: (value, arrival time s)}``; names
        that are not ``demand.<k>`` are ignored."""
        readings = []
        for name, (value, time_s) in named_values.items():
            k = parse_demand_name(name)
            if k is not None:
                readings.append(DemandReading(k, float(value), float(time_s)))
        readings.sort(key=lambda r: r.class_index)
        return cls(sysid, lat, lon, alt, battery_pct, lost, busy, tuple(readings))


@dataclass(frozen=True)
class FleetSnapshot:
    """Every drone's snapshot at station time ``time_s`` (s)."""

    time_s: float
    drones: tuple[DroneSnapshot, ...]


@dataclass(frozen=True)
class Situation:
    """A situation requiring a decision, at ``time_s``.

    ``supply`` a (m,) int64 and ``demand`` b (n,) int64 are the TP's row and column sums. ``smoothed`` (m,)
    are the filtered levels (units, NaN if a class was never read), ``sigma`` (m,) their standard deviations,
    ``raw`` (m,) the mean of the latest readings (NaN if none), ``committed`` (m,) units in flight,
    ``available_wh`` (n,) W_j, ``unit_energy_wh`` (n,) Ē_j and ``reasons`` (n,) why each b_j is what it is.
    """

    time_s: float
    supply: NDArray[np.int64]
    demand: NDArray[np.int64]
    smoothed: NDArray[np.float64]
    sigma: NDArray[np.float64]
    raw: NDArray[np.float64]
    committed: NDArray[np.int64]
    available_wh: NDArray[np.float64]
    unit_energy_wh: NDArray[np.float64]
    reasons: tuple[str, ...]
    sysids: tuple[int, ...]

    @property
    def total_supply(self) -> int:
        return int(self.supply.sum())

    @property
    def total_demand(self) -> int:
        return int(self.demand.sum())


def drone_capacity(
    mission: Mission,
    j: int,
    snapshot: DroneSnapshot,
    supply: NDArray[np.int64],
) -> tuple[int, float, float, str]:
    """b_j, W_j (Wh), Ē_j (Wh per unit) and the reason, by the module's formula — one drone at a time (the
    reference that :func:`fleet_capacity`, which the builder uses, computes for the whole fleet at once)."""
    drone = mission.drones[j]
    if snapshot.lost:
        return 0, 0.0, math.nan, "lost"
    if snapshot.busy:
        return 0, 0.0, math.nan, "busy"
    if snapshot.not_ready:
        return 0, 0.0, math.nan, f"not ready: {snapshot.not_ready}"
    if not math.isfinite(snapshot.battery_pct):
        return 0, 0.0, math.nan, "no battery data"
    if snapshot.battery_pct < mission.situation.low_battery_pct:
        return 0, 0.0, math.nan, "low battery"
    available = drone.battery_wh * (snapshot.battery_pct - drone.reserve_pct) / 100.0
    if available <= 0:
        return 0, available, math.nan, "reserve"
    position = drone.home
    if math.isfinite(snapshot.lat) and math.isfinite(snapshot.lon):
        position = GeoPoint(snapshot.lat, snapshot.lon, drone.home.alt)
    k = sortie_units(mission)
    energies = np.array([unit_energy_wh(drone, mission.classes[i], position, k) for i in drone.capabilities])
    work = np.array([supply[i] for i in drone.capabilities], dtype=np.float64)
    mean_energy = float(np.average(energies, weights=work) if work.sum() > 0 else energies.mean())
    doable = int(work.sum())
    units = math.floor(available / mean_energy) if mean_energy > 0 else doable
    cap = mission.situation.max_units_per_drone
    if cap > 0:
        units = min(units, cap)
    if doable == 0:
        return 0, available, mean_energy, "no work it can do"
    return max(0, min(units, doable)), available, mean_energy, "ok"


def unit_energies(mission: Mission, lat: NDArray[np.float64], lon: NDArray[np.float64]) -> NDArray[np.float64]:
    """E (n, m), Wh per unit: :func:`~swarm_alloc.learning.value_model.unit_energy_wh` of every drone at
    (``lat``, ``lon``) (n,) for every class, in its order of operations (the same numbers bit for bit)."""
    k = max(1, sortie_units(mission))
    centre_lat = np.array([c.area.center.lat for c in mission.classes], dtype=np.float64)
    centre_lon = np.array([c.area.center.lon for c in mission.classes], dtype=np.float64)
    radius = np.array([c.area.radius_m for c in mission.classes], dtype=np.float64)
    hold = np.array([c.hold_s for c in mission.classes], dtype=np.float64)
    wh_per_m = np.array([d.wh_per_m for d in mission.drones], dtype=np.float64)[:, None]
    wh_per_hover_s = np.array([d.wh_per_hover_s for d in mission.drones], dtype=np.float64)[:, None]
    speed = np.array([d.speed_mps for d in mission.drones], dtype=np.float64)[:, None]
    distance = distances_m(lat[:, None], lon[:, None], centre_lat[None, :], centre_lon[None, :])
    travel = 2.0 * distance / k + radius[None, :]
    out: NDArray[np.float64] = wh_per_m * travel + wh_per_hover_s * (travel / speed + hold[None, :])
    return out


def fleet_capacity(
    mission: Mission, snapshots: Sequence[DroneSnapshot | None], supply: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], tuple[str, ...]]:
    """(b (n,), W (n,) Wh, Ē (n,) Wh per unit, reasons) of every drone by the module's formula, the fleet at once;
    ``snapshots[j]`` is drone j's (None: not heard, so lost). The same numbers as :func:`drone_capacity` per
    drone: the weighted mean Ē_j is taken over the drones of one capability set together, as for one drone."""
    n = mission.n
    drones = mission.drones
    seen = [s is not None for s in snapshots]
    lost = np.array([s is None or s.lost for s in snapshots], dtype=bool)
    busy = np.array([s is not None and s.busy for s in snapshots], dtype=bool)
    not_ready = np.array([s is not None and bool(s.not_ready) for s in snapshots], dtype=bool)
    battery = np.array([math.nan if s is None else s.battery_pct for s in snapshots], dtype=np.float64)
    lat = np.array([d.home.lat for d in drones], dtype=np.float64)
    lon = np.array([d.home.lon for d in drones], dtype=np.float64)
    for j, snap in enumerate(snapshots):
        if snap is not None and math.isfinite(snap.lat) and math.isfinite(snap.lon):
            lat[j], lon[j] = snap.lat, snap.lon
    battery_wh = np.array([d.battery_wh for d in drones], dtype=np.float64)
    reserve = np.array([d.reserve_pct for d in drones], dtype=np.float64)
    with np.errstate(invalid="ignore"):
        available = battery_wh * (battery - reserve) / 100.0
        low = battery < mission.situation.low_battery_pct
    no_data = ~np.isfinite(battery)
    # the first reason that holds, in the formula's order
    reasons = np.select(
        [lost, busy, not_ready, no_data, low, available <= 0],
        ["lost", "busy", "not ready", "no battery data", "low battery", "reserve"], "ok",
    ).astype(object)
    for k in np.flatnonzero(not_ready & ~lost & ~busy).tolist():
        unready = snapshots[k]
        if unready is not None:
            reasons[k] = f"not ready: {unready.not_ready}"
    out_w = np.where(lost | busy | not_ready | no_data | low, 0.0, available)
    out_w[~np.array(seen, dtype=bool)] = 0.0
    out_e = np.full(n, math.nan)
    out_b = np.zeros(n, dtype=np.int64)
    candidates = np.flatnonzero(reasons == "ok")
    if candidates.size:
        energy = unit_energies(mission, lat, lon)
        work_all = supply.astype(np.float64)
        cap = mission.situation.max_units_per_drone
        groups: dict[tuple[int, ...], list[int]] = {}
        for j in candidates.tolist():
            groups.setdefault(drones[j].capabilities, []).append(j)
        for classes, members in groups.items():
            rows = np.array(members, dtype=np.int64)
            cols = np.array(classes, dtype=np.int64)
            if cols.size == 0:
                reasons[rows] = "no work it can do"
                continue
            e = energy[np.ix_(rows, cols)]  # (drones, their classes), one row a drone's energies as per drone
            work = np.broadcast_to(work_all[cols], e.shape)
            total = work[0].sum()
            mean = np.average(e, weights=work, axis=1) if total > 0 else e.mean(axis=1)
            doable = int(total)
            with np.errstate(divide="ignore", invalid="ignore"):
                units = np.where(mean > 0, np.floor(available[rows] / mean), doable)
            if cap > 0:
                units = np.minimum(units, cap)
            out_e[rows] = mean
            if doable == 0:
                reasons[rows] = "no work it can do"
                continue
            out_b[rows] = np.maximum(0, np.minimum(units, doable)).astype(np.int64)
    return out_b, out_w, out_e, tuple(str(r) for r in reasons)


class SituationBuilder:
    """Turns fleet snapshots into situations for one mission, smoothing demand across calls.

    Call :meth:`observe` as often as telemetry allows (every new reading improves the filter; the same
    reading seen twice is fused once), and :meth:`situation` when a decision is due. ``done`` (m,) passed to
    either is the work completed since the previous call (units per class, from MISSION_ITEM_REACHED).
    """

    def __init__(self, mission: Mission, smoother: DemandSmoother | None = None) -> None:
        self.mission = mission
        spec = mission.smoothing
        self.smoother = smoother or DemandSmoother(
            mission.m,
            model=spec.model,
            measurement_sigma=max(mission.sensing.noise_sigma, 1e-6),
            process_sigma=spec.process_sigma,
            gate_sigma=spec.gate_sigma,
        )
        if self.smoother.n_classes != mission.m:
            raise InvalidProblemError(
                f"smoother: expected {mission.m} classes (the mission's), got {self.smoother.n_classes}"
            )
        self._sysids = tuple(d.sysid for d in mission.drones)

    def _readings(self, snapshot: FleetSnapshot) -> list[Reading]:
        readings = []
        for drone in snapshot.drones:
            if drone.sysid not in self._sysids:
                raise InvalidProblemError(f"snapshot: system id {drone.sysid} is not in the mission's fleet")
            for r in drone.demand:
                if 0 <= r.class_index < self.mission.m:
                    readings.append(Reading(drone.sysid, r.class_index, r.value, r.time_s))
        return readings

    def observe(self, snapshot: FleetSnapshot, *, done: Sequence[float] | None = None) -> NDArray[np.float64]:
        """Fuse the snapshot's new readings; return the smoothed levels (m,)."""
        return self.smoother.step(snapshot.time_s, self._readings(snapshot), done=done)

    def situation(
        self,
        snapshot: FleetSnapshot,
        *,
        done: Sequence[float] | None = None,
        committed: Sequence[int] | None = None,
        known: Sequence[int] | None = None,
    ) -> Situation:
        """The situation {a, b} now (see the module docstring); fuses the snapshot's readings first. ``known``
        (m,): the mission's open units per class, the open work of the classes never sensed."""
        m = self.mission.m
        readings = self._readings(snapshot)
        levels = self.smoother.step(snapshot.time_s, readings, done=done)
        in_flight = np.zeros(m, dtype=np.int64) if committed is None else np.asarray(committed, dtype=np.int64)
        if in_flight.shape != (m,) or np.any(in_flight < 0):
            raise InvalidProblemError(f"committed: expected {m} non-negative integers, got {list(in_flight)}")
        unsensed = np.zeros(m) if known is None else np.asarray(known, dtype=np.float64)
        if unsensed.shape != (m,):
            raise InvalidProblemError(f"known: expected {m} open-unit counts, got {list(unsensed)}")
        work = np.where(np.isnan(levels), unsensed, levels)
        supply = np.maximum(0, np.rint(work).astype(np.int64) - in_flight)
        by_sysid = {d.sysid: d for d in snapshot.drones}
        capacities, available, energies, reasons = fleet_capacity(
            self.mission, [by_sysid.get(drone.sysid) for drone in self.mission.drones], supply
        )
        return Situation(
            time_s=snapshot.time_s,
            supply=supply,
            demand=capacities,
            smoothed=levels,
            sigma=self.smoother.sigmas(),
            raw=raw_levels(readings, m),
            committed=in_flight,
            available_wh=available,
            unit_energy_wh=energies,
            reasons=reasons,
            sysids=self._sysids,
        )


def snapshot_of_homes(mission: Mission, time_s: float = 0.0, battery_pct: float = 100.0) -> FleetSnapshot:
    """Every drone at home with ``battery_pct`` and no readings — the situation before telemetry arrives,
    and a convenient start for tests and benchmarks."""
    return FleetSnapshot(
        time_s,
        tuple(DroneSnapshot(d.sysid, d.home.lat, d.home.lon, 0.0, battery_pct) for d in mission.drones),
    )
