"""The operator interface of the ground station, and its ``sim`` and ``cli`` operators.

An operator is shown a :class:`PlanReview` — the situation {a, b}, the plan X, its effect L(X) — and answers
``"good"``, ``"bad"`` or ``"skip"``, or ``None`` when the answer never arrived (a lost rating). The interface is
one async method, so the station can wait for a person (``cli``), a model (``sim``) or, later, a browser
(``web``) in the same way::

    class Operator(Protocol):
        name: str
        async def rate(self, review: PlanReview) -> Answer | None: ...

``Answer`` is ``Literal["good", "bad", "skip"]``. Only good and bad reach the estimator; skip is stored.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

#: what an operator may answer
Answer = Literal["good", "bad", "skip"]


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


class Operator(Protocol):
    """Rates plans: ``await rate(review)`` → ``"good"`` / ``"bad"`` / ``"skip"``, or None if the answer was lost."""

    name: str

    async def rate(self, review: PlanReview) -> Answer | None: ...


class _RatesPlans(Protocol):
    def rate(self, supply: np.ndarray, demand: np.ndarray, plan: np.ndarray) -> bool | None: ...


class SimOperator:
    """The mission file's simulated operator behind the async interface.

    Wraps anything with ``rate(supply, demand, plan) -> bool | None`` (``swarm_alloc.SimulatedOperator``):
    True → good, False → bad, None → the rating was lost on the way.
    """

    name = "sim"

    def __init__(self, model: _RatesPlans) -> None:
        self.model = model

    async def rate(self, review: PlanReview) -> Answer | None:
        verdict = self.model.rate(review.supply, review.demand, review.flows)
        if verdict is None:
            return None
        return "good" if verdict else "bad"


_CHOICES: dict[str, Answer] = {"g": "good", "good": "good", "b": "bad", "bad": "bad", "s": "skip", "skip": "skip"}


class CliOperator:
    """A person at the terminal: the situation, the plan table and its effect (rich), then good / bad / skip.

    ``console`` is a ``rich.console.Console`` (a recording one in tests); ``ask`` reads one line given a prompt
    (``input`` by default) and runs in a worker thread so the event loop keeps serving the fleet meanwhile.
    End of input (EOF) counts as skip.
    """

    name = "cli"

    def __init__(self, console: Any | None = None, ask: Callable[[str], str] | None = None) -> None:
        if console is None:
            from rich.console import Console

            console = Console()
        self.console = console
        self.ask = ask if ask is not None else input

    async def rate(self, review: PlanReview) -> Answer | None:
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
