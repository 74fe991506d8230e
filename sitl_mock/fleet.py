"""The simulated fleet without I/O: autopilots, work units, sensed demand and a virtual clock in fixed steps.

Virtual time is ``steps × dt`` exactly. Reaching a time t emits the telemetry due at t; :meth:`Fleet.start`
reaches t = 0, every :meth:`Fleet.step` integrates ``dt`` and reaches the next t. So a span (t0, t1] of virtual
time produces the same messages however fast or slowly it is stepped.

**Lockstep** (``FleetOptions.lockstep``): virtual time stands still until a ground station sends COMMAND_LONG
(or COMMAND_INT) ``MAV_CMD_USER_1`` (31010) with ``param1`` = virtual seconds to advance (> 0, ≤ 86400), to one
vehicle (``target_system`` = its sysid) or to all (0). The whole fleet steps together through that span (as fast
as the CPU allows, emitting exactly the telemetry that falls due in it); then each addressed live vehicle answers
COMMAND_ACK (command 31010, MAV_RESULT_ACCEPTED). Spans accumulate exactly: the fleet stands at
``floor(Σ param1 / dt)`` steps. Copies of one request (a broadcast that reaches every vehicle's socket, or a
duplicated datagram: same sender, packet sequence number, confirmation, param1 and param2) advance once.
Retransmissions: give ``param2`` = a request id (a positive integer, new for each request; a lossy link needs
it): a request whose id equals the sender's last executed id is only acknowledged again, and every ACK echoes
the id in ``result_param2``. Without an id, a request with ``confirmation`` > 0 and the same sender and param1
as the last advance is taken for a retransmission of it. Without lockstep the command is refused
(MAV_RESULT_DENIED). Mission-protocol messages and all other commands are answered at once in every mode.
A ground station that needs heartbeats while time stands still can ask for ``--keepalive-s`` (wall-clock
heartbeats outside the fault model and the summary). A span's telemetry leaves in one burst (about 12 messages
per vehicle and virtual second at the default rates): a receiver with a small socket buffer loses part of a long
span, so advance a few seconds at a time or enlarge its SO_RCVBUF.
The advance and its ACK are simulation control, not radio: never lost, duplicated or reordered, and never
ahead of a packet a vehicle's socket has received or its link still holds (delay): every vehicle's socket is
read and its held packets are released at once, just before it; blackouts and dead vehicles still silence them.

**Barrier**: ``MAV_CMD_USER_2`` (31011), simulation control like the advance: no time passes, and its ACK
(ACCEPTED in lockstep, DENIED otherwise) comes after the answers to everything the ground station sent before
it — so a ground station knows when the fleet has nothing more to say.

**Virtual timers** (``FleetOptions.virtual_timers``, lockstep only): what the vehicles and the links time by the
wall clock otherwise — mission-protocol re-requests and repeated final ACKs, the fault model's delays and holds,
the ArduPilot readiness delay — runs on virtual time instead. Then nothing the fleet does depends on wall-clock
pacing: every packet a faulty link lets through (whatever its delay, 0 included) is held until the next advance
or barrier (those of t = 0 leave at once), which releases them in order of their virtual release times, each
vehicle's in one datagram; a vehicle waiting for an upload item re-requests it when the advance it steps through
reaches that time.

**Sensed demand**: every ``1 / sensors.rate_hz`` virtual s each live vehicle sends, for each class k it senses,
NAMED_VALUE_FLOAT ``name = f"demand.{k}"`` (k ≤ 999 fits the 10 characters), ``value`` = the open units of class
k (within its sensing range) + N(0, noise_sigma²) — unless the report drops out (probability ``dropout``) or its
sensor has failed. A completed work unit is announced by the completing vehicle as STATUSTEXT
``"unit U class K done"``.

**Determinism**: every random stream is its own numpy Generator seeded from (seed, sysid, stream): sensor noise
here, link faults per vehicle and direction in :mod:`sitl_mock.link_faults`. The same seed, scenario and sequence
of requests give the same behaviour and the same :meth:`Fleet.summary` (the runner adds link counters, and a
``"wall"`` section that depends on wall-clock pacing and is excluded from that promise).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Autopilot, statustext
from sitl_mock.flavors import FLAVORS
from sitl_mock.geo import local_m, local_m_many
from sitl_mock.scenario import Scenario
from sitl_mock.world import WorkField

#: MAV_CMD_USER_1: the lockstep "advance virtual time" request
MAV_CMD_ADVANCE = 31010
#: MAV_CMD_USER_2: the lockstep barrier ("answer all I sent, then acknowledge this"; no time passes)
MAV_CMD_SYNC = 31011
#: the longest span one advance request may ask for, virtual s
MAX_ADVANCE_S = 86_400.0
#: random stream ids (third element of each Generator's seed)
STREAM_SENSOR = 1
#: components a vehicle answers for: broadcast, the autopilot, the legacy mission planner id
OWN_COMPONENTS = frozenset({0, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_COMP_ID_MISSIONPLANNER})

Out = tuple[int, Any]  # (sysid of the sending vehicle, message)


@dataclass(frozen=True)
class FleetOptions:
    """How the fleet runs (beside its scenario)."""

    lockstep: bool = False
    position_rate_hz: float = 5.0
    ardupilot_ready_s: float = 3.0
    mission_capacity: int | None = None
    #: lockstep: mission-protocol timers and link fault delays on virtual time (module docstring)
    virtual_timers: bool = False
    #: telemetry streams (message ids) that start switched off (``sitl_mock.telemetry``)
    streams_off: frozenset[int] = frozenset()


class Fleet:
    """Autopilots + work field + virtual clock; no sockets, no wall clock of its own (wall times are passed in)."""

    def __init__(self, scenario: Scenario, options: FleetOptions = FleetOptions(), *, wall_start: float = 0.0) -> None:
        self.scenario = scenario
        self.options = options
        self.flavor = FLAVORS[scenario.flavor]
        capacity = None
        if options.mission_capacity is not None:
            capacity = {0: options.mission_capacity, 1: 128, 2: 32}
        self.autopilots: dict[int, Autopilot] = {}
        for spec in scenario.vehicles:
            self.autopilots[spec.sysid] = Autopilot(
                spec, self.flavor, position_rate_hz=options.position_rate_hz,
                ready_at=wall_start + options.ardupilot_ready_s, capacity=capacity, streams_off=options.streams_off)
        self.sysids = tuple(self.autopilots)
        first = scenario.vehicles[0]
        self.origin = (first.home_lat, first.home_lon)
        self.world = WorkField(scenario.units, scenario.classes, self.sysids,
                               [v.acceptance_radius_m for v in scenario.vehicles], self.origin)
        self.sensor_rng = {s: np.random.default_rng([scenario.seed, s, STREAM_SENSOR]) for s in self.sysids}
        self.sensing = {v.sysid: scenario.sensing_of(v) for v in scenario.vehicles}
        self.sense_interval = 1.0 / scenario.sensors.rate_hz
        self.next_sense = 0.0
        self.deaths = sorted((d.at_s, d.sysid) for d in scenario.faults.deaths)
        self.steps = 0
        self.started = False
        self.advance_requested_s = 0.0
        self.advances = 0
        self.demand_reports = 0
        self.demand_dropouts = 0
        self.blackout_dropped = dict.fromkeys(self.sysids, 0)
        self._recent_advances: deque[tuple[int, int, int, int, float, float]] = deque(maxlen=64)
        self._last_advance: tuple[int, int, float] | None = None
        self._last_request_id: dict[tuple[int, int], float] = {}

    # ------------------------------------------------------------------------------------------------ time

    @property
    def dt(self) -> float:
        return self.scenario.dt

    @property
    def t(self) -> float:
        """Virtual time, s."""
        return self.steps * self.scenario.dt

    def alive(self, sysid: int) -> bool:
        return not self.autopilots[sysid].vehicle.dead

    def link_up(self, sysid: int) -> bool:
        """False while a blackout covers ``sysid`` at the current virtual time."""
        t = self.t
        for blackout in self.scenario.faults.blackouts:
            if blackout.start_s <= t < blackout.end_s and (not blackout.sysids or sysid in blackout.sysids):
                return False
        return True

    def start(self) -> list[Out]:
        """Reach t = 0: the telemetry due at 0."""
        self.started = True
        self.world.record(0.0)
        return self._through_link(self._reach())

    def step(self) -> list[Out]:
        """Integrate one ``dt`` for every vehicle and reach the next virtual time."""
        dt, t0 = self.scenario.dt, self.t
        out: list[Out] = []
        autopilots = self.autopilots
        for sysid, autopilot in autopilots.items():
            events = autopilot.vehicle.step(dt)
            if events:
                out.extend((sysid, m) for m in autopilot.event_messages(events, t0 + dt))
        if self.world.units:
            out.extend(self._work(t0, dt))
        self.steps += 1
        out.extend(self._reach())
        return self._through_link(out)

    def _through_link(self, out: list[Out]) -> list[Out]:
        """Drop what vehicles under a blackout emit at the current virtual time (counted per vehicle)."""
        blackouts = self.scenario.faults.blackouts
        if not blackouts or not out:
            return out
        down = {s for s in self.sysids if not self.link_up(s)}
        if not down:
            return out
        kept = []
        for sysid, message in out:
            if sysid in down:
                self.blackout_dropped[sysid] += 1
            else:
                kept.append((sysid, message))
        return kept

    def _work(self, t0: float, dt: float) -> list[Out]:
        vehicles = [a.vehicle for a in self.autopilots.values()]
        airborne = np.array([not v.landed and not v.dead for v in vehicles])
        positions = local_m_many(self.origin, [v.lat for v in vehicles], [v.lon for v in vehicles])
        out: list[Out] = []
        for done in self.world.step(t0, dt, positions, airborne):
            text = f"unit {done.unit} class {done.task_class} done"
            out.append((done.sysid, statustext(mavlink.MAV_SEVERITY_INFO, text)))
        return out

    def _reach(self) -> list[Out]:
        """The telemetry due at the current virtual time, each vehicle's sensed demand (when due) right after
        its own telemetry: a vehicle's messages of one instant are consecutive, so they leave in one datagram."""
        t = self.t
        out: list[Out] = []
        while self.deaths and self.deaths[0][0] <= t + 1e-9:
            _, sysid = self.deaths.pop(0)
            self.autopilots[sysid].vehicle.kill()
        self.world.record(t)
        sensing = t + 1e-9 >= self.next_sense
        time_ms = round(t * 1000) & 0xFFFFFFFF
        for sysid, autopilot in self.autopilots.items():
            if autopilot.vehicle.dead:
                continue
            for message in autopilot.telemetry_due(t):
                out.append((sysid, message))
            if sensing:
                out.extend(self._sense(sysid, autopilot, t, time_ms))
        if sensing:
            self.next_sense += self.sense_interval
            if self.next_sense + 1e-9 <= t:
                self.next_sense = t + self.sense_interval
        return out

    def _sense(self, sysid: int, autopilot: Autopilot, t: float, time_ms: int) -> list[Out]:
        """One live vehicle's demand readings at ``t`` (module docstring)."""
        classes = self.sensing[sysid]
        if not classes:
            return []
        sensors = self.scenario.sensors
        failures = self.scenario.faults.sensor_failures
        vehicle = autopilot.vehicle
        out: list[Out] = []
        rng = self.sensor_rng[sysid]
        # two draws per class, whatever happens, so every stream stays aligned
        drops = rng.random(len(classes))
        noise = rng.normal(0.0, 1.0, len(classes))
        north, east = local_m(self.origin[0], self.origin[1], vehicle.lat, vehicle.lon)
        truth = self.world.truth_near(t, north, east, vehicle.spec.sensing_range_m)
        for i, k in enumerate(classes):
            if any(f.sysid == sysid and f.at_s <= t < f.until_s and f.task_class in (None, k) for f in failures):
                continue
            if drops[i] < sensors.dropout:
                self.demand_dropouts += 1
                continue
            value = float(truth[k]) + sensors.noise_sigma * float(noise[i])
            self.demand_reports += 1
            out.append((sysid, mavlink.MAVLink_named_value_float_message(time_ms, f"demand.{k}".encode(), value)))
        return out

    def advance(self, seconds: float) -> list[Out]:
        """Lockstep: step through ``seconds`` more of virtual time (accumulated exactly over requests)."""
        self.advance_requested_s += seconds
        target = math.floor(self.advance_requested_s / self.scenario.dt + 1e-6)
        out: list[Out] = []
        deadline = self.deadline() if self.options.virtual_timers else None
        while self.steps < target:
            out.extend(self.step())
            if deadline is not None and deadline <= self.t + 1e-9:  # only receiving or polling changes it
                out.extend(self.poll(self.t))
                deadline = self.deadline()
        self.advances += 1
        return out

    # ------------------------------------------------------------------------------------------------ inbound

    def recipients(self, msg: Any, via: int | None) -> list[int]:
        """The live vehicles a message is for: by target_system (0: all, or the receiving vehicle ``via``)."""
        target = getattr(msg, "target_system", None)
        if target is None or getattr(msg, "target_component", 0) not in OWN_COMPONENTS:
            return []
        if target == 0:
            candidates = [via] if via is not None else list(self.sysids)
        elif target in self.autopilots and via in (None, target):
            candidates = [target]
        else:
            return []
        return [s for s in candidates if s is not None and self.alive(s)]

    def receive(self, msg: Any, via: int | None, wall_now: float) -> list[Out]:
        """Answer one decoded message; ``via`` is the vehicle whose socket received it (None: a shared socket)."""
        recipients = self.recipients(msg, via)
        if not recipients:
            return []
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT") and msg.command == MAV_CMD_ADVANCE:
            return self._advance_request(msg, recipients, via)
        if kind in ("COMMAND_LONG", "COMMAND_INT") and msg.command == MAV_CMD_SYNC:
            result = mavlink.MAV_RESULT_ACCEPTED if self.options.lockstep else mavlink.MAV_RESULT_DENIED
            return self._through_link([(s, mavlink.MAVLink_command_ack_message(
                MAV_CMD_SYNC, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())) for s in recipients])
        out: list[Out] = []
        t = self.t
        for sysid in recipients:
            autopilot = self.autopilots[sysid]
            if kind != "TIMESYNC":
                autopilot.link.received += 1
            out.extend((sysid, m) for m in autopilot.receive(msg, wall_now, t))
        return self._through_link(out)

    def _advance_request(self, msg: Any, recipients: list[int], via: int | None) -> list[Out]:
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        confirmation = getattr(msg, "confirmation", 0)
        seconds = float(msg.param1)
        if msg.target_system == 0:
            recipients = [s for s in self.sysids if self.alive(s)]
        key = (src, comp, msg.get_seq(), confirmation, seconds, float(msg.param2))
        if key in self._recent_advances:
            return []
        self._recent_advances.append(key)

        request_id = float(msg.param2)
        echo = round(request_id) if 0 < request_id < 2**31 else 0

        def acks(result: int) -> list[Out]:
            return [(s, mavlink.MAVLink_command_ack_message(MAV_CMD_ADVANCE, result, 0, echo, src, comp))
                    for s in recipients]

        if not self.options.lockstep or not 0 < seconds <= MAX_ADVANCE_S:
            return self._through_link(acks(mavlink.MAV_RESULT_DENIED))
        out: list[Out] = []
        if request_id > 0:
            repeat = self._last_request_id.get((src, comp)) == request_id
        else:
            repeat = confirmation > 0 and self._last_advance == (src, comp, seconds)
        if not repeat:
            out = self.advance(seconds)
            self._last_advance = (src, comp, seconds)
            if request_id > 0:
                self._last_request_id[(src, comp)] = request_id
        return out + self._through_link(acks(mavlink.MAV_RESULT_ACCEPTED))

    def poll(self, wall_now: float) -> list[Out]:
        """Mission-protocol re-requests, repeated final ACKs and timeouts due at ``wall_now`` (wall-paced output)."""
        t = self.t
        out: list[Out] = []
        for sysid, autopilot in self.autopilots.items():
            if autopilot.server.deadline() is not None and not autopilot.vehicle.dead:
                out.extend((sysid, m) for m in autopilot.poll(wall_now, t))
        return self._through_link(out)

    def deadline(self) -> float | None:
        """The earliest wall time :meth:`poll` has work, or None."""
        times = [d for a in self.autopilots.values() if (d := a.server.deadline()) is not None]
        return min(times) if times else None

    # ------------------------------------------------------------------------------------------------ summary

    def summary(self) -> dict[str, Any]:
        """What happened, as plain JSON-able data (no wall-clock values: identical for identical runs)."""
        world = self.world
        units = []
        for i, unit in enumerate(self.scenario.units):
            done = bool(world.done[i])
            units.append({"index": i, "class": unit.task_class, "lat": unit.lat, "lon": unit.lon,
                          "appear_s": unit.appear_s, "hold_s": unit.hold_s,
                          "done_s": float(world.done_at[i]) if done else None,
                          "done_by": int(world.done_by[i]) if done else None})
        vehicles = []
        for sysid, autopilot in self.autopilots.items():
            v = autopilot.vehicle
            vehicles.append({
                "sysid": sysid, "lat": v.lat, "lon": v.lon, "alt": v.alt, "mode": v.mode.value, "armed": v.armed,
                "landed": v.landed, "dead": v.dead, "battery_remaining": v.battery_fraction,
                "energy_wh": v.energy_wh, "distance_m": v.distance_m, "airborne_s": v.airborne_s,
                "mission_items": len(v.mission), "mission_current": v.current, "mission_state": v.mission_state,
                "items_reached": [[t, seq] for t, seq in autopilot.reached],
                "units_done": [c.unit for c in world.completions if c.sysid == sysid],
                "received": autopilot.link.received, "commands": autopilot.commands,
                "blackout_dropped": self.blackout_dropped[sysid],
                "uploads": autopilot.server.counters.uploads, "downloads": autopilot.server.counters.downloads,
            })
        return {
            "format": "sitl_mock.summary/1",
            "seed": self.scenario.seed, "dt": self.scenario.dt, "flavor": self.scenario.flavor,
            "classes": self.scenario.classes, "virtual_time_s": self.t, "steps": self.steps,
            "lockstep": self.options.lockstep, "advances": self.advances,
            "truth": [{"t": t, "demand": list(d)} for t, d in world.history],
            "units": units,
            "vehicles": vehicles,
            "counters": {"demand_reports": self.demand_reports, "demand_dropouts": self.demand_dropouts,
                         "units_done": len(world.completions)},
        }
