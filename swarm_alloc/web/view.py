"""What the console shows, as JSON-ready values built from the station, its link and the mission file.

The map is drawn in local metres around the mission's origin (east, north), by the mission's one geodesy
(:func:`swarm_alloc.mission.local_m`), needing no map tiles.
:func:`mission_layout` is sent once per page load; :class:`ConsoleView` builds the live snapshot (every push)
and keeps the console's own event list (the station's events plus upload retries and signing rejects it
derives from the cycle records and the link's counters).

Per cycle the snapshot tells how its flown plan came about — an experiment (``experiment``, with its
``expected_regret`` under the posterior), the operator's own plan (``corrected_from``: the plan it replaced) —
and the questions about plans *not flown* asked in it, with their answers (:func:`cycle_story`).
Estimates are the decision core's Ĉ (m, n): with the whole decision the estimator itself holds the extended
(m + 1) × (n + 1) matrix.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from swarm_alloc.errors import SwarmAllocError
from swarm_alloc.mission import local_m
from swarm_alloc.station.shell import CycleRecord, StationSnapshot

#: how many recent points of each drone's flown track the map draws
TRAIL_POINTS = 120
#: how many events and ratings a snapshot carries at most
EVENTS_KEPT = 200


def project(origin: Any, lat: float, lon: float) -> tuple[float, float]:
    """(east, north) in m of (lat, lon) degrees relative to ``origin`` (a GeoPoint), to the centimetre."""
    east, north = local_m(origin.lat, origin.lon, lat, lon)
    return round(east, 2), round(north, 2)


def mission_layout(mission: Any) -> dict[str, Any]:
    """The static part of the console: classes with their areas, drones with their homes and capabilities."""
    origin = mission.origin
    return {
        "name": mission.name,
        "description": mission.description,
        "origin": {"lat": origin.lat, "lon": origin.lon},
        "decision_period_s": mission.timing.decision_period_s,
        "classes": [
            {
                "index": i,
                "name": c.name,
                "center": project(origin, c.area.center.lat, c.area.center.lon),
                "radius_m": c.area.radius_m,
            }
            for i, c in enumerate(mission.classes)
        ],
        "drones": [
            {
                "sysid": d.sysid,
                "name": d.name,
                "home": project(origin, d.home.lat, d.home.lon),
                "capabilities": list(d.capabilities),
                "flavor": d.flavor,
            }
            for d in mission.drones
        ],
    }


def _finite(value: Any) -> float | None:
    if value is None:
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def estimator_summary(estimator: Any) -> dict[str, Any]:
    """How sure the estimator is, from what its public API tells (any estimator; more for ``bayes``)."""
    out: dict[str, Any] = {"name": getattr(estimator, "name", "?")}
    observations = getattr(estimator, "observations", None)
    if isinstance(observations, int):
        out["observations"] = observations
    ess = getattr(estimator, "effective_sample_size", None)
    particles = getattr(estimator, "options", {}).get("particles") if hasattr(estimator, "options") else None
    if callable(ess):
        out["effective_sample_size"] = round(float(ess()), 1)
        if isinstance(particles, int) and particles > 0:
            out["particles"] = particles
    rates = getattr(estimator, "error_rates", None)
    if callable(rates):
        type_one, type_two = rates()
        out["type_one"] = round(float(type_one), 4)
        out["type_two"] = round(float(type_two), 4)
    tolerance = getattr(estimator, "tolerance", None)
    if callable(tolerance):
        out["tolerance"] = round(float(tolerance()), 4)
    changes = getattr(estimator, "changes", None)
    if isinstance(changes, list):
        out["changes_detected"] = len(changes)
    return out


def question_summary(question: Any) -> dict[str, Any]:
    """One question about plans not flown, as a cycle's line lists it (a ``QuestionRecord``)."""
    return {
        "kind": question.kind,
        "answer": question.answer,
        "t_asked": round(float(question.t_asked), 2),
        "t_answered": None if question.t_answered is None else round(float(question.t_answered), 2),
        "expected_regret": _finite(question.expected_regret),
        "plans": len(question.plans),
    }


def cycle_story(record: CycleRecord) -> dict[str, Any]:
    """How ``record``'s flown plan came about and what was asked beside it: ``experiment`` (and its
    ``expected_regret``), ``corrected`` (the operator's own plan flew; ``corrected_from`` the plan it replaced),
    ``questions`` (:func:`question_summary` each)."""
    return {
        "experiment": bool(record.experiment),
        "expected_regret": _finite(record.expected_regret),
        "corrected": record.corrected_from is not None,
        "corrected_from": record.corrected_from,
        "questions": [question_summary(q) for q in record.questions],
    }


