"""Why nothing can be planned: per class and per drone, in words the operator can act on.

When a situation {a, b} gives the transportation problem nothing to move (Σa = 0, Σb = 0, or no drone with
room can do any class with work), :func:`why_nothing` says why: each class with no work — never sensed and
no open site of the mission's, sensed as empty, or work no drone that has room can do — and each drone's
reason for its b_j (the situation's: lost, busy, not ready and the vehicle's own reason, no battery data, low
battery, reserve, no work it can do). None when something can be planned.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from swarm_alloc.mission import Mission
from swarm_alloc.planning.situation import Situation


@dataclass(frozen=True)
class Blockers:
    """Why nothing can be planned: ``classes`` name → reason, ``drones`` sysid → reason."""

    classes: dict[str, str]
    drones: dict[int, str]

    def line(self) -> str:
        """One line for the log."""
        classes = "; ".join(f"{name}: {why}" for name, why in self.classes.items())
        drones = "; ".join(f"{sysid}: {why}" for sysid, why in self.drones.items())
        return f"nothing can be planned — classes {classes} — drones {drones}"


def why_nothing(mission: Mission, situation: Situation, sensed: Sequence[bool]) -> Blockers | None:
    """The reasons nothing can be planned in ``situation`` (module docstring); ``sensed`` (m,) whether each
    class was ever sensed. None when the TP has something to move."""
    a, b = situation.supply, situation.demand
    capable = np.array([[i in d.capabilities for d in mission.drones] for i in range(mission.m)], dtype=bool)
    movable = capable & (a[:, None] > 0) & (b[None, :] > 0)
    if movable.any():
        return None
    classes: dict[str, str] = {}
    for i, spec in enumerate(mission.classes):
        if a[i] > 0:
            room = [d.sysid for j, d in enumerate(mission.drones) if capable[i, j]]
            classes[spec.name] = f"{int(a[i])} units, no drone that can do them has room" if room else (
                f"{int(a[i])} units, no drone can do them")
        elif sensed[i]:
            classes[spec.name] = "no demand (sensed: nothing open)"
        else:
            classes[spec.name] = "no demand (never sensed, no open site)"
    drones = {sysid: why for sysid, why in zip(situation.sysids, situation.reasons, strict=True)}
    return Blockers(classes, drones)


__all__ = ["Blockers", "why_nothing"]
