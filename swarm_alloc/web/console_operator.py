"""The ``web`` operator: the person at the browser console rates the station's plans and answers its questions.

``await rate(review)`` shows the review of a flown plan in every open console and waits for one answer — good,
bad, skip (buttons or the keys G / B / S). ``await ask(question)`` shows a question about plans that are *not
flown* (:mod:`swarm_alloc.web.questions`), marked so: "would this plan be good here?" (G / B / S) or "which of
these two plans is better here?" (the two side by side; 1 / 2, S to skip). A rating or question left unanswered
for ``rating_timeout_s`` is "lost". :meth:`correct` returns None: in the console the person corrects with the
plan editor instead, at any time:

- **the running cycle's plan** (the one flying): the edited plan X' is checked (:func:`check_override`) and given
  to the station, ``await station.correct(cycle, X')`` — learned as a correction and flown (every drone's
  mission uploaded again);
- **an ended cycle's plan awaiting its rating**: it cannot be flown any more; X' is learned through the core as a
  correction of that cycle's decision (``station.core.learn_correction``) and stored as a ``correction`` event
  (``flown`` false); the rating is then "skip" (the correction is the answer, as for a flown correction). When
  the estimator cannot learn corrections, or the cycle's record is gone, X' is stored as a ``demonstration``
  event *without* being learned and the shown plan is rated bad.

An unchanged plan is no correction: for a pending rating it counts as "good", for the running cycle nothing
happens. The console itself (server, live view, pause) is started by :meth:`WebOperator.start` once the station
exists; :func:`swarm_alloc.web.serving` does that around ``station.run()``.
"""

from __future__ import annotations

import asyncio
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np

from swarm_alloc.errors import CannotCorrect, ConsoleNotStarted, InvalidProblemError, NoPendingQuestion
from swarm_alloc.errors import NoPendingReview as NoPendingReview  # defined in errors; still importable from here
from swarm_alloc.errors import PlanEditError as PlanEditError
from swarm_alloc.planning.adaptive_loop import unsupported
from swarm_alloc.planning.decision import Decision, Question
from swarm_alloc.station.operators import Answer, PlanReview, review_arrays
from swarm_alloc.web.questions import PendingQuestion

T = TypeVar("T")


class Shown(Protocol):
    """A situation and plan shown in the editor (a :class:`PlanReview`, or the running cycle's)."""

    @property
    def supply(self) -> Any: ...

    @property
    def demand(self) -> Any: ...

    @property
    def class_names(self) -> Sequence[str]: ...

    @property
    def sysids(self) -> Sequence[int]: ...


@dataclass(frozen=True)
class RunningPlan:
    """The running cycle's situation {a (m,), b (n,)} and plan X (m, n), as its record has them."""

    cycle: int
    supply: np.ndarray
    demand: np.ndarray
    flows: np.ndarray
    class_names: tuple[str, ...]
    sysids: tuple[int, ...]


def check_override(shown: Shown, flows: Any, capabilities: list[tuple[int, ...]], *, whole: bool = False) -> np.ndarray:
    """The edited plan X' (m, n) int64 if it is feasible for the shown situation; else :class:`PlanEditError`.

    Feasible: integral, non-negative, row i sums to at most a_i, column j to at most b_j, no work of a class for
    a drone without that capability (``capabilities[j]``: the class indices drone j can do), and — unless
    ``whole`` (the station learns the whole decision, which work is left undone included) — the same total as
    the TP ships (min(Σa, Σb): the edit moves work between drones, it does not drop or invent any).
    """
    m, n = len(shown.supply), len(shown.demand)
    try:
        x = np.asarray(flows, dtype=float)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an integer beyond float (10**400)
        raise PlanEditError("plan: expected a table of whole numbers") from None
    if x.shape != (m, n):
        raise PlanEditError(f"plan: expected {m} rows (classes) × {n} columns (drones), got shape {x.shape}")
    if not np.all(np.isfinite(x)) or (x < 0).any() or not np.array_equal(x, np.rint(x)):
        raise PlanEditError("plan: every cell must be a whole number ≥ 0")
    a = np.asarray(shown.supply, dtype=np.int64)
    b = np.asarray(shown.demand, dtype=np.int64)
    # sums in float64 before any cast: a cell of 2⁶³ would wrap in int64 (two of them sum to 0); in float64 a sum
    # of cells ≥ 0 is at least its largest cell, so every too-big cell fails its row's check
    rows, columns = x.sum(axis=1), x.sum(axis=0)
    for i in range(m):
        if rows[i] > a[i]:
            raise PlanEditError(
                f"class {shown.class_names[i]}: {rows[i]:.0f} units planned, only {int(a[i])} open (a)", row=i
            )
    for j in range(n):
        if columns[j] > b[j]:
            raise PlanEditError(
                f"drone {shown.sysids[j]}: {columns[j]:.0f} units planned, it can take {int(b[j])} (b)", column=j
            )
    plan = x.astype(np.int64)  # every cell ≤ its row's a_i now: exact
    for i in range(m):
        for j in range(n):
            if plan[i, j] and i not in capabilities[j]:
                raise PlanEditError(
                    f"drone {shown.sysids[j]} cannot do class {shown.class_names[i]}", row=i, column=j
                )
    total = int(min(a.sum(), b.sum()))
    if not whole and int(plan.sum()) != total:
        raise PlanEditError(
            f"plan: {int(plan.sum())} units in all, expected {total} (= min(Σa, Σb)) — move work, don't drop it"
        )
    return plan




