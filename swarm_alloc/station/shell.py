"""The ground station's decision cycle, composed of the core and the link.

One cycle::

    snapshot (telemetry of every drone) → situation {a, b} → DTP with the current estimate Ĉ (normal mode)
    or the estimator's experiment (experiment mode) → per-drone missions → concurrent uploads → mission start
    → progress from MISSION_ITEM_REACHED (units done) → effect L(X) → the operator's rating
    → estimator update → persisted (rating + estimator state in one transaction) → next cycle

A cycle ends, and the next one is planned at once, when any of these fires (``CycleRecord.trigger`` of the
next cycle says which):

    period         the decision period of the mission file has passed since the cycle started
    vehicle_lost   a drone sent no HEARTBEAT for ``lost_after_s`` (station clock); its unfinished work is
                   re-planned in the same step (well within 5 s of the detection)
    battery        a drone's battery fell below ``[situation] low_battery_pct`` (it gets no more work)
    demand         a class's smoothed demand moved more than ``[situation] demand_threshold`` units since
                   the cycle was planned
    idle           every unit of the plan is done while open work remains
    work           nothing could be planned last time (no work, or no drone able), and now something can

Time: a :class:`~swarm_alloc.station.clock.TimeDriver` gives the station clock (s) and advances it — real
time for ``gcs``, a lockstep fleet's virtual time for replays (:mod:`swarm_alloc.station.clock`).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from link import LinkError
from swarm_alloc.station.clock import (
    MAV_CMD_ADVANCE,
    LockstepDriver,
    LockstepError,
    RealTimeDriver,
    StationError,
    TimeDriver,
)

__all__ = [
    "MAV_CMD_ADVANCE",
    "CycleRecord",
    "DroneTrack",
    "LockstepDriver",
    "LockstepError",
    "RealTimeDriver",
    "Station",
    "StationError",
    "StationSettings",
    "TimeDriver",
    "UploadOutcome",
]

#: MAV_CMD_NAV_RETURN_TO_LAUNCH
MAV_CMD_RTL = 20


@dataclass
class UploadOutcome:
    """One drone's mission upload and start: ``attempts`` whole uploads tried, ``resent`` packets the link
    re-sent inside them, ``skipped`` when the vehicle already had this very mission; ``error`` the last link
    error's text when it failed; ``seconds`` wall time."""

    sysid: int
    items: int
    ok: bool
    attempts: int
    seconds: float
    error: str | None = None
    resent: int = 0
    skipped: bool = False


@dataclass
class CycleRecord:
    """One decision cycle as ``report.json`` lists it (arrays as lists; times in station-clock seconds)."""

    cycle: int
    t_start: float
    trigger: str
    mode: str
    supply: list[int]
    demand: list[int]
    flows: list[list[int]]
    objective: float
    unserved: list[int]
    lost: list[int]
    t_end: float | None = None
    rating: str | None = None
    rating_id: int | None = None
    effect: float | None = None
    done: list[list[int]] = field(default_factory=list)
    units_planned: int = 0
    units_done: int = 0
    uploads: list[dict[str, Any]] = field(default_factory=list)
    retries: int = 0
    failed_uploads: int = 0
    coincidence: float | None = None
    regret: float | None = None
    plan_regret: float | None = None
    angle_deg: float | None = None
    demand_raw: list[float | None] = field(default_factory=list)
    demand_smoothed: list[float] = field(default_factory=list)
    replan_wall_s: float | None = None
    #: the field's situation {a, b} (unbalanced); ``supply``/``demand`` are the balanced one X serves
    field_supply: list[int] = field(default_factory=list)
    field_demand: list[int] = field(default_factory=list)

    def as_json(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items()}


def _mission_over(view: Any, count: int) -> bool:
    """Whether the vehicle has reached the last item of its ``count``-item mission (or reports none)."""
    seq = view.mission_seq
    last = view.last_item_reached
    return seq is None or seq >= count - 1 or (last is not None and last >= count - 1)


def mean_or_nan(values: Sequence[float]) -> float:
    return float(np.mean(values)) if values else math.nan


# ------------------------------------------------------------------------------------------------ the fleet view


