"""Who answers the station's questions: the operator interface, and its ``sim`` and ``cli`` operators.

An operator is shown a :class:`~swarm_alloc.planning.decision.PlanReview` — the situation {a, b}, the plan X, its
effect L(X) — and answers an :data:`~swarm_alloc.planning.decision.Answer`: ``"good"``, ``"bad"``, ``"skip"``, or
``"lost"`` when the answer never arrived. The interface is one async method, so the station can ask a person
(``cli``, the browser console ``web``) or a model (``sim``) in the same way. Only good and bad reach the
estimator; every answer is stored.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from swarm_alloc.planning.decision import Answer, PlanReview

__all__ = ["Answer", "CliOperator", "Operator", "PlanReview", "SimOperator", "render_review", "review_arrays"]


class Operator(Protocol):
    """Answers the station's questions: ``await rate(review)`` → an :data:`Answer`. ``interactive``: a person,
    who answers while the station keeps flying; otherwise the answer comes at once."""

    name: str
    interactive: bool

    async def rate(self, review: PlanReview) -> Answer: ...


class _RatesPlans(Protocol):
    round: int

    def rate(self, supply: np.ndarray, demand: np.ndarray, plan: np.ndarray) -> bool | None: ...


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


_CHOICES: dict[str, Answer] = {"g": "good", "good": "good", "b": "bad", "bad": "bad", "s": "skip", "skip": "skip"}


class CliOperator:
    """A person at the terminal: the situation, the plan table and its effect (rich), then good / bad / skip.

    ``console`` is a ``rich.console.Console`` (a recording one in tests); ``ask`` reads one line given a prompt
    (``input`` by default) and runs in a worker thread so the event loop keeps serving the fleet meanwhile.
    End of input (EOF) counts as skip.
    """

    name = "cli"
    interactive = True

    def __init__(self, console: Any | None = None, ask: Callable[[str], str] | None = None) -> None:
        if console is None:
            from rich.console import Console

            console = Console()
        self.console = console
        self.ask = ask if ask is not None else input

    async def rate(self, review: PlanReview) -> Answer:
        import asyncio

        self.console.print(render_review(review))
        while True:
            try:
                line = await asyncio.to_thread(self.ask, "rate this plan [g]ood / [b]ad / [s]kip: ")
            except EOFError:
                return "skip"
            answer = _CHOICES.get(line.strip().lower())
            if answer is not None:
                return answer
            self.console.print(f"[red]please answer g, b or s (got {line.strip()!r})[/red]")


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
