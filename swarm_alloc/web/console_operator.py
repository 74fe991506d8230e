"""The ``web`` operator: the person at the browser console rates the station's plans.

``await rate(review)`` shows the review in every open console and waits for one answer — good, bad, skip
(buttons or the keys G / B / S) — or for an **override**: the operator edits the plan's table, the edited plan
X' is checked for feasibility (:func:`check_override`), and counts as a *demonstration*: for the situation
{a, b} the operator's own plan is optimal under the operator's preferences, so the estimator observes
(a, b, X', good). The shown plan X, which the operator replaced, is then rated bad (or good if X' = X). The
demonstration is stored as a ``demonstration`` event before the rating, and the estimator state stored with the
rating includes it.

The console itself (server, live view, pause) is started by :meth:`WebOperator.start` once the station exists;
:func:`swarm_alloc.web.serving` does that around ``station.run()``.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_alloc.errors import ConsoleNotStarted, InvalidProblemError
from swarm_alloc.errors import NoPendingReview as NoPendingReview  # defined in errors; still importable from here
from swarm_alloc.errors import PlanEditError as PlanEditError
from swarm_alloc.station.operators import Answer, PlanReview, review_arrays


def check_override(review: PlanReview, flows: Any, capabilities: list[tuple[int, ...]]) -> np.ndarray:
    """The edited plan X' (m, n) int64 if it is feasible for the review's situation; else :class:`PlanEditError`.

    Feasible: integral, non-negative, row i sums to at most a_i, column j to at most b_j, the same total as
    the TP ships (min(Σa, Σb): the edit moves work between drones, it does not drop or invent any), and no
    work of a class for a drone without that capability (``capabilities[j]``: the class indices drone j can do).
    """
    m, n = len(review.supply), len(review.demand)
    try:
        x = np.asarray(flows, dtype=float)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an integer beyond float (10**400)
        raise PlanEditError("plan: expected a table of whole numbers") from None
    if x.shape != (m, n):
        raise PlanEditError(f"plan: expected {m} rows (classes) × {n} columns (drones), got shape {x.shape}")
    if not np.all(np.isfinite(x)) or (x < 0).any() or not np.array_equal(x, np.rint(x)):
        raise PlanEditError("plan: every cell must be a whole number ≥ 0")
    a = np.asarray(review.supply, dtype=np.int64)
    b = np.asarray(review.demand, dtype=np.int64)
    # sums in float64 before any cast: a cell of 2⁶³ would wrap in int64 (two of them sum to 0); in float64 a sum
    # of cells ≥ 0 is at least its largest cell, so every too-big cell fails its row's check
    rows, columns = x.sum(axis=1), x.sum(axis=0)
    for i in range(m):
        if rows[i] > a[i]:
            raise PlanEditError(
                f"class {review.class_names[i]}: {rows[i]:.0f} units planned, only {int(a[i])} open (a)", row=i
            )
    for j in range(n):
        if columns[j] > b[j]:
            raise PlanEditError(
                f"drone {review.sysids[j]}: {columns[j]:.0f} units planned, it can take {int(b[j])} (b)", column=j
            )
    plan = x.astype(np.int64)  # every cell ≤ its row's a_i now: exact
    for i in range(m):
        for j in range(n):
            if plan[i, j] and i not in capabilities[j]:
                raise PlanEditError(
                    f"drone {review.sysids[j]} cannot do class {review.class_names[i]}", row=i, column=j
                )
    total = int(min(a.sum(), b.sum()))
    if int(plan.sum()) != total:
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
    """Rates plans through the browser console (module docstring).

    ``host``/``port``: where the console listens (127.0.0.1 and a free port by default); ``token``: the access
    token (random by default); ``rating_timeout_s``: give up on a rating after this many wall seconds (None:
    wait for the operator); ``say``: where the console's URL and notices go (the CLI prints them).
    ``clock``: wall seconds for the timeout (injectable).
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
        if self.pending is not None and not self.pending.answer.done():
            self.pending.answer.set_result("lost")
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
            if self.rating_timeout_s is None:
                return await future
            try:
                return await asyncio.wait_for(asyncio.shield(future), self.rating_timeout_s)
            except TimeoutError:
                self._note("rating_timed_out", {"cycle": review.cycle, "after_s": self.rating_timeout_s})
                return "lost"
        finally:
            self.pending = None
            self._notify()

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

    def override(self, cycle: int, flows: Any) -> dict[str, Any]:
        """The operator's own plan for ``cycle``'s situation: checked, learned as a demonstration, stored."""
        pending = self._pending_for(cycle)
        review = pending.review
        station = self.station
        capabilities = [tuple(d.capabilities) for d in station.mission.drones]
        plan = check_override(review, flows, capabilities)
        shown = np.asarray(review.flows, dtype=np.int64)
        same = bool(np.array_equal(plan, shown))
        if not same:
            station.estimator.observe(review.supply, review.demand, plan, True)
            detail = {"cycle": cycle, "supply": np.asarray(review.supply).tolist(),
                      "demand": np.asarray(review.demand).tolist(), "flows": plan.tolist(),
                      "replaces": shown.tolist()}
            station.store.record_event(station.session_id, station.driver.now(), "demonstration", None, detail)
            self._note("override", {"cycle": cycle, "moved_units": int(np.abs(plan - shown).sum()) // 2})
        pending.answer.set_result("good" if same else "bad")
        return {"demonstration": not same, "shown_plan_rated": "good" if same else "bad"}

    def _notify(self) -> None:
        if self.server is not None:
            self.server.notify()

    def _note(self, kind: str, detail: dict[str, Any]) -> None:
        if self.server is not None:
            self.server.view.add_event(self.station.driver.now(), kind, None, detail)
