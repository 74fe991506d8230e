"""The decision core: situation in, plan and review out, answer in, estimate out — and when to decide again.

Pure and typed: no asyncio, no sockets, no sqlite. The ground station's async shell
(:mod:`swarm_alloc.station.shell`) and the learning benchmark's rounds (:mod:`swarm_alloc.planning.adaptive_loop`)
both drive this one :class:`DecisionCore`, so a learning figure is a figure of the code that flies.

One cycle::

    decide(a, b)          {a, b} (m,), (n,) → a Decision: the plan X (m, n) and the balanced situation it serves
    review(decision)      → the PlanReview the operator is shown (X, its effect L(X) = Σ ĉ_ij x_ij under Ĉ now)
    learn(decision, q)    the operator's Answer → the estimator (good / bad); skip and lost teach nothing

``decide``.  The field's {a, b} is rarely balanced. The DTP under Ĉ (a dummy row/column worth 0) decides how much
of each class is served and by whom; what ratings can teach is the *direction* of Ĉ (DESIGN §2), which decides the
latter only. So the situation shown and learned is the balanced one the plan serves: a' = X·1, b' = Xᵀ·1.
Normal mode: X = DTP(Ĉ; a, b). Experiment mode: the estimator's ``choose`` picks, among ``[{a', b'}, *variants]``,
the situation and plan whose rating it expects to teach most; the variants default to balanced sub-situations
of {a, b} (:func:`sub_situations`), and a benchmark passes its own.

When to decide again (:class:`TriggerRule`, the one rule the station uses; first that holds wins)::

    vehicle_lost   a drone was lost since the last check (at once, whatever the cycle's age)
    period         the mission's decision period has passed since the cycle was planned
    — none of the rest before the cycle is min_cycle_s old —
    battery        a drone's battery fell below the mission's low-battery level
    demand         |ℓ_i + done_i − ℓ_i(plan)| > demand_threshold for some class i: the smoothed open work ℓ moved
                   beyond what the fleet's own completions done_i since the plan explain
    idle           every unit of the plan is done while open work remains
    work           nothing could be planned last time, and now something can

Events seen while a cycle is younger than min_cycle_s stay pending until it is old enough.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.arrays import Floats, Ints, SupplyDemand

#: balanced experiment situations offered beside the one the DTP serves, from (a', b') it serves
Variants = Callable[[Ints, Ints], Sequence[SupplyDemand]]

#: what an operator may answer about a plan; only good and bad reach the estimator
Answer = Literal["good", "bad", "skip", "lost"]
ANSWERS: tuple[Answer, ...] = ("good", "bad", "skip", "lost")
MODES = ("normal", "experiment")
#: what may start a new cycle (``Decision.trigger``), besides the first ("start") and a resumed session's
TRIGGERS = ("vehicle_lost", "period", "battery", "demand", "idle", "work")


class Learner(Protocol):
    """The part of an inverse-TP estimator (:mod:`swarm_alloc.learning.estimators`) the core uses."""

    m: int
    n: int

    def matrix(self) -> Floats: ...

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None: ...

    def choose(self, candidates: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[int, Ints]: ...


@dataclass(frozen=True)
class Decision:
    """One plan and what it was made from.

    ``field_supply`` (m,) / ``field_demand`` (n,): the situation {a, b} as sensed; ``supply`` (m,) / ``demand``
    (n,): the balanced situation the plan serves (rows and columns of ``flows``), shown, rated and learned;
    ``flows`` (m, n) X in units; ``estimate`` (m, n) Ĉ it was planned with; ``objective`` L(X) under Ĉ;
    ``unserved`` (m,) the field's work the plan leaves; ``t`` station-clock s; ``choice``: in experiment mode
    the index of the chosen candidate (0: the situation the DTP serves, k ≥ 1: the k-th variant), else None.
    """

    cycle: int
    t: float
    trigger: str
    mode: str
    field_supply: Ints
    field_demand: Ints
    supply: Ints
    demand: Ints
    flows: Ints
    estimate: Floats
    objective: float
    unserved: Ints
    choice: int | None = None

    @property
    def units(self) -> int:
        """Units planned, Σ x_ij."""
        return int(self.flows.sum())


@dataclass(frozen=True)
class PlanReview:
    """What the operator is shown about one plan.

    Shapes: m task classes (rows), n drones (columns). ``supply`` (m,) is a (open work units per class),
    ``demand`` (n,) is b (units each drone can take), ``flows`` (m, n) the plan X (units of class i for drone
    j), ``effect`` = L(X) = Σ ĉ_ij x_ij under the station's current estimate ``estimate`` (m, n).
    ``done`` (m, n) counts the units actually completed while the plan flew (all zeros if not known).
    The situation rated is the balanced one the plan serves (Σa = Σb = Σx); ``open_units`` (m,) is the
    field's open work it was taken from and ``unserved`` (m,) what the plan leaves of that.
    """

    cycle: int
    t: float
    trigger: str
    mode: str
    class_names: tuple[str, ...]
    sysids: tuple[int, ...]
    supply: np.ndarray
    demand: np.ndarray
    flows: np.ndarray
    effect: float
    estimate: np.ndarray
    done: np.ndarray
    unserved: np.ndarray
    lost: tuple[int, ...] = ()
    notes: tuple[str, ...] = field(default=())
    #: the field's open work per class (m,) when the plan serves a sub-situation of it (``supply`` ≤ it)
    open_units: np.ndarray | None = None


def sub_situations(
    rng: np.random.Generator, supply: Ints, demand: Ints, served_a: Ints, count: int
) -> list[SupplyDemand]:
    """``count`` balanced situations the fleet could fly now: as many units as the DTP serves (Σ a'), spread
    differently over the classes (a' ≤ a drawn without replacement from the open units) and over the drones
    (b' ≤ b likewise) — every third one with up to a third fewer units."""
    total = int(served_a.sum())
    found: list[SupplyDemand] = []
    for k in range(count):
        units = total if k % 3 else max(1, total - int(rng.integers(0, max(1, total // 3) + 1)))
        a = rng.multivariate_hypergeometric(supply.astype(np.int64), units).astype(np.int64)
        b = rng.multivariate_hypergeometric(demand.astype(np.int64), units).astype(np.int64)
        found.append((a, b))
    return found


class DecisionCore:
    """Plans, reviews and learns for one m × n problem (see the module docstring).

    ``estimator``: the learner; ``mode``: ``"normal"`` or ``"experiment"``; ``candidates``: situations offered
    to the estimator's ``choose`` per experiment (the DTP's own included); ``rng``: draws the default variants;
    ``first_cycle``: the number of the first decision (a resumed session goes on counting).
    """

    def __init__(
        self,
        estimator: Learner,
        *,
        mode: str = "normal",
        candidates: int = 30,
        rng: np.random.Generator | None = None,
        first_cycle: int = 0,
    ) -> None:
        if mode not in MODES:
            raise InvalidProblemError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        if candidates < 1:
            raise InvalidProblemError(f"candidates: expected at least 1, got {candidates}")
        self.estimator = estimator
        self.m, self.n = estimator.m, estimator.n
        self.mode = mode
        self.candidates = candidates
        self.rng = rng if rng is not None else np.random.default_rng()
        self.next_cycle = first_cycle

    def estimate(self) -> Floats:
        """Ĉ (m, n) now."""
        return np.asarray(self.estimator.matrix(), dtype=np.float64)

    def decide(
        self, supply: ArrayLike, demand: ArrayLike, *, t: float, trigger: str, variants: Variants | None = None
    ) -> Decision:
        """The plan for the field's {a, b} now (module docstring); numbers the decision with the next cycle."""
        a = np.asarray(supply, dtype=np.int64)
        b = np.asarray(demand, dtype=np.int64)
        if a.shape != (self.m,) or b.shape != (self.n,):
            raise InvalidProblemError(
                f"situation: expected shapes ({self.m},) and ({self.n},), got {a.shape} and {b.shape}"
            )
        estimate = self.estimate()
        flows, shown_a, shown_b, choice = self._plan(estimate, a, b, variants)
        decision = Decision(
            cycle=self.next_cycle, t=t, trigger=trigger, mode=self.mode, field_supply=a, field_demand=b,
            supply=shown_a, demand=shown_b, flows=flows, estimate=estimate,
            objective=float((estimate * flows).sum()), unserved=(a - flows.sum(axis=1)).astype(np.int64),
            choice=choice,
        )
        self.next_cycle += 1
        return decision

    def _plan(
        self, estimate: Floats, a: Ints, b: Ints, variants: Variants | None
    ) -> tuple[Ints, Ints, Ints, int | None]:
        """(X, a', b', the chosen candidate's index in experiment mode)."""
        if a.sum() == 0 or b.sum() == 0:
            zero = np.zeros((self.m, self.n), dtype=np.int64)
            return zero, np.zeros(self.m, np.int64), np.zeros(self.n, np.int64), None
        flows = np.asarray(solve_transport(estimate, a, b).flows, dtype=np.int64)
        served_a, served_b = flows.sum(axis=1), flows.sum(axis=0)
        if self.mode == "experiment" and served_a.sum() > 0:
            if variants is None:
                offered = sub_situations(self.rng, a, b, served_a, self.candidates - 1)
            else:
                offered = list(variants(served_a, served_b))
            candidates = [(served_a.copy(), served_b.copy()), *offered]
            index, plan = self.estimator.choose(candidates)
            chosen = np.asarray(plan, dtype=np.int64)
            shown_a, shown_b = candidates[index]
            if (
                chosen.shape == (self.m, self.n)
                and (chosen.sum(axis=1) == shown_a).all()
                and (chosen.sum(axis=0) == shown_b).all()
            ):
                return chosen, shown_a, shown_b, int(index)
        return flows, served_a, served_b, None

    def review(
        self,
        decision: Decision,
        *,
        t: float,
        done: Ints,
        class_names: Sequence[str],
        sysids: Sequence[int],
        lost: Sequence[int] = (),
        notes: Sequence[str] = (),
    ) -> PlanReview:
        """What the operator is shown about ``decision`` at ``t``: its plan and effect under Ĉ now, and the
        units ``done`` (m, n) while it flew."""
        estimate = self.estimate()
        return PlanReview(
            cycle=decision.cycle, t=t, trigger=decision.trigger, mode=decision.mode,
            class_names=tuple(class_names), sysids=tuple(sysids), supply=decision.supply,
            demand=decision.demand, flows=decision.flows, effect=float((estimate * decision.flows).sum()),
            estimate=estimate, done=np.asarray(done, dtype=np.int64).copy(), unserved=decision.unserved,
            lost=tuple(lost), notes=tuple(notes), open_units=decision.field_supply,
        )

    def learn(self, decision: Decision, answer: Answer) -> bool:
        """Apply the operator's answer about ``decision`` (however late it came); True if the estimate moved
        (good or bad), False for skip and lost."""
        if answer not in ANSWERS:
            raise InvalidProblemError(f"answer: expected one of {', '.join(ANSWERS)}, got {answer!r}")
        if answer not in ("good", "bad") or decision.units == 0:
            return False
        self.estimator.observe(decision.supply, decision.demand, decision.flows, answer == "good")
        return True


@dataclass(frozen=True)
class TriggerSettings:
    """The trigger rule's thresholds: ``decision_period_s`` and ``min_cycle_s`` in station-clock s,
    ``demand_threshold`` in units of smoothed demand."""

    decision_period_s: float
    min_cycle_s: float
    demand_threshold: float


@dataclass(frozen=True)
class FleetState:
    """What one look at the fleet says, for the trigger rule.

    ``events``: what fired at this look (``"vehicle_lost"``, ``"battery"``); ``levels`` (m,) the smoothed open
    work; ``done_since`` (m,) units of each class the fleet completed since the cycle was planned;
    ``plan_done``: every unit of the plan is done; ``open_work``: open units remain; ``flyable``: whether a
    plan with work would come out now. The three are called only when the rule gets to them (they walk the units
    or build a situation, so a step does not pay for them on every look).
    """

    t: float
    events: frozenset[str]
    levels: Floats
    done_since: Floats
    plan_done: Callable[[], bool]
    open_work: Callable[[], bool]
    flyable: Callable[[], bool]


class TriggerRule:
    """When a new cycle starts (the module docstring's table). Call :meth:`planned` when a cycle is planned and
    :meth:`check` at every look at the fleet."""

    def __init__(self, settings: TriggerSettings) -> None:
        self.settings = settings
        self.pending: set[str] = set()
        self.started_at: float | None = None
        self.planned_levels: Floats | None = None
        self.planned_units = 0

    def planned(self, t: float, levels: Floats, units: int) -> None:
        """A cycle was planned at ``t`` with the smoothed levels (m,) and ``units`` planned units."""
        self.started_at = t
        self.planned_levels = np.asarray(levels, dtype=np.float64).copy()
        self.planned_units = units

    def check(self, state: FleetState) -> str | None:
        """The trigger that starts a new cycle now, or None."""
        if self.started_at is None or self.planned_levels is None:
            return "start"
        s = self.settings
        age = state.t - self.started_at
        self.pending |= state.events
        if "vehicle_lost" in self.pending:
            return self._take("vehicle_lost")
        if age >= s.decision_period_s - 1e-9:
            return self._take("period")
        if age < s.min_cycle_s - 1e-9:
            return None
        if "battery" in self.pending:
            return self._take("battery")
        moved = np.abs(np.asarray(state.levels) + np.asarray(state.done_since) - self.planned_levels)
        if np.max(moved, initial=0.0) > s.demand_threshold:
            return self._take("demand")
        if self.planned_units and state.done_since.sum() and state.plan_done() and state.open_work():
            return self._take("idle")
        if not self.planned_units and state.flyable():
            return self._take("work")
        return None

    def _take(self, trigger: str) -> str:
        self.pending.clear()
        return trigger
