"""The ground station: an async shell around the decision core.

Every step (``StationSettings.step_s`` of station clock)::

    look        the link's telemetry → per-drone state, units done, demand readings fused by the smoother
                (:mod:`swarm_alloc.station.tracking`)
    trigger     the core's one rule (:class:`~swarm_alloc.planning.decision.TriggerRule`) says whether a new
                cycle starts: vehicle_lost, period, battery, demand, idle, work
    new cycle   the running cycle ends: its review is put to the operator; the situation {a, b} is built
                (:mod:`swarm_alloc.planning.situation`); the core decides the plan; per-drone missions are
                uploaded concurrently and started (:mod:`swarm_alloc.station.flight`); plan and uploads stored

Answers.  A simulated operator answers at once, so its answer is learned before the next plan (replays stay
deterministic). A person (``cli``, ``web``) answers when they do: questions are asked one at a time in cycle
order while the station keeps stepping — telemetry, triggers, lost drones, batteries — and a late answer is
learned for the cycle it was asked about. A rating is acknowledged only once it is committed to the store with
the estimator's state.

Time: a :class:`~swarm_alloc.station.clock.TimeDriver` gives the station clock (s) and advances it — real time
for ``gcs``, a lockstep fleet's virtual time for replays. :meth:`Station.snapshot` is what the console reads.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from swarm_alloc.errors import StationError
from swarm_alloc.learning.estimators import ESTIMATORS, Estimator
from swarm_alloc.learning.scores import HeldOut, held_out_situations
from swarm_alloc.learning.value_model import prior_matrix
from swarm_alloc.mission import Mission, WorkUnit, work_units
from swarm_alloc.planning.blockers import why_nothing
from swarm_alloc.planning.decision import (
    Answer,
    Decision,
    DecisionCore,
    FleetState,
    PlanReview,
    Question,
    TriggerRule,
    TriggerSettings,
)
from swarm_alloc.planning.routes import DroneMission, MissionPlan
from swarm_alloc.planning.situation import Situation, SituationBuilder, snapshot_of_homes
from swarm_alloc.planning.whole_decision import ExtendedLearner
from swarm_alloc.station.clock import TimeDriver
from swarm_alloc.station.flight import FleetLink, Flight, UploadOutcome, build_missions
from swarm_alloc.station.operators import Operator
from swarm_alloc.station.preset_keeper import PresetKeeper
from swarm_alloc.station.questions import QuestionBudget, QuestionPicker, QuestionRecord, default_kinds
from swarm_alloc.station.store import Store
from swarm_alloc.station.stored_models import ModelRecord
from swarm_alloc.station.tracking import DroneTrack, FleetTracker
from swarm_alloc.tp.optimality import angle_between

__all__ = ["CycleRecord", "Station", "StationSettings", "StationSnapshot"]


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
    #: the field's situation {a, b}; ``supply``/``demand`` are the one X is rated and learned on (the field's
    #: when the station learns the whole decision, else the balanced one X serves)
    field_supply: list[int] = field(default_factory=list)
    field_demand: list[int] = field(default_factory=list)
    #: the flown plan is an experiment (within the experiment budget); its expected regret under the posterior
    experiment: bool = False
    expected_regret: float | None = None
    #: the plan the operator rejected and replaced with their own (``flows``), if they did
    corrected_from: list[list[int]] | None = None
    #: questions about plans not flown, asked in this cycle
    questions: list[QuestionRecord] = field(default_factory=list)

    def as_json(self) -> dict[str, Any]:
        out = dict(self.__dict__)
        out["questions"] = [q.as_json() for q in self.questions]
        return out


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
    #: station-clock seconds the warm-up waits at most for vehicles whose autopilot is not ready yet
    ready_patience_s: float = 120.0


class Truth(Protocol):
    """The simulated operator's true matrices: ``at_cycle(k)`` (m, n) is the one in force at cycle k."""

    def at_cycle(self, cycle: int) -> Any: ...


