"""Plan → per-drone waypoint missions, validated (their files: :mod:`swarm_alloc.mission.export`).

From a TP plan X (rows task classes, columns drones: x_ij units of class i for drone j) and the open work units
the station knows of:

1. **Pick units** (:func:`assign_units`): per class, all (drone, unit) pairs with x_ij > 0 sorted by distance
   from the drone's position, taken greedily — each drone gets its x_ij nearest free units, the nearest pairs
   first. Units the plan asks for but that do not exist are reported as ``shortfall``; units of a class the
   drone cannot serve (a balanced TP may force some) are not flown and are reported as ``incapable``.
2. **Order them** (:func:`order_route`): a path from the drone's position through its units to its home (the
   mission ends with return to launch): nearest neighbour, then 2-opt until no reversal shortens it.
3. **Check energy**: with the energy the drone may spend (``available_wh``, from the situation), units are
   dropped — each time the one whose removal saves the most — until the route fits; dropped units are reported.
4. **Items** (:func:`mission_items`), in MISSION_ITEM_INT form (lat/lon × 1e7 ints):

   ====  ===========================  ==========================================================
   seq   command                      what
   ====  ===========================  ==========================================================
   0     NAV_WAYPOINT, frame GLOBAL   home (ArduPilot only: its seq 0 is home, overwritten by it)
   ·     NAV_TAKEOFF                  climb to the first unit's altitude (omitted when airborne)
   ·     NAV_WAYPOINT                 one per unit: param1 = hold s, param2 = acceptance radius m,
                                      frame GLOBAL_RELATIVE_ALT_INT, z = the class's altitude
   last  NAV_RETURN_TO_LAUNCH         frame MISSION
   ====  ===========================  ==========================================================

   The first item has ``current`` = 1; yaw (param4) is NaN (keep heading), as QGroundControl writes it.

Duration of a route: the legs at ``speed_mps``, the climb (unless airborne) and the final descent at
``climb_mps``, and the holds; its energy: ``wh_per_m`` · (legs + climb + descent) + ``wh_per_hover_s`` ·
duration (hover power is drawn all the time airborne, as ``sitl_mock`` flies it).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.mission import Drone, GeoPoint, Mission, MissionItem, WorkUnit
from swarm_alloc.mission.geodesy import EARTH_RADIUS_M
from swarm_alloc.mission.model import (
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
)

#: the frames and commands this module writes (and :func:`validate_items` accepts)
FRAMES = frozenset(
    {
        MAV_FRAME_GLOBAL,
        MAV_FRAME_MISSION,
        MAV_FRAME_GLOBAL_RELATIVE_ALT,
        MAV_FRAME_GLOBAL_INT,
        MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
COMMANDS = frozenset({MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF})
#: a drone this high above home (m) is airborne: its mission gets no takeoff
AIRBORNE_ALT_M = 1.0

Floats = NDArray[np.float64]


@dataclass(frozen=True)
class DroneMission:
    """The mission of one drone: its items, the units in flying order, which item seq visits which unit
    (``seq_units``: seq → unit uid), and the route's length (m), energy (Wh) and duration (s)."""

    sysid: int
    flavor: str
    home: GeoPoint
    start: GeoPoint
    items: tuple[MissionItem, ...]
    units: tuple[WorkUnit, ...]
    seq_units: Mapping[int, int]
    length_m: float
    energy_wh: float
    duration_s: float
    dropped: tuple[WorkUnit, ...] = ()


@dataclass(frozen=True)
class MissionPlan:
    """Every drone's mission (drones given no units have none), and what could not be flown:
    ``shortfall`` (m,) units the plan asked for that no open unit could fill, ``dropped`` units left out for
    energy, ``incapable`` (m,) units the plan gave to drones that cannot serve their class (not flown)."""

    missions: tuple[DroneMission, ...]
    shortfall: tuple[int, ...]
    dropped: tuple[WorkUnit, ...] = field(default=())
    incapable: tuple[int, ...] = field(default=())

    def by_sysid(self) -> dict[int, DroneMission]:
        return {m.sysid: m for m in self.missions}


# --------------------------------------------------------------------------------------------- routing


