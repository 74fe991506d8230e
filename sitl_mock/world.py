"""Work units and the true demand they make: open units of class k are the truth of class k.

A unit is open from its appearance time until a vehicle completes it: airborne, within the unit's radius
(horizontally) for ``hold_s`` seconds without interruption. Positions are metres north/east of a reference
point; the check is vectorized over vehicles × units (numpy) once per physics step.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sitl_mock.geo import local_m
from sitl_mock.scenario import WorkUnit


@dataclass(frozen=True)
class Completion:
    """Unit ``unit`` (index in the scenario) of class ``task_class`` was completed by ``sysid`` at ``t_s``."""

    unit: int
    task_class: int
    sysid: int
    t_s: float


class WorkField:
    """The units of a scenario, their state, and the per-class truth over time."""

    def __init__(self, units: Sequence[WorkUnit], classes: int, sysids: Sequence[int],
                 radii_m: Sequence[float], origin: tuple[float, float]) -> None:
        """``radii_m[v]`` is vehicle v's acceptance radius (used for units without their own radius)."""
        self.units = tuple(units)
        self.classes = classes
        self.sysids = tuple(sysids)
        self.origin = origin
        n_units = len(self.units)
        self.pos = np.zeros((n_units, 2))
        for i, unit in enumerate(self.units):
            self.pos[i] = local_m(origin[0], origin[1], unit.lat, unit.lon)
        self.task_class = np.array([u.task_class for u in self.units], dtype=np.int64)
        self.appear = np.array([u.appear_s for u in self.units], dtype=float)
        self.hold = np.array([u.hold_s for u in self.units], dtype=float)
        unit_radius = np.array([math.nan if u.radius_m is None else u.radius_m for u in self.units], dtype=float)
        vehicle_radius = np.asarray(radii_m, dtype=float)[:, None]
        # radius[v, u]: the unit's own radius, or vehicle v's acceptance radius
        self.radius = np.where(np.isnan(unit_radius)[None, :], vehicle_radius, unit_radius[None, :])
        self.done = np.zeros(n_units, dtype=bool)
        self.done_at = np.full(n_units, math.nan)
        self.done_by = np.zeros(n_units, dtype=np.int64)
        self.dwell = np.zeros((len(self.sysids), n_units))
        self.completions: list[Completion] = []
        self.history: list[tuple[float, tuple[int, ...]]] = []
        self._last_truth: tuple[int, ...] | None = None
        #: the truth changes only when a unit appears or is completed: (units appeared, completions) at the last
        #: record, and the appearance times in order
        self._last_key: tuple[int, int] | None = None
        self._appear_sorted = sorted(float(a) for a in self.appear)
        self._hold_due = self.hold - 1e-9
        #: units a vehicle completes without dwelling (hold 0)
        self._instant = self._hold_due <= 0.0
        self._dwelling = False
        self._open_key: tuple[int, int] | None = None
        self._open = (np.zeros(0, dtype=np.int64), self.pos[:0], self.radius[:, :0], self._hold_due[:0],
                      self._instant[:0])

    def _changes(self, t: float) -> tuple[int, int]:
        """(units appeared by ``t``, completions so far): the open units change only when this does."""
        return bisect.bisect_right(self._appear_sorted, t + 1e-9), len(self.completions)

    def _open_units(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The open units at ``t`` (indices, ascending), with their positions (U', 2), radii (V, U'), holds and
        whether they need none — computed again only when a unit has appeared or been completed since."""
        key = self._changes(t)
        if key != self._open_key:
            cols = np.flatnonzero(self.open_mask(t))
            self._open_key = key
            self._open = (cols, self.pos[cols], self.radius[:, cols], self._hold_due[cols], self._instant[cols])
        return self._open

    def open_mask(self, t: float) -> np.ndarray:
        return (self.appear <= t + 1e-9) & ~self.done

    def truth(self, t: float) -> np.ndarray:
        """Open units per class at virtual time ``t``, shape (classes,), int."""
        return np.bincount(self.task_class[self.open_mask(t)], minlength=self.classes)[: self.classes]

    def truth_near(self, t: float, north: float, east: float, range_m: float) -> np.ndarray:
        """Open units per class within ``range_m`` of (north, east), shape (classes,)."""
        if math.isinf(range_m):
            return self.truth(t)
        mask = self.open_mask(t)
        near = np.hypot(self.pos[:, 0] - north, self.pos[:, 1] - east) <= range_m
        return np.bincount(self.task_class[mask & near], minlength=self.classes)[: self.classes]

    def record(self, t: float) -> None:
        """Append the truth to the history if it changed."""
        key = self._changes(t)
        if key == self._last_key:
            return
        self._last_key = key
        truth = tuple(int(x) for x in self.truth(t))
        if truth != self._last_truth:
            self.history.append((t, truth))
            self._last_truth = truth

    def step(self, t: float, dt: float, positions: np.ndarray, airborne: np.ndarray) -> list[Completion]:
        """Accumulate dwell over [t, t+dt); ``positions`` (V, 2) north/east m, ``airborne`` (V,) bool.

        Returns the units completed in this step (in unit order; a unit goes to the vehicle that dwelt longest,
        the lowest index on ties).
        """
        if not self.units:
            return []
        cols, pos, radius, hold_due, instant = self._open_units(t)  # only open units can be dwelt in
        inside = None
        if airborne.any() and cols.size:
            distance = np.hypot(positions[:, None, 0] - pos[None, :, 0], positions[:, None, 1] - pos[None, :, 1])
            inside = (distance <= radius) & airborne[:, None]
        if inside is not None and inside.any():
            dwell = np.where(inside, self.dwell[:, cols] + dt, 0.0)
            self.dwell[:, cols] = dwell  # (the other units' dwell is 0: never open yet, or reset when done)
            self._dwelling = True
            finished = cols[(dwell >= hold_due[None, :]).any(axis=0)]
        else:  # nobody dwells: every dwell is 0, and only units without a hold finish
            if self._dwelling:
                self.dwell = np.zeros_like(self.dwell)
                self._dwelling = False
            finished = cols[instant]
        out = []
        for unit in finished:
            vehicle = int(np.argmax(self.dwell[:, unit]))
            self.done[unit] = True
            self.done_at[unit] = t + dt
            self.done_by[unit] = self.sysids[vehicle]
            self.dwell[:, unit] = 0.0
            completion = Completion(int(unit), int(self.task_class[unit]), self.sysids[vehicle], t + dt)
            self.completions.append(completion)
            out.append(completion)
        return out
