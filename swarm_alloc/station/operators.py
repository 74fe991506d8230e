"""Who answers the station's questions: the operator interface, and its ``sim`` and ``cli`` operators.

An operator is shown a :class:`~swarm_alloc.planning.decision.PlanReview` — the situation {a, b}, the flown plan
X, its effect L(X) — and answers an :data:`~swarm_alloc.planning.decision.Answer`: ``"good"``, ``"bad"``,
``"skip"``, or ``"lost"`` when the answer never arrived. Beside it, :meth:`Operator.ask` puts a
:class:`~swarm_alloc.planning.decision.Question` about plans that are *not flown*: "would this plan be good here?"
(good / bad / skip / lost) or "which of these two plans is better?" (first / second / skip / lost); and
:meth:`Operator.correct` lets an operator replace a new plan with their own before it flies. The interface is
async, so the station can ask a person (``cli``, the browser console ``web``) or a model (``sim``) in the same
way. Every answer is stored.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from swarm_alloc.planning.decision import Answer, PlanReview, Question

__all__ = [
    "Answer", "CliOperator", "Operator", "PlanReview", "Question", "SimOperator", "render_question", "render_review",
    "review_arrays",
]


class Operator(Protocol):
    """Answers the station's questions: ``await rate(review)`` → an :data:`Answer` about the flown plan,
    ``await ask(question)`` → the answer about plans not flown, ``await correct(review)`` → the operator's own plan
    (m, n) for a new plan's situation, or None to let it fly. ``interactive``: a person, who answers while the
    station keeps flying; otherwise the answer comes at once."""

    name: str
    interactive: bool

    async def rate(self, review: PlanReview) -> Answer: ...

    async def ask(self, question: Question) -> str: ...

    async def correct(self, review: PlanReview) -> np.ndarray | None: ...


class _RatesPlans(Protocol):
    round: int

    def rate(self, supply: np.ndarray, demand: np.ndarray, plan: np.ndarray) -> bool | None: ...

    def compare(self, supply: np.ndarray, demand: np.ndarray, first: np.ndarray,
                second: np.ndarray) -> bool | None: ...

    def correct(self, supply: np.ndarray, demand: np.ndarray, plan: np.ndarray) -> np.ndarray | None: ...


class SimOperator:
    """The mission file's simulated operator behind the async interface, its round kept equal to the station's
    cycle number (so that the operator's preference drifts happen at the cycles the mission file names).

    Wraps anything with ``round`` and ``rate(supply, demand, plan) -> bool | None``
    (``swarm_alloc.SimulatedOperator``): True → good, False → bad, None → lost on the way.
    """

    name = "sim"
    interactive = False

    def __init__(self, model: _RatesPlans) -> None:
        self.model = model

    async def rate(self, review: PlanReview) -> Answer:
        self.model.round = review.cycle
        verdict = self.model.rate(review.supply, review.demand, review.flows)
        if verdict is None:
            return "lost"
        return "good" if verdict else "bad"

    async def ask(self, question: Question) -> str:
        self.model.round = question.cycle
        if question.kind == "comparison":
            first, second = question.plans
            verdict = self.model.compare(question.supply, question.demand, first, second)
            return "lost" if verdict is None else "first" if verdict else "second"
        rated = self.model.rate(question.supply, question.demand, question.plans[0])
        return "lost" if rated is None else "good" if rated else "bad"

    async def correct(self, review: PlanReview) -> np.ndarray | None:
        """The operator's own plan where they would rate the new plan bad (None: it flies as it is, or the
        answer was lost)."""
        self.model.round = review.cycle
        if self.model.rate(review.supply, review.demand, review.flows) is not False:
            return None
        return self.model.correct(review.supply, review.demand, review.flows)


_CHOICES: dict[str, Answer] = {"g": "good", "good": "good", "b": "bad", "bad": "bad", "s": "skip", "skip": "skip"}
_COMPARE: dict[str, str] = {"1": "first", "2": "second", "s": "skip", "skip": "skip"}


class CliOperator:
    """A person at the terminal: the situation, the plan table and its effect (rich), then good / bad / skip.

    ``console`` is a ``rich.console.Console`` (a recording one in tests); ``ask`` reads one line given a prompt
    (``input`` by default) and runs in a worker thread so the event loop keeps serving the fleet meanwhile.
    End of input (EOF) counts as skip. ``class_names`` / ``sysids`` label a question's tables (questions carry
    only arrays; the default labels are the indices).
    """

    name = "cli"
    interactive = True

    def __init__(self, console: Any | None = None, ask: Callable[[str], str] | None = None, *,
                 class_names: Sequence[str] = (), sysids: Sequence[int] = ()) -> None:
        if console is None:
            from rich.console import Console

            console = Console()
        self.console = console
        self.ask_line = ask if ask is not None else input
        self.class_names = tuple(class_names)
        self.sysids = tuple(sysids)

    async def rate(self, review: PlanReview) -> Answer:
        import asyncio

        self.console.print(render_review(review))
        while True:
            try:
                line = await asyncio.to_thread(self.ask_line, "rate this plan [g]ood / [b]ad / [s]kip: ")
            except EOFError:
                return "skip"
            answer = _CHOICES.get(line.strip().lower())
            if answer is not None:
                return answer
            self.console.print(f"[red]please answer g, b or s (got {line.strip()!r})[/red]")

    async def ask(self, question: Question) -> str:
        """A question about plans not flown: good / bad / skip for one plan, 1 / 2 / skip for a comparison."""
        import asyncio

        self.console.print(render_question(question, self.class_names, self.sysids))
        comparison = question.kind == "comparison"
        prompt = ("which plan is better here? [1] / [2] / [s]kip: " if comparison
                  else "would this plan (not flown) be good here? [g]ood / [b]ad / [s]kip: ")
        choices: dict[str, str] = _COMPARE if comparison else dict(_CHOICES)
        while True:
            try:
                line = await asyncio.to_thread(self.ask_line, prompt)
            except EOFError:
                return "skip"
            answer = choices.get(line.strip().lower())
            if answer is not None:
                return answer
            self.console.print(f"[red]please answer {'1, 2' if comparison else 'g, b'} or s (got "
                               f"{line.strip()!r})[/red]")

    async def correct(self, review: PlanReview) -> np.ndarray | None:
        """At the terminal plans fly as made (corrections come from the browser console)."""
        return None


def render_review(review: PlanReview) -> Any:
    """A rich renderable: the situation, the plan table (classes × drones, with a and b) and the effect."""
    from rich.console import Group
    from rich.table import Table

    head = (
        f"[bold]cycle {review.cycle}[/bold]  t = {review.t:.0f} s  trigger: {review.trigger}  mode: {review.mode}"
    )
    table = Table(title="plan X: units of each class for each drone", show_lines=False)
    table.add_column("class")
    for sysid in review.sysids:
        style = "red" if sysid in review.lost else ""
        table.add_column(f"drone {sysid}", justify="right", style=style)
    table.add_column("a (planned)", justify="right")
    table.add_column("open", justify="right")
    table.add_column("unserved", justify="right")
    for i, name in enumerate(review.class_names):
        cells = []
        for j in range(len(review.sysids)):
            x = int(review.flows[i, j])
            done = int(review.done[i, j])
            cells.append(f"{x}" + (f" ({done}✓)" if done else "") if x or done else "·")
        opened = review.supply[i] if review.open_units is None else review.open_units[i]
        table.add_row(name, *cells, str(int(review.supply[i])), str(int(opened)), str(int(review.unserved[i])))
    table.add_row("b (planned)", *(str(int(b)) for b in review.demand), "", "", "", style="dim")
    effect = (
        f"effect L(X) = Σ ĉ·x = [bold]{review.effect:.2f}[/bold] under the current estimate;"
        f" {int(review.flows.sum())} units planned, {int(review.done.sum())} done"
    )
    notes = [f"[yellow]{note}[/yellow]" for note in review.notes]
    return Group(head, table, effect, *notes)


def _plan_table(title: str, plan: np.ndarray, class_names: Sequence[str], sysids: Sequence[int]) -> Any:
    from rich.table import Table

    table = Table(title=title)
    table.add_column("class")
    for sysid in sysids:
        table.add_column(f"drone {sysid}", justify="right")
    table.add_column("units", justify="right")
    for i, name in enumerate(class_names):
        row = [str(int(x)) if x else "·" for x in plan[i]]
        table.add_row(name, *row, str(int(plan[i].sum())))
    return table


def render_question(question: Question, class_names: Sequence[str] = (), sysids: Sequence[int] = ()) -> Any:
    """A rich renderable of a question about plans NOT flown: one plan's table, or two side by side."""
    from rich.columns import Columns
    from rich.console import Group

    m, n = np.asarray(question.plans[0]).shape
    names = tuple(class_names) if len(class_names) == m else tuple(f"class {i + 1}" for i in range(m))
    ids = tuple(sysids) if len(sysids) == n else tuple(range(1, n + 1))
    kind = "which of these two plans is better here?" if question.kind == "comparison" else (
        "would this plan be good here?")
    a, b = np.asarray(question.supply).tolist(), np.asarray(question.demand).tolist()
    head = (f"[bold magenta]question (not flown)[/bold magenta] in cycle {question.cycle}: {kind}"
            f"  open work a = {a}, capacity b = {b}")
    if question.kind == "comparison":
        body: Any = Columns([_plan_table(f"plan {k + 1}", np.asarray(x), names, ids)
                             for k, x in enumerate(question.plans)])
    else:
        body = _plan_table("plan (not flown)", np.asarray(question.plans[0]), names, ids)
    lines = [head, body]
    if question.expected_regret is not None:
        lines.append(f"[dim]not flown: its expected regret under the current estimate is at least "
                     f"{100 * question.expected_regret:.1f} %[/dim]")
    return Group(*lines)


def review_arrays(review: PlanReview) -> dict[str, Any]:
    """The review as plain JSON-ready values (for stores, reports and a future web operator)."""
    return {
        "cycle": review.cycle,
        "t": review.t,
        "trigger": review.trigger,
        "mode": review.mode,
        "class_names": list(review.class_names),
        "sysids": list(review.sysids),
        "supply": np.asarray(review.supply).tolist(),
        "demand": np.asarray(review.demand).tolist(),
        "flows": np.asarray(review.flows).tolist(),
        "effect": float(review.effect),
        "done": np.asarray(review.done).tolist(),
        "unserved": np.asarray(review.unserved).tolist(),
        "lost": list(review.lost),
        "open_units": None if review.open_units is None else np.asarray(review.open_units).tolist(),
    }