def distances_m(lat1: ArrayLike, lon1: ArrayLike, lat2: ArrayLike, lon2: ArrayLike) -> Floats:
    """Great-circle distances in m between points given in degrees, elementwise with broadcasting: the haversine
    of :func:`~swarm_alloc.mission.geodesy.haversine_m` in its order of operations, so the same numbers bit for
    bit (the squares by libm's ``pow``, as Python's ``**`` takes them, not by x·x)."""
    phi1, phi2 = np.radians(np.asarray(lat1, dtype=np.float64)), np.radians(np.asarray(lat2, dtype=np.float64))
    dphi = phi2 - phi1
    dlmb = np.radians(np.asarray(lon2, dtype=np.float64) - np.asarray(lon1, dtype=np.float64))
    dphi, dlmb, phi1, phi2 = np.broadcast_arrays(dphi, dlmb, phi1, phi2)
    two = np.full(dphi.shape, 2.0)  # an array exponent: numpy's power then calls pow for every element
    h = np.power(np.sin(dphi / 2), two) + np.cos(phi1) * np.cos(phi2) * np.power(np.sin(dlmb / 2), two)
    out: Floats = 2 * EARTH_RADIUS_M * np.arcsin(np.minimum(1.0, np.sqrt(h)))
    return out


def _coordinates(points: Sequence[GeoPoint]) -> tuple[Floats, Floats]:
    return (np.array([p.lat for p in points], dtype=np.float64), np.array([p.lon for p in points], dtype=np.float64))


