"""Preset models in the station: the models earlier sessions learned, kept, offered and switched to in the open.

The store keeps each session's learned matrix per operator and mission (:meth:`Store.save_model`, every
:data:`SAVE_EVERY` answers and at the end). A new session scores them against its answers
(:class:`~swarm_alloc.learning.presets.PresetBank`): when its first answers fit one best, or later answers say the
operator is back to an earlier preference, the station switches — a fresh estimator with the preset as its prior,
the answers the evidence came from replayed into it — and says so in the log and as a ``preset_switch`` event
the console shows. Never silently.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from swarm_alloc.learning.estimators import make_estimator
from swarm_alloc.learning.presets import Comparison, Observation, Preset, PresetBank, PresetSwitch, Rating, replay
from swarm_alloc.planning.decision import DecisionCore
from swarm_alloc.planning.whole_decision import WholeDecision, extend_matrix
from swarm_alloc.station.store import Store
from swarm_alloc.station.stored_models import ModelRecord

#: answers between two periodic saves of the learned model
SAVE_EVERY = 10


class PresetKeeper:
    """Keeps, offers and switches preset models for one session (module docstring).

    ``operator``: whose models (the operator's name); ``kept``: the models to offer (default: the store's for this
    operator and mission, most recent first); ``options``: the mission's estimator options; ``seed``: seeds the
    fresh estimators a switch builds; ``log`` / ``event(t, kind, detail)``: how the switch is shown.
    """

    def __init__(self, store: Store, session_id: int, *, operator: str, mission: str, core: DecisionCore,
                 options: dict[str, Any], seed: int, log: Callable[[str], None],
                 event: Callable[[float, str, dict[str, Any]], None],
                 kept: Sequence[ModelRecord] | None = None) -> None:
        self.store = store
        self.session_id = session_id
        self.operator = operator
        self.core = core
        self.options = options
        self.seed = seed
        self.log = log
        self.event = event
        records = store.models(operator, mission, shape=(core.m, core.n)) if kept is None else [
            r for r in kept if (r.m, r.n) == (core.m, core.n)]
        self.bank = PresetBank([Preset.of(r) for r in records], whole_decision=core.whole_decision)
        self.answers: list[Observation] = []
        self.since: int | None = None
        self.switches = 0
        self._saved_at = 0

    @property
    def presets(self) -> int:
        """How many presets the session may switch to."""
        return len(self.bank.presets)

    def rating(self, supply: Any, demand: Any, plan: Any, good: bool, estimate: Any, t: float) -> None:
        """A good / bad answer about plan X (m, n) for {a, b}, made with ``estimate`` (m, n)."""
        self._add(t, Rating(np.asarray(supply), np.asarray(demand), np.asarray(plan), bool(good),
                            estimate=np.asarray(estimate)))

    def comparison(self, supply: Any, demand: Any, preferred: Any, other: Any, estimate: Any, t: float) -> None:
        """The operator preferred ``preferred`` to ``other`` for {a, b}."""
        self._add(t, Comparison(np.asarray(supply), np.asarray(demand), np.asarray(preferred), np.asarray(other),
                                estimate=np.asarray(estimate)))

    def correction(self, supply: Any, demand: Any, shown: Any, corrected: Any, estimate: Any, t: float) -> None:
        """The operator replaced ``shown`` with their own ``corrected``: a good rating of it, and a comparison."""
        self.rating(supply, demand, corrected, True, estimate, t)
        self.comparison(supply, demand, corrected, shown, estimate, t)

    def _add(self, t: float, answer: Observation) -> None:
        self.answers.append(answer)
        if len(self.answers) - self._saved_at >= SAVE_EVERY:
            self.save(t)
        if self.bank.presets:
            switch = self.bank.check(self.answers, live=self.core.estimate(), since=self.since)
            if switch is not None:
                self._switch(switch, t)

    def _switch(self, switch: PresetSwitch, t: float) -> None:
        inner = self.core.estimator
        prior = np.asarray(switch.preset.matrix, dtype=np.float64)
        self.switches += 1
        fresh = make_estimator(inner.name, inner.m, inner.n,
                               prior=extend_matrix(prior) if self.core.whole_decision else prior,
                               seed=int(np.random.default_rng([self.seed, 7, self.switches]).integers(2**31)),
                               **self.options)
        replay(WholeDecision(fresh) if self.core.whole_decision else fresh, switch.answers_in(self.answers))
        self.core.swap(fresh)
        self.since = len(self.answers)
        self.log(f"t={t:7.1f} s  {switch.message}")
        self.event(t, "preset_switch", {"model": switch.preset.key, "label": switch.preset.label,
                                        "reason": switch.reason, "evidence_nats": switch.evidence_nats,
                                        "message": switch.message})

    def save(self, t: float, *, final: bool = False) -> None:
        """Keep the estimate that plans now as this session's model (periodic, or ``final``)."""
        if not self.answers:
            return
        self._saved_at = len(self.answers)
        self.store.save_model(self.session_id, operator=self.operator, matrix=self.core.estimate(),
                              answers=len(self.answers), t=t, final=final)