@dataclass
class DroneTrack:
    """What the station keeps per drone between steps (column ``index`` of every matrix)."""

    sysid: int
    index: int
    lost: bool = False
    lost_at: float | None = None
    last_heartbeat_link: float | None = None
    last_heartbeat_t: float = 0.0
    low_battery: bool = False
    armed: bool = False
    battery_pct: float | None = None
    position: tuple[float, float, float] | None = None
    #: seq → work-unit uid of the mission now on the vehicle
    seq_units: dict[int, int] = field(default_factory=dict)
    #: how many entries of the link's ``items_reached`` have been taken (reset on upload)
    reached_taken: int = 0
    #: the seqs of the current mission the vehicle has arrived at
    arrived: set[int] = field(default_factory=set)
    #: per demand name: (time_boot_ms of the last reading taken, station time it was first seen)
    reading_stamp: dict[str, tuple[int, float]] = field(default_factory=dict)
    route: list[tuple[float, float]] = field(default_factory=list)


class _Link(Protocol):
    """The part of ``link.GroundLink`` the station uses."""

    async def command(self, sysid: int, command_id: int, *params: float) -> Any: ...

    async def upload_mission(self, sysid: int, items: Sequence[Any], mission_type: int = 0) -> Any: ...

    async def start_mission(self, sysid: int) -> Any: ...

    async def arm(self, sysid: int) -> Any: ...

    def telemetry(self, sysid: int) -> Any: ...


@dataclass
class StationSettings:
    """Knobs of the cycle that the mission file does not carry (defaults suit both replays and real fleets)."""

    #: station-clock seconds between two looks at the fleet (and lockstep step)
    step_s: float = 1.0
    #: a drone with no new HEARTBEAT for this long (station clock) is lost
    lost_after_s: float = 5.0
    #: a cycle lasts at least this long before a battery / demand / idle trigger may end it
    min_cycle_s: float = 10.0
    #: held-out situations for the coincidence / regret scores (0 = no scores)
    held_out: int = 100
    #: station-clock seconds of telemetry taken in before the first plan
    warmup_s: float = 5.0
    #: upload attempts per drone per cycle (the link retries packets itself; this retries whole uploads)
    upload_attempts: int = 2