@dataclass
class _Cycle:
    """A cycle the station planned: the core's decision, its report record, its plan's row in the store and the
    units (m, n) done while it flew."""

    decision: Decision
    record: CycleRecord
    plan_id: int
    done: np.ndarray


@dataclass(frozen=True)
class StationSnapshot:
    """What the console reads, published by :meth:`Station.snapshot` (live objects: read, never change).

    ``t`` station clock (s); ``cycle`` the running cycle's number (the next one's between cycles); ``current``
    the running cycle's record and ``current_done`` (m, n) its units done so far; ``series``: (t, raw (m,),
    smoothed (m,)) per look; ``last_missions``: each drone's latest mission; ``pending``: cycles whose answer
    is awaited.
    """

    t: float
    cycle: int
    current: CycleRecord | None
    current_done: np.ndarray | None
    records: Sequence[CycleRecord]
    events: Sequence[dict[str, Any]]
    tracks: dict[int, DroneTrack]
    units: dict[int, WorkUnit]
    done_by: dict[int, int]
    series: Sequence[tuple[float, list[float | None], list[float]]]
    last_missions: dict[int, DroneMission]
    pending: tuple[int, ...]


class Station:
    """The decision cycle over one fleet. Build it with its parts, then ``await run()``.

    ``mission``: the validated mission file (rows = its classes, columns = its drones); ``link``: a
    ``link.GroundLink`` (or anything with its methods); ``driver``: the station clock; ``operator``: who rates;
    ``estimator``: a ``make_estimator`` estimator; ``store`` and ``session_id``: where everything is persisted;
    ``truth``: the simulated operator's true matrices when known, for the scores; ``log``: one line per notable
    thing (the CLI prints it; library code does not print); ``on_step``: called with the station time per step.
    """

    def __init__(
        self,
        mission: Mission,
        *,
        link: FleetLink,
        driver: TimeDriver,
        operator: Operator,
        estimator: Estimator,
        store: Store,
        session_id: int,
        seed: int,
        truth: Truth | None = None,
        first_cycle: int = 0,
        duration_s: float | None = None,
        settings: StationSettings | None = None,
        log: Callable[[str], None] | None = None,
        on_step: Callable[[float], None] | None = None,
        kept_models: Sequence[ModelRecord] | None = None,
    ) -> None:
        self.mission = mission
        self.link = link
        self.driver = driver
        self.operator = operator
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
        learning = mission.learning
        kinds = default_kinds(estimator.name, learning.mode) if learning.questions is None else learning.questions
        self.core = DecisionCore(
            estimator,
            mode=learning.mode,
            candidates=max(1, int(learning.candidates)),
            rng=np.random.default_rng([seed, 6]),
            first_cycle=first_cycle,
            whole_decision=(estimator.m, estimator.n) == (self.m + 1, self.n + 1),
            experiment_budget=learning.experiment_budget,
            conservative=True,
            prior=prior_matrix(mission),
            rating_questions="rating" in kinds and learning.questions_per_hour > 0,
        )
        self.picker = QuestionPicker(self.core, kinds, QuestionBudget(learning.questions_per_hour, driver.now()))
        self.presets = (
            None
            if estimator.name not in ESTIMATORS
            else PresetKeeper(
                store,
                session_id,
                operator=operator.name,
                mission=mission.name,
                core=self.core,
                options=dict(learning.options),
                seed=seed,
                log=self.log,
                event=lambda t, kind, detail: self._event(t, kind, None, detail),
                kept=kept_models,
            )
        )
        self.rule = TriggerRule(
            TriggerSettings(
                decision_period_s=mission.timing.decision_period_s,
                min_cycle_s=self.settings.min_cycle_s,
                demand_threshold=mission.situation.demand_threshold,
            )
        )
        self.units = {u.uid: u for u in work_units(mission, seed)}
        self.events: list[dict[str, Any]] = []
        self.fleet = FleetTracker(
            mission, self.units, lost_after_s=self.settings.lost_after_s, event=self._event, log=self.log
        )
        self.tracks = self.fleet.tracks
        self.flight = Flight(
            link,
            attempts=self.settings.upload_attempts,
            paused=self._paused,
            event=self._event,
            now=driver.now,
            log=self.log,
        )
        self.situations = SituationBuilder(mission)
        self._snapshot = snapshot_of_homes(mission)
        self._available_wh: Any = None
        self.records: list[CycleRecord] = []
        self.series: list[tuple[float, list[float | None], list[float]]] = []
        self._held_out_cache: dict[bytes, HeldOut] = {}
        self._current: _Cycle | None = None
        self.last_plan: MissionPlan | None = None
        self.last_missions: dict[int, DroneMission] = {}
        self._questions: asyncio.Queue[tuple[_Cycle, PlanReview | Question]] = asyncio.Queue()
        self._asking: asyncio.Task[None] | None = None
        self._pending: list[int] = []
        #: held while a cycle ends and the next is planned, and while a correction flies: one upload at a time
        self._cycle_lock = asyncio.Lock()
        self._blocked: str | None = None
        #: what the cycle being made leaves for after its missions are started (:meth:`_new_cycle`): the commits
        #: of the answers (first, in order), then the new cycle's question
        self._commits: list[Callable[[], None]] = []
        self._after: list[Callable[[], Awaitable[None]]] = []
        self._deferring = False

    @property
    def estimator(self) -> ExtendedLearner:
        """The estimator that learns now (a preset switch replaces it)."""
        return self.core.estimator

    @property
    def done_by(self) -> dict[int, int]:
        """Work-unit uid → the sysid of the drone that did it."""
        return self.fleet.done_by

    # -- the loop ----------------------------------------------------------------------------------------

    async def run(self) -> list[CycleRecord]:
        """Run cycles until the mission's duration (station clock) has passed, then wait for the answers still
        pending; returns the cycle records."""
        try:
            await self._warm_up()
            await self._new_cycle("start" if self.core.next_cycle == 0 else "resume")
            span = self._next_span()
            while span > 0:
                await self.driver.advance(span)  # (completes the step started ahead)
                heard = self.driver.now()
                span = self._next_span()
                started = span > 0 and await self.driver.ahead(span)  # a lockstep fleet makes it meanwhile
                trigger = self._step(heard)
                await self.flight.step_starts()
                if trigger is not None and heard < self.duration_s - 1e-9:
                    async with self._cycle_lock:
                        await self._new_cycle(trigger)
                if not started:
                    span = self._next_span()
            await self._new_cycle(None)
            await self._answers_in()
            if self.presets is not None:
                self.presets.save(self.driver.now(), final=True)
        finally:
            if self._asking is not None and not self._asking.done():
                self._asking.cancel()
            await self.flight.stop()
        return self.records

    async def correct(self, cycle: int, corrected: Any) -> CycleRecord:
        """The operator rejects the plan of the running ``cycle`` and gives their own (m, n): learned as a
        correction (:meth:`~swarm_alloc.planning.decision.DecisionCore.learn_correction`) and flown — every drone's
        mission is uploaded again and started. Raises ``InvalidProblemError`` for a plan that does not fit the
        cycle's situation and ``StationError`` when ``cycle`` is not the running one."""
        async with self._cycle_lock:  # not while a trigger ends this cycle and uploads the next
            return await self._correct_running(cycle, corrected)

    async def _correct_running(self, cycle: int, corrected: Any) -> CycleRecord:
        current = self._current
        if current is None or current.record.cycle != cycle:
            running = None if current is None else current.record.cycle
            raise StationError(
                f"cycle {cycle} is not the running cycle ({running}): only a plan that is flying can be corrected"
            )
        now = self.driver.now()
        shown = current.decision.flows
        decision = self._learn_correction(current.decision, corrected, now)
        record = current.record
        record.corrected_from = shown.tolist()
        record.flows = decision.flows.tolist()
        record.objective = decision.objective
        record.unserved = decision.unserved.tolist()
        record.units_planned = decision.units
        current.decision = decision
        self._event(
            now, "correction", None, {"cycle": cycle, "shown": shown.tolist(), "corrected": decision.flows.tolist()}
        )
        await self._fly(decision, record, current.plan_id, now)
        self.rule.planned(now, self._levels(), decision.units)
        self.log(f"t={now:7.1f} s  cycle {cycle}: the operator's own plan flies ({decision.units} units)")
        return record

    async def replan(self, trigger: str, *, settle: bool = True) -> CycleRecord:
        """End the running cycle (its review is put to the operator) and plan a new one now; returns the new
        cycle's record (its uploads acknowledged and missions started). For callers that drive the station
        themselves. With ``settle=False`` it returns as soon as the new missions are started, and what the cycle
        leaves for after them (the last rating's commit, the new cycle's question) waits for :meth:`settle`,
        which must come before anything else drives the station."""
        self.look()
        async with self._cycle_lock:
            await self._new_cycle(trigger, settle=settle)
        if self._current is None:  # pragma: no cover - _start_cycle always sets it
            raise StationError("no cycle was planned")
        return self._current.record

    async def settle(self) -> None:
        """Do, in order, what the last cycle left for after its missions were started (:meth:`_new_cycle`)."""
        self._commit_answers()
        while self._after:
            await self._after.pop(0)()

    def _commit_answers(self) -> None:
        while self._commits:
            self._commits.pop(0)()

    async def _new_cycle(self, trigger: str | None, *, settle: bool = True) -> None:
        """End the running cycle and, with a ``trigger``, plan the next one. A simulated operator's answers come at
        once; what they leave besides the learning — the rating's commit with the estimator's state, the new
        cycle's question, asked, answered, learned and stored — waits until the new missions are started and is
        then done (:meth:`settle`; later with ``settle=False``) in the order it came: the estimator sees the same
        calls in the same order, and a drone's new mission no longer waits for the last rating's commit."""
        self._deferring = True
        try:
            await self._finish_cycle()
            if trigger is not None:
                await self._start_cycle(trigger)
        except BaseException:
            self._deferring = False
            self._after.clear()  # a cycle that failed asks nothing
            self._commit_answers()  # but the answers it learned are still committed
            raise
        self._deferring = False
        if settle:
            await self.settle()

    def _after_cycle(self, work: Callable[[], None]) -> None:
        """``work`` once the cycle being made has started its missions (:meth:`_new_cycle`); outside one (a
        person's answer, which its own task brings whenever it comes) at once."""
        if not self._deferring or self.operator.interactive:
            work()
            return
        self._commits.append(work)

    def snapshot(self) -> StationSnapshot:
        """What the console shows now (see :class:`StationSnapshot`)."""
        current = self._current
        return StationSnapshot(
            t=float(self.driver.now()),
            cycle=self.core.next_cycle if current is None else current.record.cycle,
            current=None if current is None else current.record,
            current_done=None if current is None else current.done,
            records=self.records,
            events=self.events,
            tracks=self.tracks,
            units=self.units,
            done_by=self.fleet.done_by,
            series=self.series,
            last_missions=self.last_missions,
            pending=tuple(self._pending),
        )

    async def _warm_up(self) -> None:
        """Take telemetry in for ``warmup_s`` before the first plan (counted from now: building the station may
        have taken a while of a real fleet's time), longer while some class that has no known open site has never
        been read, or some heard vehicle's autopilot is not ready (``ready_patience_s`` at most)."""
        start = self.driver.now()
        self.look()
        end = min(self.duration_s, start + self.settings.warmup_s)
        patience = min(self.duration_s, start + 4 * self.settings.warmup_s)
        ready_by = min(self.duration_s, start + self.settings.ready_patience_s)
        while (
            self.driver.now() < end - 1e-9
            or (self._unread_classes() and self.driver.now() < patience)
            or (self._unready() and self.driver.now() < ready_by)
        ):
            await self.driver.advance(self.settings.step_s)
            self.look()
            self.on_step(self.driver.now())

    def _step(self, heard: float) -> str | None:
        """One look at what the fleet reported up to ``heard`` (station clock, s) and the trigger rule's verdict."""
        if self._asking is not None and self._asking.done() and not self._asking.cancelled():
            self._asking.result()  # an operator that failed ends the run with its error
        fired = self.look(heard)
        self.on_step(self.driver.now())
        current = self._current
        done = np.zeros((self.m, self.n), np.int64) if current is None else current.done
        state = FleetState(
            t=self.driver.now(),
            events=fired,
            levels=self._levels(),
            done_since=done.sum(axis=1),
            plan_done=self.fleet.plan_done,
            open_work=lambda: bool(self.fleet.open_units(self.driver.now())),
            flyable=self._flyable,
        )
        return self.rule.check(state)

    # -- looking at the fleet ----------------------------------------------------------------------------

    def look(self, heard: float | None = None) -> frozenset[str]:
        """Take in what the fleet reported since the last look, up to ``heard`` (s; default: now — later when the
        fleet is making the next step already); returns the trigger events that fired."""
        now = self.driver.now() if heard is None else heard
        look = self.fleet.look(self.flight.telemetry, now)
        if self._current is not None:
            self._current.done += look.done
        self._snapshot = look.snapshot
        smoothed = self.situations.observe(look.snapshot, done=look.done.sum(axis=1).astype(float).tolist())
        raw = []
        for i in range(self.m):
            values = [r.value for d in look.snapshot.drones for r in d.demand if r.class_index == i]
            raw.append(float(np.mean(values)) if values else math.nan)
        self.series.append((now, [None if math.isnan(v) else v for v in raw], [float(v) for v in smoothed]))
        return look.fired

    def _levels(self) -> np.ndarray:
        """The smoothed open work per class (m,) at the last look (zeros before any)."""
        return np.asarray(self.series[-1][2]) if self.series else np.zeros(self.m)

    def _flyable(self) -> bool:
        situation = self._situation()
        return bool(situation.demand.sum() and situation.supply.sum())

    def _situation(self) -> Situation:
        """The situation {a, b} now: sensed demand where classes were sensed, the known open units elsewhere."""
        known = np.zeros(self.m, dtype=np.int64)
        for unit in self.fleet.open_units(self.driver.now()):
            known[unit.class_index] += 1
        return self.situations.situation(self._snapshot, known=known.tolist())

    def _next_span(self) -> float:
        """The station's next step (s): ``step_s``, less at the end of the mission, 0 once it is over."""
        left = self.duration_s - self.driver.now()
        return min(self.settings.step_s, left) if left > 1e-9 else 0.0

    def _unread_classes(self) -> bool:
        """Whether some class has no smoothed level yet (never read by any drone) and no known open unit."""
        unread = np.isnan(self.situations.smoother.levels())
        if not unread.any():
            return False
        known = {u.class_index for u in self.fleet.open_units(self.driver.now())}
        return any(bool(unread[i]) and i not in known for i in range(self.m))

    def _unready(self) -> bool:
        """Whether some vehicle that is heard and not lost says it is not ready to fly."""
        return any(t.not_ready and not t.lost for t in self.tracks.values())

    def _explain(self, situation: Situation, units: int, now: float) -> None:
        """When nothing can be planned, say why (per class and per drone) in the log and as a station event, once
        per change of the reasons."""
        sensed = [bool(v) for v in ~np.isnan(self.situations.smoother.levels())]
        blockers = None if units else why_nothing(self.mission, situation, sensed)
        line = None if blockers is None else blockers.line()
        if line == self._blocked:
            return
        self._blocked = line
        if blockers is not None and line is not None:
            self.log(f"t={now:7.1f} s  {line}")
            self._event(
                now,
                "nothing_planned",
                None,
                {"classes": blockers.classes, "drones": {str(k): v for k, v in blockers.drones.items()}},
            )

    def _event(self, t: float, kind: str, sysid: int | None, detail: dict[str, Any]) -> None:
        self.events.append({"t": t, "kind": kind, "sysid": sysid, "detail": detail})
        self.store.record_event(self.session_id, t, kind, sysid, detail)

    def _paused(self) -> bool:
        """Whether the station's clock is paused (the web console holds the fleet)."""
        return bool(getattr(self.driver, "paused", False))

    # -- one cycle ---------------------------------------------------------------------------------------

    async def _start_cycle(self, trigger: str) -> None:
        wall = time.perf_counter()
        now = self.driver.now()
        situation = self._situation()
        self._available_wh = situation.available_wh
        decision = self.core.decide(
            situation.supply.astype(np.int64), situation.demand.astype(np.int64), t=now, trigger=trigger
        )
        shown = decision.flows
        decision = await self._corrected(decision, now)
        record = CycleRecord(
            cycle=decision.cycle,
            t_start=now,
            trigger=trigger,
            mode=decision.mode,
            supply=decision.supply.tolist(),
            demand=decision.demand.tolist(),
            flows=decision.flows.tolist(),
            objective=decision.objective,
            unserved=decision.unserved.tolist(),
            lost=[t.sysid for t in self.tracks.values() if t.lost],
            units_planned=decision.units,
            field_supply=decision.field_supply.tolist(),
            field_demand=decision.field_demand.tolist(),
            experiment=decision.choice is not None,
            expected_regret=decision.expected_regret,
            corrected_from=None if np.array_equal(decision.flows, shown) else shown.tolist(),
        )
        plan_id = self.store.record_plan(
            self.session_id,
            cycle=decision.cycle,
            t=now,
            trigger=trigger,
            mode=decision.mode,
            supply=decision.supply,
            demand=decision.demand,
            flows=decision.flows,
            objective=decision.objective,
            estimate=decision.estimate,
            sysids=self.sysids,
        )
        outcomes = await self._fly(decision, record, plan_id, now)
        record.replan_wall_s = time.perf_counter() - wall
        cycle = _Cycle(decision, record, plan_id, np.zeros((self.m, self.n), dtype=np.int64))
        self._current = cycle
        self.rule.planned(now, self._levels(), decision.units)

        async def ask() -> None:
            # the question about plans not flown, once the missions fly
            question = self.picker.pick(decision, now)
            if question is not None:
                await self._put(cycle, question)
            self._explain(situation, decision.units, now)
            self.log(
                f"t={now:7.1f} s  cycle {decision.cycle:3d} ({trigger}): a={record.supply} b={record.demand}"
                f" → {decision.units} units planned, {sum(o.ok for o in outcomes)}/{len(outcomes)} uploads ok"
            )
            if question is not None and not self.operator.interactive:
                self.core.refresh()  # its answer is learned: the estimate that plans is chosen now, not at a trigger

        if self._deferring:
            self._after.append(ask)
        else:
            await ask()

    async def _fly(self, decision: Decision, record: CycleRecord, plan_id: int, now: float) -> list[UploadOutcome]:
        """Turn the decision's plan into each drone's mission, upload them all and start them; uploads recorded."""
        plan = build_missions(self.mission, decision.flows, self.tracks, self.fleet.open_units(now), self._available_wh)
        self.last_plan = plan
        self.last_missions.update({m.sysid: m for m in plan.missions})
        outcomes = await self.flight.fly(plan, self.tracks)
        self._record_uploads(record, plan_id, outcomes, now)
        return outcomes

    def _record_uploads(self, record: CycleRecord, plan_id: int, outcomes: list[UploadOutcome], now: float) -> None:
        self.store.record_uploads(plan_id, [(o.sysid, o.items, o.ok, o.attempts, o.seconds, o.error) for o in outcomes])
        record.uploads = [
            {
                "sysid": o.sysid,
                "items": o.items,
                "ok": o.ok,
                "attempts": o.attempts,
                "resent": o.resent,
                "skipped": o.skipped,
                "error": o.error,
            }
            for o in outcomes
        ]
        record.retries = sum(o.attempts - 1 + o.resent for o in outcomes)
        for o in outcomes:
            if not o.ok:
                self._event(now, "upload_failed", o.sysid, {"error": o.error, "attempts": o.attempts})
        record.failed_uploads = sum(not o.ok for o in outcomes)

    async def _finish_cycle(self) -> None:
        """End the running cycle: score it, and put its review to the operator (answered now by a simulated
        operator, later by a person)."""
        cycle = self._current
        if cycle is None:
            return
        self._current = None
        now = self.driver.now()
        record = cycle.record
        record.t_end = now
        record.done = cycle.done.tolist()
        record.units_done = int(cycle.done.sum())
        review = self.core.review(
            cycle.decision,
            t=now,
            done=cycle.done,
            class_names=[c.name for c in self.mission.classes],
            sysids=self.sysids,
            lost=record.lost,
        )
        record.effect = review.effect
        if self.truth is not None:
            self._score(record, cycle.decision.estimate, cycle.decision)
        self.records.append(record)
        if record.units_planned == 0:
            self._answered(cycle, review, "skip")  # nothing was planned: there is nothing to rate
        elif record.corrected_from is not None:
            self._answered(cycle, review, "skip")  # the operator flew their own plan: learned as a correction
        else:
            await self._put(cycle, review)

    async def _put(self, cycle: _Cycle, item: PlanReview | Question) -> None:
        """Ask about a flown plan (its review) or a plan not flown (a question): a simulated operator answers now,
        a person in turn while the station goes on."""
        if not self.operator.interactive:
            await self._answer(cycle, item)
            return
        if isinstance(item, PlanReview):
            self._pending.append(cycle.record.cycle)
        self._questions.put_nowait((cycle, item))
        if self._asking is None:
            self._asking = asyncio.create_task(self._ask(), name="station questions")

    async def _answer(self, cycle: _Cycle, item: PlanReview | Question) -> None:
        if isinstance(item, PlanReview):
            self._answered(cycle, item, await self.operator.rate(item))
        else:
            record = QuestionRecord.of(item)
            cycle.record.questions.append(record)
            if self.truth is not None:
                self._score_question(record, item)
            self._question_answered(cycle, item, record, await self.operator.ask(item))

    async def _ask(self) -> None:
        """Put the questions to a person one at a time, in order, while the station goes on."""
        while True:
            cycle, item = await self._questions.get()
            try:
                await self._answer(cycle, item)
            finally:
                self._questions.task_done()

    async def _corrected(self, decision: Decision, now: float) -> Decision:
        """With ``[learning] corrections``, a simulated operator sees the new plan first and, where it would rate
        it bad, gives its own plan, which flies instead (a person corrects from the console)."""
        if not self.mission.learning.corrections or self.operator.interactive or not decision.units:
            return decision
        review = self.core.review(
            decision,
            t=now,
            done=np.zeros((self.m, self.n), np.int64),
            class_names=[c.name for c in self.mission.classes],
            sysids=self.sysids,
        )
        corrected = await self.operator.correct(review)
        if corrected is None:
            return decision
        self.log(f"t={now:7.1f} s  cycle {decision.cycle}: the operator corrected the plan")
        return self._learn_correction(decision, corrected, now)

    def _learn_correction(self, decision: Decision, corrected: Any, now: float) -> Decision:
        flown = self.core.learn_correction(decision, np.asarray(corrected, dtype=np.int64))
        if self.presets is not None and not np.array_equal(flown.flows, decision.flows):
            self.presets.correction(
                decision.supply, decision.demand, decision.flows, flown.flows, decision.estimate, now
            )
        return flown

    def _question_answered(self, cycle: _Cycle, question: Question, record: QuestionRecord, answer: str) -> None:
        """Learn the answer to a question about plans not flown; stored as an event with the estimator's state."""
        now = self.driver.now()
        estimate = self.core.estimate()
        if self.core.learn_question(question, answer) and self.presets is not None:
            if question.kind == "rating":
                self.presets.rating(
                    question.supply, question.demand, question.plans[0], answer == "good", estimate, now
                )
            else:
                first, second = question.plans if answer == "first" else question.plans[::-1]
                self.presets.comparison(question.supply, question.demand, first, second, estimate, now)
        record.answer, record.t_answered = answer, now
        detail = {"cycle": cycle.record.cycle, **record.as_json()}
        self.events.append({"t": now, "kind": "question", "sysid": None, "detail": detail})
        self.store.record_event(
            self.session_id,
            now,
            "question",
            None,
            detail,
            estimator=self.estimator.name,
            estimator_state=self.estimator.state(),
        )
        self.log(f"t={now:7.1f} s  question ({question.kind}, not flown) in cycle {cycle.record.cycle}: {answer}")

    async def _answers_in(self) -> None:
        """Wait for the answers still pending (the mission is over, nothing else to do)."""
        if self._asking is None:
            return
        waiting = asyncio.ensure_future(self._questions.join())
        await asyncio.wait({waiting, self._asking}, return_when=asyncio.FIRST_COMPLETED)
        if self._asking.done():
            waiting.cancel()
            self._asking.result()

    def _answered(self, cycle: _Cycle, review: PlanReview, answer: Answer) -> None:
        """Learn the answer about ``cycle`` and commit it with the estimator's state; then it is acknowledged."""
        now = self.driver.now()
        decision, record = cycle.decision, cycle.record
        if self.core.learn(decision, answer) and self.presets is not None:
            self.presets.rating(
                decision.supply, decision.demand, decision.flows, answer == "good", decision.estimate, now
            )
        record.rating = answer
        estimator, state = self.estimator.name, self.estimator.state()

        def commit() -> None:
            record.rating_id = self.store.record_rating(
                self.session_id,
                cycle.plan_id,
                t=now,
                answer=answer,
                supply=decision.supply,
                demand=decision.demand,
                flows=decision.flows,
                effect=review.effect,
                operator=self.operator.name,
                estimator=estimator,
                estimator_state=state,
            )
            if record.cycle in self._pending:
                self._pending.remove(record.cycle)
            self.log(f"t={now:7.1f} s  rating {record.rating_id} acknowledged: cycle {record.cycle} {answer}")

        self._after_cycle(commit)

    # -- scores against the simulated operator's truth ---------------------------------------------------

    def _held_out(self, true: np.ndarray) -> HeldOut | None:
        """The held-out situations with C*'s optimal plans (cached per true matrix), or None if unscored."""
        if self.settings.held_out <= 0 or 9 * self.m < self.n or min(self.m, self.n) < 2:
            return None
        key = true.tobytes()
        cached = self._held_out_cache.get(key)
        if cached is None:
            cases = held_out_situations(self.m, self.n, self.seed, self.settings.held_out)
            cached = HeldOut(true, cases)
            self._held_out_cache[key] = cached
        return cached

    def _score(self, record: CycleRecord, estimate: np.ndarray, decision: Decision) -> None:
        """Coincidence and regret on held-out situations and the angle of the estimate the plan was made with,
        and the flown plan's own regret on the field's situation, against the operator's true matrix in force at
        this cycle."""
        assert self.truth is not None
        true = np.asarray(self.truth.at_cycle(record.cycle), dtype=np.float64)
        held_out = self._held_out(true)
        if held_out is not None:
            scores = held_out.scores(estimate)
            record.coincidence = float(scores.coincidence)
            record.regret = float(scores.regret)
        if self.m > 1 and self.n > 1:
            record.angle_deg = float(angle_between(estimate, true))
        if record.units_planned:
            record.plan_regret = self._plan_regret(true, decision.field_supply, decision.field_demand, decision.flows)

    def _plan_regret(self, true: np.ndarray, supply: np.ndarray, demand: np.ndarray, plan: np.ndarray) -> float:
        """(L*(X*) − L*(X)) / |L*(X*)| of plan X on {a, b} under the truth (X* its best plan there)."""
        best = float((true * self.core.best_plan(true, supply, demand)).sum())
        got = float((true * np.asarray(plan)).sum())
        return float((best - got) / abs(best)) if best else 0.0

    def _score_question(self, record: QuestionRecord, question: Question) -> None:
        """The regret of each plan of a question under the truth in force at its cycle."""
        assert self.truth is not None
        true = np.asarray(self.truth.at_cycle(question.cycle), dtype=np.float64)
        record.plan_regrets = [self._plan_regret(true, question.supply, question.demand, x) for x in question.plans]