@dataclass
class PendingReview:
    """The review the console is asking about and the future its answer resolves."""

    review: PlanReview
    answer: asyncio.Future[Answer]

    @property
    def cycle(self) -> int:
        return self.review.cycle

    def as_json(self) -> dict[str, Any]:
        data = review_arrays(self.review)
        estimate = np.asarray(self.review.estimate, dtype=float)
        data["observed_effect"] = float((estimate * np.asarray(self.review.done)).sum())
        data["notes"] = list(self.review.notes)
        return data


class WebOperator:
    """Rates plans and answers questions through the browser console (module docstring).

    ``host``/``port``: where the console listens (127.0.0.1 and a free port by default); ``token``: the access
    token (random by default); ``rating_timeout_s``: give up on a rating or question after this many wall seconds
    (None: wait for the operator); ``say``: where the console's URL and notices go (the CLI prints them).
    """

    name = "web"
    interactive = True

    def __init__(
        self,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        token: str | None = None,
        rating_timeout_s: float | None = None,
        say: Callable[[str], None] | None = None,
        push_interval_s: float = 0.5,
    ) -> None:
        from swarm_alloc.web.security import new_token

        if rating_timeout_s is not None and not rating_timeout_s > 0:
            raise InvalidProblemError(f"rating timeout: expected > 0 s, got {rating_timeout_s}")
        self.host = host
        self.port = port
        self.token = token or new_token()
        self.rating_timeout_s = rating_timeout_s
        self.say = say or (lambda _line: None)
        self.push_interval_s = push_interval_s
        self.pending: PendingReview | None = None
        self.question: PendingQuestion | None = None
        self._numbers = itertools.count(1)
        self._issued = 0
        self.station: Any = None
        self.server: Any = None

    @property
    def url(self) -> str:
        """The console's address with the token (valid once :meth:`start` has bound the port)."""
        if self.server is None:
            raise ConsoleNotStarted("the console's URL")
        return str(self.server.url)

    async def start(self, station: Any) -> None:
        """Serve the console for ``station`` (wraps its clock so the console can pause it) and print the URL."""
        from swarm_alloc.web.server import ConsoleServer

        self.station = station
        self.server = ConsoleServer(self, station, host=self.host, port=self.port, token=self.token,
                                    push_interval_s=self.push_interval_s)
        await self.server.start()
        self.say(f"console: {self.url}")

    async def stop(self) -> None:
        for future in (None if self.pending is None else self.pending.answer,
                       None if self.question is None else self.question.answer):
            if future is not None and not future.done():
                future.set_result("lost")
        if self.server is not None:
            await self.server.stop()

    # -- the Operator interface --------------------------------------------------------------------------

    async def rate(self, review: PlanReview) -> Answer:
        """Ask every open console about ``review``; the first answer counts; "lost" if the timeout ran out."""
        future: asyncio.Future[Answer] = asyncio.get_running_loop().create_future()
        self.pending = PendingReview(review, future)
        self._notify()
        self.say(f"cycle {review.cycle}: waiting for your rating in the console")
        try:
            answer = await self._wait(future)
            if answer is None:
                self._note("rating_timed_out", {"cycle": review.cycle, "after_s": self.rating_timeout_s})
                return "lost"
            return answer
        finally:
            self.pending = None
            self._notify()

    async def ask(self, question: Question) -> str:
        """Show ``question`` (plans not flown) in every open console; the first answer counts — good / bad / skip
        for a rating question, first / second / skip for a comparison; "lost" if the timeout ran out."""
        future: asyncio.Future[str] = asyncio.get_running_loop().create_future()
        number = next(self._numbers)
        self._issued = number
        self.question = PendingQuestion(number, question, future)
        self._notify()
        self.say(f"cycle {question.cycle}: question {number} ({question.kind}, not flown) waits in the console")
        try:
            answer = await self._wait(future)
            if answer is None:
                self._note("question_timed_out", {"question": number, "cycle": question.cycle,
                                                  "after_s": self.rating_timeout_s})
                return "lost"
            return answer
        finally:
            self.question = None
            self._notify()

    async def correct(self, review: PlanReview) -> np.ndarray | None:
        """None: the plan flies as made (in the console the person corrects with the plan editor instead)."""
        return None

    async def _wait(self, future: asyncio.Future[T]) -> T | None:
        """The answer, or None when ``rating_timeout_s`` ran out first."""
        if self.rating_timeout_s is None:
            return await future
        try:
            return await asyncio.wait_for(asyncio.shield(future), self.rating_timeout_s)
        except TimeoutError:
            return None

    # -- what the console sends --------------------------------------------------------------------------

    def _pending_for(self, cycle: int) -> PendingReview:
        pending = self.pending
        if pending is None or pending.cycle != cycle or pending.answer.done():
            raise NoPendingReview(cycle, None if pending is None else pending.cycle)
        return pending

    def answer(self, cycle: int, answer: str) -> None:
        """The operator's good / bad / skip for the plan of ``cycle``."""
        if answer not in ("good", "bad", "skip"):
            raise InvalidProblemError(f"answer: expected good, bad or skip, got {answer!r}")
        pending = self._pending_for(cycle)
        pending.answer.set_result(answer)  # type: ignore[arg-type]

    def answer_question(self, number: int, answer: str) -> None:
        """The operator's answer to question ``number``: good / bad / skip (rating), first / second / skip
        (comparison). :class:`NoPendingQuestion` if it is not the one asked (``issued`` False: never asked)."""
        pending = self.question
        if pending is None or pending.id != number or pending.answer.done():
            raise NoPendingQuestion(number, None if pending is None else pending.id,
                                    issued=1 <= number <= self._issued)
        pending.answer.set_result(pending.check(answer))

    async def override(self, cycle: int, flows: Any) -> dict[str, Any]:
        """The operator's own plan for ``cycle``: the running cycle's is corrected and flown, an ended one's
        learned as a correction (module docstring). :class:`PlanEditError` for a plan that cannot be flown,
        :class:`CannotCorrect` when ``cycle`` is neither running nor waiting for its rating (or the estimator
        learns no corrections), ``StationError`` when it ended while the plan was checked."""
        pending = self.pending
        if pending is not None and pending.cycle == cycle and not pending.answer.done():
            return self._correct_ended(pending, flows)
        running = self.running_plan()
        if running is not None and running.cycle == cycle:
            return await self._correct_running(running, flows)
        flying = "none" if running is None else f"cycle {running.cycle}"
        rated = "none" if pending is None else f"cycle {pending.cycle}"
        raise CannotCorrect(f"cycle {cycle} is neither flying nor waiting for its rating (flying: {flying}, "
                            f"waiting for its rating: {rated}): its plan can no longer be corrected")

    # -- corrections -------------------------------------------------------------------------------------

    def running_plan(self) -> RunningPlan | None:
        """The plan flying now (from the station's snapshot), or None between cycles."""
        record = self.station.snapshot().current
        if record is None:
            return None
        return RunningPlan(record.cycle, np.asarray(record.supply, dtype=np.int64),
                           np.asarray(record.demand, dtype=np.int64), np.asarray(record.flows, dtype=np.int64),
                           tuple(c.name for c in self.station.mission.classes), tuple(self.station.sysids))

    def _checked(self, shown: Shown, flows: Any) -> np.ndarray:
        capabilities = [tuple(d.capabilities) for d in self.station.mission.drones]
        return check_override(shown, flows, capabilities, whole=bool(self.station.core.whole_decision))

    async def _correct_running(self, running: RunningPlan, flows: Any) -> dict[str, Any]:
        plan = self._checked(running, flows)
        if np.array_equal(plan, running.flows):
            return {"correction": False, "flown": False, "unchanged": True}
        why = unsupported(self.station.estimator, "correction")
        if why is not None:
            raise CannotCorrect(f"cycle {running.cycle}: the estimator cannot learn corrections ({why})")
        await self.station.correct(running.cycle, plan)  # StationError: the cycle ended meanwhile
        return {"correction": True, "flown": True, "moved_units": _moved(plan, running.flows)}

    def _correct_ended(self, pending: PendingReview, flows: Any) -> dict[str, Any]:
        review = pending.review
        plan = self._checked(review, flows)
        shown = np.asarray(review.flows, dtype=np.int64)
        if np.array_equal(plan, shown):
            pending.answer.set_result("good")
            return {"correction": False, "flown": False, "shown_plan_rated": "good"}
        station = self.station
        now = station.driver.now()
        detail = {"cycle": review.cycle, "supply": np.asarray(review.supply).tolist(),
                  "demand": np.asarray(review.demand).tolist(), "shown": shown.tolist(), "corrected": plan.tolist(),
                  "flown": False}
        why = unsupported(station.estimator, "correction")
        decision = None if why is not None else self._ended_decision(review)
        if decision is not None:
            station.core.learn_correction(decision, plan)
            station.store.record_event(station.session_id, now, "correction", None, detail)
            self._note("correction", {**detail, "moved_units": _moved(plan, shown)})
            pending.answer.set_result("skip")
            return {"correction": True, "flown": False, "shown_plan_rated": "skip"}
        why = why or f"the record of cycle {review.cycle} is gone"
        detail = {**detail, "learned": False, "why": why}
        station.store.record_event(station.session_id, now, "demonstration", None, detail)
        self._note("demonstration", {**detail, "moved_units": _moved(plan, shown)})
        pending.answer.set_result("bad")
        return {"correction": False, "flown": False, "shown_plan_rated": "bad", "not_learned": why}

    def _ended_decision(self, review: PlanReview) -> Decision | None:
        """The decision of ``review``'s ended cycle, as far as :meth:`DecisionCore.learn_correction` reads it.

        The station does not publish ended cycles' decisions: this one is rebuilt from the review (situation
        and plan exactly as rated and learned) and the cycle's record (the field's situation, its times);
        ``estimate`` is Ĉ now, which only prices the returned decision (discarded: the cycle cannot fly again).
        None if the record is not in the snapshot."""
        record = next((r for r in reversed(self.station.snapshot().records) if r.cycle == review.cycle), None)
        if record is None:
            return None
        field_supply = np.asarray(record.field_supply or review.supply, dtype=np.int64)
        return Decision(
            cycle=review.cycle, t=float(record.t_start), trigger=review.trigger, mode=review.mode,
            field_supply=field_supply, field_demand=np.asarray(record.field_demand or review.demand, dtype=np.int64),
            supply=np.asarray(review.supply, dtype=np.int64), demand=np.asarray(review.demand, dtype=np.int64),
            flows=np.asarray(review.flows, dtype=np.int64), estimate=np.asarray(review.estimate, dtype=np.float64),
            objective=float(record.objective), unserved=np.asarray(record.unserved, dtype=np.int64),
        )

    def _notify(self) -> None:
        if self.server is not None:
            self.server.notify()

    def _note(self, kind: str, detail: dict[str, Any]) -> None:
        if self.server is not None:
            self.server.view.add_event(self.station.driver.now(), kind, None, detail)


def _moved(plan: np.ndarray, shown: np.ndarray) -> int:
    """Units the edit moved (each moved unit leaves one cell and enters another)."""
    return int(np.abs(plan - shown).sum()) // 2