class Station:
    """The decision cycle over one fleet. Build it with its parts, then ``await run()``.

    ``mission``: the validated mission file (rows = its classes, columns = its drones); ``link``: a
    ``link.GroundLink`` (or anything with its methods); ``driver``: the station clock; ``operator``: who rates;
    ``estimator``: a ``make_estimator`` estimator; ``store`` and ``session_id``: where everything is persisted;
    ``truth``: the simulated operator's true matrices (an ``OperatorTruth``) when known, for the scores;
    ``log``: one line per notable thing (the CLI prints it; library code does not print).
    """

    def __init__(
        self,
        mission: Any,
        *,
        link: _Link,
        driver: TimeDriver,
        operator: Any,
        estimator: Any,
        store: Any,
        session_id: int,
        seed: int,
        truth: Any | None = None,
        first_cycle: int = 0,
        duration_s: float | None = None,
        settings: StationSettings | None = None,
        log: Callable[[str], None] | None = None,
        on_step: Callable[[float], None] | None = None,
    ) -> None:
        from swarm_alloc.mission import work_units
        from swarm_alloc.planning.situation import SituationBuilder, snapshot_of_homes

        self.mission = mission
        self.link = link
        self.driver = driver
        self.operator = operator
        self.estimator = estimator
        self.store = store
        self.session_id = session_id
        self.seed = seed
        self.truth = truth
        self.settings = settings or StationSettings()
        self.duration_s = mission.timing.duration_s if duration_s is None else duration_s
        self.log = log or (lambda _line: None)
        self.on_step = on_step or (lambda _t: None)
        self.m, self.n = mission.m, mission.n
        self.sysids = [d.sysid for d in mission.drones]
        self.tracks = {d.sysid: DroneTrack(d.sysid, j) for j, d in enumerate(mission.drones)}
        self.units = {u.uid: u for u in work_units(mission, seed)}
        self.done_by: dict[int, int] = {}
        self.situations = SituationBuilder(mission)
        self._snapshot = snapshot_of_homes(mission)
        self.cycle_index = first_cycle
        self.records: list[CycleRecord] = []
        self.series: list[tuple[float, list[float | None], list[float]]] = []
        self.events: list[dict[str, Any]] = []
        self.rng = np.random.default_rng([seed, 6])
        self._held_out_cache: dict[bytes, Any] = {}
        self._current: CycleRecord | None = None
        self._pending: set[str] = set()
        self._last_situation: Any = None
        self.last_plan: Any = None
        self.last_missions: dict[int, Any] = {}
        self._plan_id = 0
        self._baseline: np.ndarray = np.zeros(self.m)
        self._done = np.zeros((self.m, self.n), dtype=np.int64)
        self._flows = np.zeros((self.m, self.n), dtype=np.int64)
        self._supply = np.zeros(self.m, dtype=np.int64)
        self._demand = np.zeros(self.n, dtype=np.int64)

    # -- the loop ----------------------------------------------------------------------------------------

    async def run(self) -> list[CycleRecord]:
        """Run cycles until the mission's duration (station clock) has passed; returns the cycle records."""
        start = self.driver.now()
        self._look()
        # take telemetry in for warmup_s before the first plan (counted from here: building the station may
        # have taken a while of a real fleet's time), longer while some class has never been read
        while self.driver.now() < min(self.duration_s, start + self.settings.warmup_s) - 1e-9 or (
            self._unread_classes() and self.driver.now() < min(self.duration_s, start + 4 * self.settings.warmup_s)
        ):
            await self.driver.advance(self.settings.step_s)
            self._look()
            self.on_step(self.driver.now())
        await self._start_cycle("start" if self.cycle_index == 0 else "resume")
        while self.driver.now() < self.duration_s - 1e-9:
            step = min(self.settings.step_s, self.duration_s - self.driver.now())
            await self.driver.advance(step)
            triggers = self._look()
            self.on_step(self.driver.now())
            trigger = self._trigger(triggers)
            if trigger is not None and self.driver.now() < self.duration_s - 1e-9:
                await self._finish_cycle()
                await self._start_cycle(trigger)
        await self._finish_cycle()
        return self.records

    async def replan(self, trigger: str) -> CycleRecord:
        """End the running cycle (the operator rates it) and plan a new one now; returns the new cycle's record
        (its uploads acknowledged and missions started). For callers that drive the station themselves."""
        self._look()
        await self._finish_cycle()
        await self._start_cycle(trigger)
        if self._current is None:  # pragma: no cover - _start_cycle always sets it
            raise StationError("no cycle was planned")
        return self._current

    # -- looking at the fleet ----------------------------------------------------------------------------

    def _telemetry(self, sysid: int) -> Any | None:
        try:
            return self.link.telemetry(sysid)
        except KeyError:
            return None

    def _look(self) -> set[str]:
        """Take in what the fleet reported since the last look; returns the triggers that fire at once."""
        from swarm_alloc.planning.situation import DemandReading, DroneSnapshot, FleetSnapshot, parse_demand_name

        now = self.driver.now()
        fired: set[str] = set()
        done_now = np.zeros(self.m)
        drones: list[DroneSnapshot] = []
        for sysid, track in self.tracks.items():
            view = self._telemetry(sysid)
            if view is not None and view.last_heartbeat != track.last_heartbeat_link:
                track.last_heartbeat_link = view.last_heartbeat
                track.last_heartbeat_t = now
                if track.lost:
                    track.lost = False
                    self._event(now, "vehicle_found", sysid, {})
            elif not track.lost and now - track.last_heartbeat_t > self.settings.lost_after_s:
                self._mark_lost(track, now)
                fired.add("vehicle_lost")
            if view is None:
                drones.append(DroneSnapshot(sysid, math.nan, math.nan, math.nan, math.nan, lost=track.lost))
                continue
            track.armed = view.armed
            if view.lat_deg is not None and view.lon_deg is not None:
                track.position = (view.lat_deg, view.lon_deg, view.rel_alt_m or 0.0)
                point = (round(view.lat_deg, 7), round(view.lon_deg, 7))
                if not track.route or track.route[-1] != point:
                    track.route.append(point)
            if view.battery_remaining_pct is not None:
                track.battery_pct = view.battery_remaining_pct
                low = view.battery_remaining_pct < self.mission.situation.low_battery_pct
                if low and not track.low_battery:
                    self._event(now, "battery_low", sysid, {"pct": view.battery_remaining_pct})
                    fired.add("battery")
                track.low_battery = low
            reached = view.items_reached
            if len(reached) < track.reached_taken:  # the link cleared it on a new upload
                track.reached_taken = 0
            track.arrived.update(reached[track.reached_taken:])
            track.reached_taken = len(reached)
            # MISSION_ITEM_REACHED comes on arrival; a unit is done once its hold is over, i.e. once the
            # vehicle has gone on to a later item
            passed = max([view.mission_seq or 0, *track.arrived]) if track.arrived else -1
            for seq in sorted(track.arrived):
                uid = track.seq_units.get(seq)
                if uid is None or uid in self.done_by or not (seq < passed):
                    continue
                self.done_by[uid] = sysid
                unit_class = self.units[uid].class_index
                self._done[unit_class, track.index] += 1
                done_now[unit_class] += 1
            readings = []
            if not track.lost:
                for name, value in view.named_values.items():
                    k = parse_demand_name(name)
                    if k is None or not 0 <= k < self.m or not math.isfinite(value.value):
                        continue
                    stamp = track.reading_stamp.get(name)
                    if stamp is None or stamp[0] != value.time_boot_ms:
                        stamp = (value.time_boot_ms, now)  # first seen now: its time on the station clock
                        track.reading_stamp[name] = stamp
                        readings.append(DemandReading(k, float(value.value), now))
            lat, lon, alt = track.position if track.position is not None else (math.nan, math.nan, math.nan)
            battery = track.battery_pct if track.battery_pct is not None else math.nan
            drones.append(DroneSnapshot(sysid, lat, lon, alt, battery, lost=track.lost, demand=tuple(readings)))
        self._snapshot = FleetSnapshot(now, tuple(drones))
        smoothed = self.situations.observe(self._snapshot, done=done_now.tolist())
        raw = [
            mean_or_nan([r.value for d in drones for r in d.demand if r.class_index == i]) for i in range(self.m)
        ]
        self.series.append((now, [None if math.isnan(v) else v for v in raw], [float(v) for v in smoothed]))
        return fired

    def _mark_lost(self, track: DroneTrack, now: float) -> None:
        track.lost = True
        track.lost_at = now
        self._event(now, "vehicle_lost", track.sysid, {"silent_s": round(now - track.last_heartbeat_t, 3)})
        self.log(f"t={now:7.1f} s  drone {track.sysid} lost (no heartbeat for {now - track.last_heartbeat_t:.1f} s)")

    def _event(self, t: float, kind: str, sysid: int | None, detail: dict[str, Any]) -> None:
        self.events.append({"t": t, "kind": kind, "sysid": sysid, "detail": detail})
        self.store.record_event(self.session_id, t, kind, sysid, detail)

    def _open_units(self, now: float) -> list[Any]:
        return [u for u in self.units.values() if u.appear_s <= now + 1e-9 and u.uid not in self.done_by]

    def _trigger(self, fired: set[str]) -> str | None:
        current = self._current
        if current is None:
            return "start"
        now = self.driver.now()
        age = now - current.t_start
        self._pending |= fired
        if "vehicle_lost" in self._pending:
            return self._take("vehicle_lost")
        if age >= self.mission.timing.decision_period_s - 1e-9:
            return self._take("period")
        if age < self.settings.min_cycle_s - 1e-9:
            return None
        if "battery" in self._pending:
            return self._take("battery")
        smoothed = np.asarray(self.series[-1][2]) if self.series else self._baseline
        if np.max(np.abs(smoothed - self._baseline), initial=0.0) > self.mission.situation.demand_threshold:
            return self._take("demand")
        planned = int(self._flows.sum())
        if planned and self._done.sum() and self._all_assigned_done() and self._open_units(now):
            return self._take("idle")
        if not planned:  # nothing was flyable when planned: plan again as soon as there is
            situation = self.situations.situation(self._snapshot)
            if situation.demand.sum() and situation.supply.sum():
                return self._take("work")
        return None

    def _unread_classes(self) -> bool:
        """Whether some class has no smoothed level yet (never read by any drone)."""
        return bool(np.isnan(self.situations.smoother.levels()).any())

    def _take(self, trigger: str) -> str:
        self._pending.clear()
        return trigger

    def _all_assigned_done(self) -> bool:
        return all(uid in self.done_by for t in self.tracks.values() for uid in t.seq_units.values())

    # -- one cycle ---------------------------------------------------------------------------------------

    async def _start_cycle(self, trigger: str) -> None:
        wall = time.perf_counter()
        now = self.driver.now()
        supply, demand = self._situation(now)
        mode = self.mission.learning.mode
        estimate = np.asarray(self.estimator.matrix(), dtype=float)
        flows, shown_supply, shown_demand = self._plan(estimate, supply, demand, mode)
        objective = float((estimate * flows).sum())
        unserved = (supply - flows.sum(axis=1)).astype(np.int64)
        field_supply, field_demand = supply, demand
        supply, demand = shown_supply, shown_demand
        lost = [t.sysid for t in self.tracks.values() if t.lost]
        record = CycleRecord(
            cycle=self.cycle_index, t_start=now, trigger=trigger, mode=mode, supply=supply.tolist(),
            demand=demand.tolist(), flows=flows.tolist(), objective=objective, unserved=unserved.tolist(),
            lost=lost, units_planned=int(flows.sum()), field_supply=field_supply.tolist(),
            field_demand=field_demand.tolist(),
        )
        self._plan_id = self.store.record_plan(
            self.session_id, cycle=self.cycle_index, t=now, trigger=trigger, mode=mode, supply=supply,
            demand=demand, flows=flows, objective=objective, estimate=estimate, sysids=self.sysids,
        )
        outcomes = await self._fly(flows, now)
        self.store.record_uploads(
            self._plan_id, [(o.sysid, o.items, o.ok, o.attempts, o.seconds, o.error) for o in outcomes]
        )
        record.uploads = [
            {"sysid": o.sysid, "items": o.items, "ok": o.ok, "attempts": o.attempts, "resent": o.resent,
             "skipped": o.skipped, "error": o.error}
            for o in outcomes
        ]
        record.retries = sum(o.attempts - 1 + o.resent for o in outcomes)
        for o in outcomes:
            if not o.ok:
                self._event(now, "upload_failed", o.sysid, {"error": o.error, "attempts": o.attempts})
        record.failed_uploads = sum(not o.ok for o in outcomes)
        record.replan_wall_s = time.perf_counter() - wall
        self._current = record
        self._supply, self._demand, self._flows = supply, demand, flows
        self._done = np.zeros((self.m, self.n), dtype=np.int64)
        self._baseline = np.asarray(self.series[-1][2]) if self.series else np.zeros(self.m)
        self.log(
            f"t={now:7.1f} s  cycle {self.cycle_index:3d} ({trigger}): a={supply.tolist()} b={demand.tolist()}"
            f" → {int(flows.sum())} units planned, {sum(o.ok for o in outcomes)}/{len(outcomes)} uploads ok"
        )

    def _plan(
        self, estimate: np.ndarray, supply: np.ndarray, demand: np.ndarray, mode: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X, a', b'): the plan and the balanced situation it is shown and rated on.

        The field's {a, b} is rarely balanced. The DTP under Ĉ (its dummy row/column worth 0) decides how much
        of each class is served and by whom; what ratings can teach is the *direction* of Ĉ (DESIGN §2), which
        decides the latter only. So the situation shown to the operator and fed to the estimator is the
        balanced one the plan serves: a' = X·1 (units of each class planned), b' = Xᵀ·1 (units per drone).
        Normal mode: X = DTP(Ĉ; a, b). Experiment mode: the estimator chooses among balanced sub-situations
        of {a, b} (:meth:`_candidates`) the one, and the plan for it, whose rating it expects to teach most.
        """
        from swarm_alloc.tp import solve_transport

        zero = np.zeros((self.m, self.n), dtype=np.int64)
        if supply.sum() == 0 or demand.sum() == 0:
            return zero, np.zeros(self.m, dtype=np.int64), np.zeros(self.n, dtype=np.int64)
        flows = np.asarray(solve_transport(estimate, supply, demand).flows, dtype=np.int64)
        served_a, served_b = flows.sum(axis=1), flows.sum(axis=0)
        if mode == "experiment" and served_a.sum() > 0:
            candidates = self._candidates(supply, demand, served_a, served_b)
            index, plan = self.estimator.choose(candidates)
            chosen = np.asarray(plan, dtype=np.int64)
            shown_a, shown_b = candidates[index]
            if (
                chosen.shape == (self.m, self.n)
                and (chosen.sum(axis=1) == shown_a).all()
                and (chosen.sum(axis=0) == shown_b).all()
            ):
                return chosen, shown_a, shown_b
        return flows, served_a, served_b

    def _candidates(
        self, supply: np.ndarray, demand: np.ndarray, served_a: np.ndarray, served_b: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Experiment mode: balanced situations the fleet could fly now — the one the DTP serves, and variants
        that serve the same number of units T spread differently over the classes (a' ≤ a drawn without
        replacement from the open units) and over the drones (b' ≤ b likewise), or fewer units."""
        count = max(1, int(self.mission.learning.candidates))
        total = int(served_a.sum())
        found = [(served_a.copy(), served_b.copy())]
        for k in range(count - 1):
            units = total if k % 3 else max(1, total - int(self.rng.integers(0, max(1, total // 3) + 1)))
            a = self.rng.multivariate_hypergeometric(supply.astype(np.int64), units).astype(np.int64)
            b = self.rng.multivariate_hypergeometric(demand.astype(np.int64), units).astype(np.int64)
            found.append((a, b))
        return found

    async def _finish_cycle(self) -> None:
        """Show the cycle's plan and effect to the operator, learn from the answer, persist both."""
        record = self._current
        if record is None:
            return
        self._current = None
        now = self.driver.now()
        record.t_end = now
        record.done = self._done.tolist()
        record.units_done = int(self._done.sum())
        estimate = np.asarray(self.estimator.matrix(), dtype=float)
        record.effect = float((estimate * self._flows).sum())
        if self.truth is not None:
            self._score(record, estimate)
        from swarm_alloc.station.operators import PlanReview

        review = PlanReview(
            cycle=record.cycle, t=now, trigger=record.trigger, mode=record.mode,
            class_names=tuple(c.name for c in self.mission.classes), sysids=tuple(self.sysids),
            supply=self._supply, demand=self._demand, flows=self._flows, effect=record.effect,
            estimate=estimate, done=self._done.copy(), unserved=np.asarray(record.unserved),
            lost=tuple(record.lost), open_units=np.asarray(record.field_supply, dtype=np.int64),
        )
        if record.units_planned == 0:
            answer: str | None = "skip"  # nothing was planned: there is nothing to rate
        else:
            answer = await self.operator.rate(review)
        stored = "lost" if answer is None else answer
        if answer in ("good", "bad"):
            self.estimator.observe(self._supply, self._demand, self._flows, answer == "good")
        record.rating = stored
        record.rating_id = self.store.record_rating(
            self.session_id, self._plan_id, t=now, answer=stored, supply=self._supply, demand=self._demand,
            flows=self._flows, effect=record.effect, operator=self.operator.name,
            estimator=self.estimator.name, estimator_state=self.estimator.state(),
        )
        self.log(f"t={now:7.1f} s  rating {record.rating_id} acknowledged: cycle {record.cycle} {stored}")
        self.records.append(record)
        self.cycle_index += 1

    def _held_out(self, true: np.ndarray) -> Any | None:
        """The held-out situations with C*'s optimal plans (cached per true matrix), or None if unscored."""
        if self.settings.held_out <= 0 or 9 * self.m < self.n:
            return None
        key = true.tobytes()
        cached = self._held_out_cache.get(key)
        if cached is None:
            from swarm_alloc.learning.scores import HeldOut, held_out_situations

            cases = held_out_situations(self.m, self.n, self.seed, self.settings.held_out)
            cached = HeldOut(true, cases)
            self._held_out_cache[key] = cached
        return cached

    def _score(self, record: CycleRecord, estimate: np.ndarray) -> None:
        """Coincidence and regret on held-out situations, the angle, and this plan's own regret, against the
        operator's true matrix in force at this cycle."""
        from swarm_alloc.tp import solve_transport
        from swarm_alloc.tp.optimality import angle_between

        if self.truth is None:
            return
        true = np.asarray(self.truth.at_cycle(record.cycle), dtype=np.float64)
        held_out = self._held_out(true)
        if held_out is not None:
            scores = held_out.scores(estimate)
            record.coincidence = float(scores.coincidence)
            record.regret = float(scores.regret)
        if self.m > 1 and self.n > 1:
            record.angle_deg = float(angle_between(estimate, true))
        if record.units_planned:
            best = solve_transport(true, self._supply, self._demand).objective
            got = float((true * self._flows).sum())
            record.plan_regret = float((best - got) / abs(best)) if best else 0.0

    # -- flying the plan ---------------------------------------------------------------------------------

    async def _fly(self, flows: np.ndarray, now: float) -> list[UploadOutcome]:
        """Turn the plan into per-drone missions, upload them concurrently, start them; send drones that got
        no work and are airborne home."""
        missions = self._build_missions(flows, now)
        jobs = []
        for sysid, (items, seq_units) in missions.items():
            track = self.tracks[sysid]
            if track.lost:
                continue
            jobs.append(self._upload(track, items, seq_units))
        outcomes = list(await asyncio.gather(*jobs))
        idle = [t for t in self.tracks.values() if not t.lost and t.sysid not in missions and t.seq_units]
        await asyncio.gather(*(self._send_home(t) for t in idle))
        return outcomes

    async def _upload(self, track: DroneTrack, items: list[Any], seq_units: dict[int, int]) -> UploadOutcome:
        """Upload one drone's mission (the link skips it when the vehicle has this very mission already), arm
        it if needed and start it — unless it is flying that same mission right now."""
        started = time.perf_counter()
        error: str | None = None
        resent = 0
        for attempt in range(1, self.settings.upload_attempts + 1):
            try:
                result = await self.link.upload_mission(track.sysid, items)
                resent += int(getattr(result, "resent", 0))
                skipped = bool(getattr(result, "skipped", False))
                view = self._telemetry(track.sysid)
                track.seq_units = dict(seq_units)
                if not skipped:
                    track.reached_taken = 0
                    track.arrived = set()
                flying_it = skipped and view is not None and view.armed and not _mission_over(view, len(items))
                if not flying_it and not self._paused():
                    if view is not None and not view.armed:
                        await self.link.arm(track.sysid)
                    await self.link.start_mission(track.sysid)
                return UploadOutcome(track.sysid, len(items), True, attempt, time.perf_counter() - started,
                                     None, resent, skipped=skipped)
            except LinkError as failure:
                error = str(failure)
        return UploadOutcome(track.sysid, len(items), False, self.settings.upload_attempts,
                             time.perf_counter() - started, error, resent)

    def _paused(self) -> bool:
        """Whether the station's clock is paused (the web console holds the fleet): then a cycle that is being
        planned uploads its missions but starts none and sends no drone home — the resume starts them."""
        return bool(getattr(self.driver, "paused", False))

    async def _send_home(self, track: DroneTrack) -> None:
        """A drone with no work this cycle: return to launch (best effort; its old work is re-planned)."""
        track.seq_units = {}
        track.arrived = set()
        if self._paused():
            return
        try:
            await self.link.command(track.sysid, MAV_CMD_RTL)
        except LinkError as failure:
            self._event(self.driver.now(), "rtl_failed", track.sysid, {"error": str(failure)})

    def _situation(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        """{a, b} now, from the latest snapshot (its readings were fused by the last look)."""
        situation = self.situations.situation(self._snapshot)
        self._last_situation = situation
        return situation.supply.astype(np.int64), situation.demand.astype(np.int64)

    def _build_missions(self, flows: np.ndarray, now: float) -> dict[int, tuple[list[Any], dict[int, int]]]:
        """Per-drone mission items (link form) and seq → unit uid for the plan, from the open units."""
        from dataclasses import asdict

        from link import MissionItem
        from swarm_alloc.mission import GeoPoint
        from swarm_alloc.planning.routes import AIRBORNE_ALT_M, plan_missions

        positions, airborne = [], []
        for drone in self.mission.drones:
            track = self.tracks[drone.sysid]
            if track.position is None:
                positions.append(drone.home)
                airborne.append(False)
            else:
                lat, lon, alt = track.position
                positions.append(GeoPoint(lat, lon, drone.home.alt))
                airborne.append(track.armed and alt > AIRBORNE_ALT_M)
        available = getattr(self._last_situation, "available_wh", None)
        energy = None if available is None else [float(w) if math.isfinite(w) else 0.0 for w in available]
        plan = plan_missions(
            self.mission, flows, self._open_units(now), positions=positions, airborne=airborne, available_wh=energy
        )
        self.last_plan = plan
        result: dict[int, tuple[list[Any], dict[int, int]]] = {}
        for drone_mission in plan.missions:
            self.last_missions[drone_mission.sysid] = drone_mission
            items = [MissionItem(**asdict(item)) for item in drone_mission.items]
            result[drone_mission.sysid] = (items, dict(drone_mission.seq_units))
        return result