def assign_units(
    flows: np.ndarray,
    open_units: Sequence[WorkUnit],
    positions: Sequence[GeoPoint],
    *,
    taken: Collection[int] = (),
) -> tuple[list[list[WorkUnit]], list[int]]:
    """Concrete units for each drone: per class i, drone j gets ``flows[i, j]`` of the open units of class i,
    the nearest (drone, unit) pairs first (ties: the lower drone index, unit uid, then unit order). Returns
    (units per drone, shortfall per class)."""
    m, n = flows.shape
    if len(positions) != n:
        raise InvalidProblemError(f"positions: expected {n} (one per drone), got {len(positions)}")
    chosen: list[list[WorkUnit]] = [[] for _ in range(n)]
    shortfall = [0] * m
    excluded = set(taken)
    drone_lat, drone_lon = _coordinates(positions)
    by_class: list[list[WorkUnit]] = [[] for _ in range(m)]
    for u in open_units:
        if 0 <= u.class_index < m and u.uid not in excluded:
            by_class[u.class_index].append(u)
    for i in range(m):
        drones = np.flatnonzero(flows[i] > 0)
        if not drones.size:
            continue
        quota = [int(flows[i, j]) for j in drones.tolist()]  # per drone of ``drones``
        free = by_class[i]
        wanted = sum(quota)
        if free:
            unit_lat, unit_lon = _coordinates([u.position for u in free])
            # (drone, unit) distances, then the pairs in the order of (distance, drone, uid, unit index)
            dist = distances_m(drone_lat[drones, None], drone_lon[drones, None], unit_lat[None, :], unit_lon[None, :])
            uids = np.array([u.uid for u in free], dtype=np.int64)
            rows, cols = np.indices(dist.shape)
            order = np.lexsort((cols.ravel(), uids[cols.ravel()], rows.ravel(), dist.ravel()))
            # one flag per uid (a uid listed twice is one unit), the pairs as plain ints: the greedy loop is lean
            first: dict[int, int] = {}
            same = [first.setdefault(u.uid, k) for k, u in enumerate(free)]
            used = [False] * len(free)
            owners = drones.tolist()
            for row, k in zip((order // len(free)).tolist(), (order % len(free)).tolist(), strict=True):
                if quota[row] and not used[same[k]]:
                    used[same[k]] = True
                    chosen[owners[row]].append(free[k])
                    quota[row] -= 1
                    wanted -= 1
                    if wanted == 0:
                        break
        shortfall[i] = sum(quota)
    return chosen, shortfall


def order_route(start: GeoPoint, units: Sequence[WorkUnit], end: GeoPoint) -> list[WorkUnit]:
    """The order to visit ``units`` on a path from ``start`` to ``end``: nearest neighbour, then 2-opt."""
    if len(units) <= 1:
        return list(units)
    points = [start, *(u.position for u in units), end]
    lat, lon = _coordinates(points)
    dist = distances_m(lat[:, None], lon[:, None], lat[None, :], lon[None, :]).tolist()
    return [units[k - 1] for k in _tour(dist)[1:-1]]


def _tour(dist: list[list[float]]) -> list[int]:
    """:func:`order_route`'s path over the distances (m) ``dist[p][q]`` between its points — the start (0), the
    units (1 … count − 2) and the end (count − 1): the points in visiting order, start and end included."""
    count = len(dist)
    # nearest neighbour from the start (node 0); the end is node count − 1
    order = [0]
    left = set(range(1, count - 1))
    while left:
        here = order[-1]
        nearest = min(left, key=lambda k: (dist[here][k], k))
        order.append(nearest)
        left.remove(nearest)
    order.append(count - 1)
    # 2-opt: reverse order[a..b] while that shortens the path (the endpoints stay)
    improved = True
    while improved:
        improved = False
        for a in range(1, count - 2):
            for b in range(a + 1, count - 1):
                before = dist[order[a - 1]][order[a]] + dist[order[b]][order[b + 1]]
                after = dist[order[a - 1]][order[b]] + dist[order[a]][order[b + 1]]
                if after < before - 1e-9:
                    order[a : b + 1] = reversed(order[a : b + 1])
                    improved = True
    return order


def _route_distances(
    starts: Sequence[GeoPoint], chosen: Sequence[Sequence[WorkUnit]], ends: Sequence[GeoPoint]
) -> dict[int, list[list[float]]]:
    """Per drone j with units: the distances (m) between its route's points — ``starts[j]``, its ``chosen[j]``
    units, ``ends[j]`` — as :func:`order_route` takes them, every drone's in one :func:`distances_m` call."""
    drones = [j for j, units in enumerate(chosen) if units]
    points = [p for j in drones for p in (starts[j], *(u.position for u in chosen[j]), ends[j])]
    if not points:
        return {}
    lat, lon = _coordinates(points)
    sizes = [len(chosen[j]) + 2 for j in drones]
    offsets = np.cumsum([0, *sizes[:-1]])
    # every (p, q) pair of one route's points, route after route, row after row
    first = np.concatenate([o + np.repeat(np.arange(c), c) for o, c in zip(offsets, sizes, strict=True)])
    second = np.concatenate([o + np.tile(np.arange(c), c) for o, c in zip(offsets, sizes, strict=True)])
    flat = distances_m(lat[first], lon[first], lat[second], lon[second]).tolist()
    out: dict[int, list[list[float]]] = {}
    at = 0
    for j, c in zip(drones, sizes, strict=True):
        out[j] = [flat[at + r * c : at + (r + 1) * c] for r in range(c)]
        at += c * c
    return out


def route_cost(
    drone: Drone, start: GeoPoint, units: Sequence[WorkUnit], *, airborne: bool, start_alt_m: float | None = None
) -> tuple[float, float, float]:
    """(length m, energy Wh, duration s) of flying ``units`` in order from ``start`` back to the drone's home
    and landing; an ``airborne`` drone starts at ``start_alt_m`` above home (default: already at the first
    unit's altitude) instead of climbing from the ground."""
    points = [start, *(u.position for u in units), drone.home]
    length = sum(points[k].distance_to(points[k + 1]) for k in range(len(points) - 1))
    return _cost(drone, units, length, airborne=airborne, start_alt_m=start_alt_m)


def _cost(
    drone: Drone, units: Sequence[WorkUnit], length: float, *, airborne: bool, start_alt_m: float | None = None
) -> tuple[float, float, float]:
    """:func:`route_cost` of a route whose horizontal ``length`` (m) is known."""
    if not units:
        return length, 0.0, 0.0
    climb = 0.0 if airborne else units[0].altitude_m
    level = units[0].altitude_m if start_alt_m is None else start_alt_m
    vertical = climb + units[-1].altitude_m + (abs(units[0].altitude_m - level) if airborne else 0.0)
    vertical += sum(abs(a.altitude_m - b.altitude_m) for a, b in itertools.pairwise(units))
    hold = sum(u.hold_s for u in units)
    duration = length / drone.speed_mps + vertical / drone.climb_mps + hold
    energy = drone.wh_per_m * (length + vertical) + drone.wh_per_hover_s * duration
    return length, energy, duration


def fit_energy(
    drone: Drone, start: GeoPoint, units: list[WorkUnit], available_wh: float, *, airborne: bool
) -> tuple[list[WorkUnit], list[WorkUnit]]:
    """Drop units — each time the one whose removal saves the most energy — until the route fits in
    ``available_wh``. Returns (kept in order, dropped)."""
    cost = route_cost(drone, start, units, airborne=airborne)
    kept, dropped, _ = _fitted(drone, start, units, available_wh, cost, airborne=airborne)
    return kept, dropped


def _fitted(
    drone: Drone,
    start: GeoPoint,
    units: list[WorkUnit],
    available_wh: float,
    cost: tuple[float, float, float],
    *,
    airborne: bool,
) -> tuple[list[WorkUnit], list[WorkUnit], tuple[float, float, float]]:
    """:func:`fit_energy` of a route of known :func:`route_cost` ``cost``, and the kept route's cost."""
    kept = list(units)
    dropped: list[WorkUnit] = []
    while kept and cost[1] > available_wh:
        best = min(
            range(len(kept)),
            key=lambda k: (route_cost(drone, start, kept[:k] + kept[k + 1 :], airborne=airborne)[1], k),
        )
        dropped.append(kept.pop(best))
        kept = order_route(start, kept, drone.home)
        cost = route_cost(drone, start, kept, airborne=airborne)
    return kept, dropped, cost


# --------------------------------------------------------------------------------------------- items


def _item(seq: int, frame: int, command: int, point: GeoPoint | None, z: float, **params: float) -> MissionItem:
    return MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        current=1 if seq == 0 else 0,
        autocontinue=1,
        param1=params.get("param1", 0.0),
        param2=params.get("param2", 0.0),
        param3=params.get("param3", 0.0),
        param4=params.get("param4", 0.0),
        x=0 if point is None else round(point.lat * 1e7),
        y=0 if point is None else round(point.lon * 1e7),
        z=z,
    )


def mission_items(
    drone: Drone, start: GeoPoint, units: Sequence[WorkUnit], *, airborne: bool = False
) -> tuple[tuple[MissionItem, ...], dict[int, int]]:
    """The items of a drone's mission over ``units`` in order (see the module docstring), and seq → unit uid."""
    items: list[MissionItem] = []
    if drone.flavor == "ardupilot":
        items.append(_item(0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, drone.home, drone.home.alt))
    if not airborne and units:
        items.append(
            _item(
                len(items),
                MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                MAV_CMD_NAV_TAKEOFF,
                start,
                units[0].altitude_m,
                param4=math.nan,
            )
        )
    seq_units: dict[int, int] = {}
    for unit in units:
        seq = len(items)
        items.append(
            _item(
                seq,
                MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                MAV_CMD_NAV_WAYPOINT,
                unit.position,
                unit.altitude_m,
                param1=unit.hold_s,
                param2=unit.acceptance_m,
                param4=math.nan,
            )
        )
        seq_units[seq] = unit.uid
    items.append(_item(len(items), MAV_FRAME_MISSION, MAV_CMD_NAV_RETURN_TO_LAUNCH, None, 0.0))
    return tuple(items), seq_units


def validate_items(items: Sequence[MissionItem]) -> None:
    """Raise InvalidProblemError unless ``items`` are a well-formed mission of this module's kind: seq 0, 1, …
    in order; exactly one ``current``; known frames and commands; latitudes/longitudes in range for positions;
    finite or NaN floats with non-negative hold and acceptance; it ends with return to launch."""
    if not items:
        raise InvalidProblemError("items: expected at least one mission item")
    currents = 0
    for index, item in enumerate(items):
        where = f"items[{index}]"
        if item.seq != index:
            raise InvalidProblemError(f"{where}.seq: expected {index} (contiguous from 0), got {item.seq}")
        if item.frame not in FRAMES:
            raise InvalidProblemError(f"{where}.frame: expected one of {sorted(FRAMES)}, got {item.frame}")
        if item.command not in COMMANDS:
            raise InvalidProblemError(f"{where}.command: expected one of {sorted(COMMANDS)}, got {item.command}")
        if item.current not in (0, 1) or item.autocontinue not in (0, 1):
            raise InvalidProblemError(f"{where}: expected current and autocontinue in {{0, 1}}")
        if item.command != MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if not -900_000_000 <= item.x <= 900_000_000 or not -1_800_000_000 <= item.y <= 1_800_000_000:
                got = f"{item.x}, {item.y}"
                raise InvalidProblemError(f"{where}: expected latitude/longitude × 1e7 in range, got {got}")
            if item.x == 0 and item.y == 0:
                raise InvalidProblemError(f"{where}: expected a position, got 0°, 0°")
        for name in ("param1", "param2", "param3", "param4", "z"):
            if math.isinf(getattr(item, name)):
                raise InvalidProblemError(f"{where}.{name}: expected a finite number or NaN")
        if item.command == MAV_CMD_NAV_WAYPOINT and (item.param1 < 0 or item.param2 < 0):
            raise InvalidProblemError(f"{where}: expected hold (param1) and acceptance (param2) >= 0")
        currents += item.current
    if currents != 1:
        raise InvalidProblemError(f"items: expected exactly one item with current=1, got {currents}")
    if items[-1].command != MAV_CMD_NAV_RETURN_TO_LAUNCH:
        raise InvalidProblemError("items: expected the last item to return to launch")


# --------------------------------------------------------------------------------------------- the plan


def plan_missions(
    mission: Mission,
    flows: np.ndarray,
    open_units: Sequence[WorkUnit],
    *,
    positions: Sequence[GeoPoint] | None = None,
    airborne: Sequence[bool] | None = None,
    available_wh: Sequence[float] | None = None,
    taken: Collection[int] = (),
) -> MissionPlan:
    """Per-drone missions for the plan ``flows`` (m, n) over the ``open_units`` (those in ``taken`` — e.g. in
    flight on busy drones — are skipped). ``positions`` (n,) where each drone is (default: home),
    ``airborne`` (n,) whether it flies already (no takeoff), ``available_wh`` (n,) the energy each may
    spend (default: no energy check)."""
    plan = np.asarray(flows)
    if plan.shape != (mission.m, mission.n):
        raise InvalidProblemError(f"flows: expected shape ({mission.m}, {mission.n}), got {plan.shape}")
    if not np.issubdtype(plan.dtype, np.integer) and not np.all(plan == np.rint(plan)):
        raise InvalidProblemError("flows: expected whole units")
    if np.any(plan < 0):
        raise InvalidProblemError("flows: expected non-negative units")
    where = list(positions) if positions is not None else [d.home for d in mission.drones]
    flying = list(airborne) if airborne is not None else [False] * mission.n
    for name, values in (("airborne", flying), ("available_wh", available_wh)):
        if values is not None and len(values) != mission.n:
            raise InvalidProblemError(f"{name}: expected {mission.n} values (one per drone), got {len(values)}")
    capable = np.array([[i in d.capabilities for d in mission.drones] for i in range(mission.m)], dtype=bool)
    flyable = np.where(capable, plan, 0).astype(np.int64)
    incapable = tuple(int(v) for v in np.where(capable, 0, plan).sum(axis=1))
    chosen, shortfall = assign_units(flyable, open_units, where, taken=taken)
    missions: list[DroneMission] = []
    all_dropped: list[WorkUnit] = []
    distances = _route_distances(where, chosen, [d.home for d in mission.drones])
    for j, drone in enumerate(mission.drones):
        if not chosen[j]:
            continue
        start = where[j]
        # order_route and route_cost on the distances of every route at once (the same numbers bit for bit)
        dist = distances[j]
        order = _tour(dist) if len(chosen[j]) > 1 else list(range(len(dist)))
        route = [chosen[j][k - 1] for k in order[1:-1]]
        length = sum(dist[order[k]][order[k + 1]] for k in range(len(order) - 1))
        cost = _cost(drone, route, length, airborne=flying[j])
        dropped: list[WorkUnit] = []
        if available_wh is not None:
            route, dropped, cost = _fitted(drone, start, route, float(available_wh[j]), cost, airborne=flying[j])
        all_dropped += dropped
        if not route:
            continue
        items, seq_units = mission_items(drone, start, route, airborne=flying[j])
        validate_items(items)
        length, energy, duration = cost
        missions.append(
            DroneMission(
                sysid=drone.sysid,
                flavor=drone.flavor,
                home=drone.home,
                start=start,
                items=items,
                units=tuple(route),
                seq_units=seq_units,
                length_m=length,
                energy_wh=energy,
                duration_s=duration,
                dropped=tuple(dropped),
            )
        )
    return MissionPlan(tuple(missions), tuple(shortfall), tuple(all_dropped), incapable)