def earlier_ratings(station: Any) -> list[dict[str, Any]]:
    """The ratings stored by the sessions ``station``'s session resumed (oldest first; none for a fresh one)."""
    store = station.store
    try:
        sessions = [s for s in store.lineage(station.session_id) if s != station.session_id]
    except (AttributeError, LookupError, SwarmAllocError):
        return []
    if not sessions:
        return []
    cycles = {plan.id: plan.cycle for plan in store.plans(sessions)}
    return [
        {"cycle": cycles.get(r.plan_id), "t": round(float(r.t), 2), "answer": r.answer,
         "effect": round(float(r.effect), 3), "units_planned": int(np.asarray(r.flows).sum()), "units_done": None,
         "earlier_session": r.session_id}
        for r in store.ratings(sessions)
    ]


class ConsoleView:
    """Builds the live snapshot of one station (see the module docstring).

    ``station``: a running :class:`~swarm_alloc.station.shell.Station`; ``link``: its link (live telemetry and codec
    counters); ``link_clock``: the link's clock (s; its ``last_heartbeat`` times are on it). :meth:`add_event`
    takes the events the console itself adds (pause, override, …).
    """

    def __init__(self, station: Any, link: Any, link_clock: Callable[[], float] = time.monotonic) -> None:
        self.station = station
        self.link = link
        self.link_clock = link_clock
        self._trails: dict[int, list[tuple[float, float]]] = {}
        self.origin = station.mission.origin
        self.events: list[dict[str, Any]] = []
        self._station_events_seen = 0
        self._retries_seen: set[int] = set()
        self._bad_signatures = 0
        self._bad_packets = 0
        self._directions: list[tuple[int, np.ndarray]] = []
        self._earlier = earlier_ratings(station)

    def estimate(self) -> np.ndarray:
        """Ĉ (m, n) now, as the decision core plans with it."""
        return np.asarray(self.station.core.estimate(), dtype=float)

    def add_event(self, t: float, kind: str, sysid: int | None, detail: dict[str, Any]) -> None:
        self.events.append({"t": round(float(t), 2), "kind": kind, "sysid": sysid, "detail": detail})
        del self.events[:-EVENTS_KEPT]

    # -- the parts ---------------------------------------------------------------------------------------

    def _telemetry(self, sysid: int) -> Any | None:
        try:
            return self.link.telemetry(sysid)
        except (KeyError, AttributeError):
            return None

    def drones(self, s: StationSnapshot) -> list[dict[str, Any]]:
        """Each drone as the link sees it now (the station looks at the fleet only between its own steps)."""
        link_now = self.link_clock()
        out = []
        for drone in self.station.mission.drones:
            track = s.tracks[drone.sysid]
            view = self._telemetry(drone.sysid)
            east = north = alt = None
            if view is not None and view.lat_deg is not None and view.lon_deg is not None:
                east, north = project(self.origin, view.lat_deg, view.lon_deg)
                alt = _finite(view.rel_alt_m)
            elif track.position is not None:
                east, north = project(self.origin, track.position[0], track.position[1])
                alt = _finite(track.position[2])
            trail = self._trails.setdefault(drone.sysid, [])
            if east is not None and north is not None and (not trail or trail[-1] != (east, north)):
                trail.append((east, north))
                del trail[:-TRAIL_POINTS]
            if view is None:
                state, age = "never heard", None
            else:
                age = max(0.0, link_now - float(view.last_heartbeat))
                state = "lost" if track.lost or not view.connected else "ok"
            mission = s.last_missions.get(drone.sysid)
            route: list[tuple[float, float]] = []
            if mission is not None and track.seq_units:
                points = [mission.start, *(u.position for u in mission.units), mission.home]
                route = [project(self.origin, p.lat, p.lon) for p in points]
            battery = view.battery_remaining_pct if view is not None else None
            out.append({
                "sysid": drone.sysid,
                "name": drone.name,
                "east": east,
                "north": north,
                "alt": None if alt is None else round(alt, 1),
                "heading": None if view is None else _finite(view.heading_deg),
                "speed": None if view is None else _finite(view.ground_speed_m_s),
                "battery": _finite(battery if battery is not None else track.battery_pct),
                "low_battery": bool(track.low_battery),
                "armed": bool(view.armed) if view is not None else bool(track.armed),
                "mode": None if view is None else view.mode,
                "link": state,
                "heartbeat_age_s": None if age is None else round(age, 1),
                "mission_seq": None if view is None else view.mission_seq,
                "route": route,
                "trail": list(trail),
            })
        return out

    def units(self, s: StationSnapshot) -> list[dict[str, Any]]:
        out = []
        for unit in s.units.values():
            if unit.appear_s > s.t + 1e-9:
                continue
            east, north = project(self.origin, unit.position.lat, unit.position.lon)
            out.append({"uid": unit.uid, "class": unit.class_index, "east": east, "north": north,
                        "done_by": s.done_by.get(unit.uid)})
        return out

    def demand(self, s: StationSnapshot) -> dict[str, Any]:
        series = s.series
        if not series:
            return {"t": None, "raw": [None] * self.station.m, "smoothed": [None] * self.station.m}
        t, raw, smoothed = series[-1]
        return {"t": round(float(t), 2), "raw": [_finite(v) for v in raw], "smoothed": [_finite(v) for v in smoothed]}

    def plan(self, s: StationSnapshot) -> dict[str, Any] | None:
        """The plan flying now: situation {a, b}, flows X, units done, predicted and observed effect."""
        record = s.current
        if record is None:
            return None
        flows = np.asarray(record.flows, dtype=np.int64)
        done = np.asarray(s.current_done if s.current_done is not None else np.zeros_like(flows), dtype=np.int64)
        estimate = self.estimate()
        return {
            "cycle": record.cycle,
            "t_start": round(record.t_start, 2),
            "trigger": record.trigger,
            "mode": record.mode,
            "supply": list(record.supply),
            "demand": list(record.demand),
            "flows": flows.tolist(),
            "done": done.tolist() if done.shape == flows.shape else np.zeros_like(flows).tolist(),
            "unserved": list(record.unserved),
            "predicted_effect": round(float(record.objective), 3),
            "observed_effect": round(float((estimate * done).sum()), 3) if done.shape == flows.shape else None,
            "units_planned": int(flows.sum()),
            "units_done": int(done.sum()) if done.shape == flows.shape else 0,
            "uploads": record.uploads,
            "lost": list(record.lost),
            **cycle_story(record),
        }

    def ratings(self, s: StationSnapshot) -> list[dict[str, Any]]:
        """The ratings of the sessions this one resumed (from the store), then this session's (``answer`` None:
        still asked)."""
        out = list(self._earlier[-EVENTS_KEPT:])
        for record in s.records[-EVENTS_KEPT:]:
            out.append({
                "cycle": record.cycle,
                "t": None if record.t_end is None else round(record.t_end, 2),
                "answer": record.rating,
                "effect": None if record.effect is None else round(record.effect, 3),
                "units_planned": record.units_planned,
                "units_done": record.units_done,
                **cycle_story(record),
            })
        return out

    def estimator(self, s: StationSnapshot) -> dict[str, Any]:
        """:func:`estimator_summary` plus how far (degrees) the estimate moved at each of the last ratings."""
        estimator = self.station.estimator
        out = estimator_summary(estimator)
        direction = getattr(estimator, "direction", None)
        if callable(direction):
            current = np.asarray(direction(), dtype=float)
            count = len(s.records)
            if not self._directions or self._directions[-1][0] != count:
                self._directions.append((count, current))
                del self._directions[:-50]
            moves = []
            for (_, before), (k, after) in zip(self._directions, self._directions[1:], strict=False):
                cos = float(np.clip(before @ after / (np.linalg.norm(before) * np.linalg.norm(after) or 1.0), -1, 1))
                moves.append({"ratings": k, "moved_deg": round(math.degrees(math.acos(cos)), 3)})
            out["moves"] = moves[-20:]
        out["matrix"] = np.round(self.estimate(), 3).tolist()
        return out

    def _collect_events(self, s: StationSnapshot) -> None:
        now = s.t
        for event in s.events[self._station_events_seen:]:
            self.add_event(event["t"], event["kind"], event.get("sysid"), dict(event.get("detail", {})))
        self._station_events_seen = len(s.events)
        records: Sequence[CycleRecord | None] = [*s.records[-3:], s.current]
        for record in records:
            if record is None or record.cycle in self._retries_seen or not record.uploads:
                continue
            self._retries_seen.add(record.cycle)
            for upload in record.uploads:
                if upload.get("attempts", 1) > 1 or upload.get("resent", 0):
                    self.add_event(record.t_start, "upload_retried", upload["sysid"],
                                   {"attempts": upload.get("attempts"), "resent": upload.get("resent"),
                                    "ok": upload.get("ok")})
        stats: Callable[[], Any] | None = getattr(self.link, "stats", None)
        if callable(stats):
            counters = stats()
            if counters.bad_signatures > self._bad_signatures:
                self.add_event(now, "signing_rejects", None,
                               {"new": counters.bad_signatures - self._bad_signatures,
                                "total": counters.bad_signatures})
                self._bad_signatures = counters.bad_signatures
            if counters.bad_packets > self._bad_packets:
                self.add_event(now, "malformed_packets", None,
                               {"new": counters.bad_packets - self._bad_packets, "total": counters.bad_packets})
                self._bad_packets = counters.bad_packets

    def snapshot(self) -> dict[str, Any]:
        """Everything live, JSON-ready, from the station's published snapshot."""
        s = self.station.snapshot()
        self._collect_events(s)
        return {
            "t": round(s.t, 2),
            "cycle": s.cycle,
            "drones": self.drones(s),
            "units": self.units(s),
            "demand": self.demand(s),
            "plan": self.plan(s),
            "ratings": self.ratings(s),
            "asked": list(s.pending),
            "estimator": self.estimator(s),
            "events": self.events[-EVENTS_KEPT:],
        }
