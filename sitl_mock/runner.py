"""The fleet on real UDP sockets: one socket per vehicle (or one shared), a paced or lockstep virtual clock,
seeded link faults, MAVLink 2 signing, a status line, a summary file.

Each vehicle sends to the ground station address (``gcs``) and to every peer it has heard from (so a ground
station may also connect *to* a vehicle's port, as MAVSDK's ``udpout://`` does). Virtual time is paced at
``speedup`` × wall time (a fleet that cannot keep up falls behind and says so in the status line: ``lag``),
or stands still until advanced (lockstep, see :mod:`sitl_mock.fleet`). Malformed datagrams are counted and
dropped; with a signing key, unsigned and wrongly signed packets are counted and dropped, and every packet
sent is signed.

A fleet started by a station ends when its station does, however that one ended (``kill -9`` included):
given a ``lifeline`` (the read end of a pipe whose write end only the station holds, e.g. the fleet's stdin),
the loop stops when the pipe reaches end of file — the kernel closes the write end when its holder dies — or
when the process's parent changes (the station died and the fleet was re-parented, in case a child of the
station inherited the write end and keeps the pipe open).
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.fleet import MAV_CMD_ADVANCE, MAV_CMD_SYNC, Fleet
from sitl_mock.framing import Framer
from sitl_mock.link_faults import STREAM_DOWNLINK, STREAM_UPLINK, FaultyLink

#: seconds between 2015-01-01 and 1970-01-01 (the signing timestamp epoch)
SIGNING_EPOCH = 1_420_070_400
#: how long one loop iteration may step the physics before it serves the sockets again, wall s
STEP_BUDGET_S = 0.05
#: the longest the loop sleeps (so a stop request is noticed), wall s
MAX_SLEEP_S = 0.2
#: peers remembered per vehicle
MAX_PEERS = 8
#: receive buffer asked for each socket, bytes
RECEIVE_BUFFER_BYTES = 1 << 20
#: the most bytes of packets joined into one outgoing datagram (within an Ethernet MTU: 1500 − IP and UDP headers)
MAX_DATAGRAM_BYTES = 1472
#: the same with virtual timers: what a vehicle says in one advance or barrier leaves in one datagram, so a
#: receiver takes it in at once — the tasks that an answer wakes run after the rest of that burst, whatever the
#: wall-clock pace (loopback carries datagrams of up to 64 KiB)
VIRTUAL_DATAGRAM_BYTES = 60_000
#: wall-paced traffic of a ground station (and our answers): its own fault stream, not in the summary's counts
PERIODIC_TYPES = frozenset({"HEARTBEAT", "TIMESYNC", "SYSTEM_TIME", "PING", "RADIO_STATUS"})

Address = tuple[str, int]


def is_clock_control(message: Any) -> bool:
    """A lockstep advance or barrier, or its ACK: simulation control, not radio traffic, so never lost,
    duplicated or reordered; what any vehicle's socket has received and its link still holds goes just before it
    (it never overtakes a delayed packet). Blackouts and dead vehicles still silence it."""
    kind = message.get_type()
    return kind in ("COMMAND_LONG", "COMMAND_INT", "COMMAND_ACK") and message.command in _CLOCK_COMMANDS


_CLOCK_COMMANDS = frozenset({MAV_CMD_ADVANCE, MAV_CMD_SYNC})


@dataclass(frozen=True)
class RunConfig:
    """Where and how the fleet talks and paces itself."""

    gcs: Address | None = ("127.0.0.1", 14550)
    listen: Address | None = None
    bind_host: str = "127.0.0.1"
    shared_socket: bool = False
    speedup: float = 1.0
    duration_s: float | None = None
    sign_key: bytes | None = None
    status_s: float = 5.0
    keepalive_s: float = 0.0
    #: a file descriptor to watch (the fleet's stdin piped from its station): end of file stops the fleet
    lifeline: int | None = None


@dataclass
class EndpointCounters:
    datagrams_in: int = 0
    messages_in: int = 0
    malformed: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    handler_errors: int = 0
    sent: int = 0
    send_errors: int = 0


@dataclass
class Endpoint:
    """One UDP socket: the vehicle it belongs to (None: shared by all), its parser, its faulty links."""

    sock: socket.socket
    sysid: int | None
    parser: Any
    uplink: FaultyLink
    downlink: FaultyLink
    peers: list[Address] = field(default_factory=list)
    counters: EndpointCounters = field(default_factory=EndpointCounters)

    @property
    def port(self) -> int:
        port: int = self.sock.getsockname()[1]
        return port


def _reset_parser(parser: Any) -> None:
    """Forget a partial packet (pymavlink's parser is made for byte streams)."""
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


def _signing_timestamp(wall: float) -> int:
    return int((wall - SIGNING_EPOCH) * 100_000)


class FleetRunner:
    """Drives a :class:`Fleet` on sockets. ``open()`` binds, ``run()`` loops until ``stop()`` or the duration."""

    def __init__(self, fleet: Fleet, config: RunConfig, *, clock: Callable[[], float] = time.monotonic,
                 wall_time: Callable[[], float] = time.time, status_stream: TextIO | None = None) -> None:
        self.fleet = fleet
        self.config = config
        self.clock = clock
        self.wall_time = wall_time
        self.status_stream = status_stream
        self.endpoints: list[Endpoint] = []
        self.closed = False
        self.by_sysid: dict[int, Endpoint] = {}
        self.encoders: dict[int, Any] = {}
        self.framer = Framer()
        self.selector = selectors.DefaultSelector()
        self._stop = threading.Event()
        self._wall0 = 0.0
        self.lag_s = 0.0
        self.cpu_s = 0.0
        self._last_load = (clock(), time.process_time())
        #: lockstep with virtual timers: the fleet's and the links' timers read virtual time (``fleet.t``)
        self._virtual = fleet.options.lockstep and fleet.options.virtual_timers
        self._draining = False
        #: why run() returned early: "lifeline" when the station that started the fleet is gone, else None
        self.orphaned: str | None = None
        self._parent = os.getppid()

    # ------------------------------------------------------------------------------------------------ setup

    def _parser(self) -> Any:
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        if self.config.sign_key is not None:
            parser.signing.secret_key = self.config.sign_key
        return parser

    def _socket(self, port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with contextlib.suppress(OSError):  # room for a ground station's bursts (the kernel may cap it)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        sock.bind((self.config.listen[0] if self.config.listen else self.config.bind_host, port))
        sock.setblocking(False)
        return sock

    def open(self) -> None:
        """Bind the sockets (port 0 or ``listen`` port + index) and set up encoders."""
        seed = self.fleet.scenario.seed
        faults = self.fleet.scenario.faults
        base = self.config.listen[1] if self.config.listen else 0
        for sysid in self.fleet.sysids:
            encoder = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1)
            if self.config.sign_key is not None:
                encoder.signing.secret_key = self.config.sign_key
                encoder.signing.sign_outgoing = True
                encoder.signing.link_id = 0
                encoder.signing.timestamp = _signing_timestamp(self.wall_time())
            self.encoders[sysid] = encoder
        groups: list[int | None] = [None] if self.config.shared_socket else list(self.fleet.sysids)
        for index, group in enumerate(groups):
            port = base + index if base else 0
            stream_id = group if group is not None else 0
            endpoint = Endpoint(self._socket(port), group, self._parser(),
                                FaultyLink(faults.uplink, seed, stream_id, STREAM_UPLINK, virtual=self._virtual),
                                FaultyLink(faults.downlink, seed, stream_id, STREAM_DOWNLINK, virtual=self._virtual))
            if self.config.gcs is not None:
                endpoint.peers.append(self.config.gcs)
            self.endpoints.append(endpoint)
            self.selector.register(endpoint.sock, selectors.EVENT_READ, endpoint)
        for sysid in self.fleet.sysids:
            self.by_sysid[sysid] = self.endpoints[0] if self.config.shared_socket else \
                next(e for e in self.endpoints if e.sysid == sysid)
        if self.config.lifeline is not None:
            os.set_blocking(self.config.lifeline, False)
            self.selector.register(self.config.lifeline, selectors.EVENT_READ, None)

    def ready_info(self) -> dict[str, Any]:
        """What a launcher needs: the vehicles and their local ports."""
        return {
            "event": "ready",
            "vehicles": [{"sysid": s, "port": self.by_sysid[s].port} for s in self.fleet.sysids],
            "gcs": None if self.config.gcs is None else f"{self.config.gcs[0]}:{self.config.gcs[1]}",
            "flavor": self.fleet.scenario.flavor,
            "lockstep": self.fleet.options.lockstep,
            "speedup": self.config.speedup,
        }

    def close(self) -> None:
        """Close every socket (idempotent)."""
        if self.closed:
            return
        self.closed = True
        for endpoint in self.endpoints:
            with contextlib.suppress(KeyError, ValueError):
                self.selector.unregister(endpoint.sock)
            endpoint.sock.close()
        if self.config.lifeline is not None:
            with contextlib.suppress(KeyError, ValueError):
                self.selector.unregister(self.config.lifeline)
        self.selector.close()

    # ------------------------------------------------------------------------------------------------ output

    def send(self, outs: list[tuple[int, Any]], now: float, wall_paced: bool = False) -> None:
        """Pack and send the fleet's output (blackouts were applied by the fleet at emission time).

        ``wall_paced`` output (mission-protocol re-requests and repeats, timed by the wall clock) and answers to
        TIMESYNC draw their faults from the periodic stream, so they cannot shift the fate of the rest.
        Each packet's fate is drawn on its own; the packets that pass, in order, leave in as few datagrams as
        :meth:`_send_packets` can put them.
        """
        current: Endpoint | None = None
        chunk: list[bytes] = []
        for sysid, message in outs:
            endpoint = self.by_sysid[sysid]
            encoder = self.encoders[sysid]
            data = self.framer.pack(message, encoder)
            encoder.seq = (encoder.seq + 1) % 256
            if is_clock_control(message):  # what every vehicle's link holds goes first
                if current is not None and chunk:
                    self._send_packets([(current, chunk)])
                current, chunk = endpoint, []
                self._send_packets([(other, other.downlink.release_all()) for other in self.endpoints
                                    if other is not endpoint])
                passed = endpoint.downlink.submit_in_order(data, now)
            else:
                periodic = wall_paced or message.get_type() == "TIMESYNC"
                passed = endpoint.downlink.submit(data, now, periodic)
            if endpoint is not current:  # the previous socket's packets leave now, while the rest is packed
                if current is not None and chunk:
                    self._send_packets([(current, chunk)])
                current, chunk = endpoint, []
            chunk.extend(passed)
        if current is not None and chunk:
            self._send_packets([(current, chunk)])

    def _send_packets(self, passing: list[tuple[Endpoint, list[bytes]]]) -> None:
        """Send packets in order, consecutive ones of one endpoint joined into datagrams of at most
        :data:`MAX_DATAGRAM_BYTES` (a real autopilot's UDP link does the same: a receiver parses a datagram
        packet by packet). Order is kept across endpoints, so a receiver sees the packets as if sent one by one."""
        current: Endpoint | None = None
        chunk: list[bytes] = []
        size = 0
        limit = VIRTUAL_DATAGRAM_BYTES if self._virtual else MAX_DATAGRAM_BYTES
        for endpoint, packets in passing:
            if endpoint is not current:
                if current is not None and chunk:
                    self._sendto(current, b"".join(chunk))
                    chunk, size = [], 0
                current = endpoint
            for packet in packets:
                if chunk and size + len(packet) > limit:
                    self._sendto(endpoint, b"".join(chunk))
                    chunk, size = [], 0
                chunk.append(packet)
                size += len(packet)
        if current is not None and chunk:
            self._sendto(current, chunk[0] if len(chunk) == 1 else b"".join(chunk))

    def _sendto(self, endpoint: Endpoint, datagram: bytes) -> None:
        for peer in endpoint.peers:
            try:
                endpoint.sock.sendto(datagram, peer)
                endpoint.counters.sent += 1
            except OSError as error:
                # a ground station that is not listening yet answers with ICMP port unreachable
                endpoint.counters.send_errors += 1
                if error.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS, errno.EHOSTUNREACH,
                                       errno.ENETUNREACH):
                    raise

    # ------------------------------------------------------------------------------------------------ input

    def _read(self, endpoint: Endpoint, now: float) -> None:
        """Take in the datagrams waiting on ``endpoint``'s socket (at most 256). A clock-control request takes in
        what every other socket has received first, then what every link holds: the barrier sees all that was
        sent before it."""
        for _ in range(256):
            try:
                data, peer = endpoint.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue
            endpoint.counters.datagrams_in += 1
            if peer not in endpoint.peers:
                endpoint.peers.append(peer)
                if len(endpoint.peers) > MAX_PEERS:
                    endpoint.peers.pop(1 if self.config.gcs is not None else 0)
            if endpoint.sysid is not None and not self.fleet.link_up(endpoint.sysid):
                endpoint.uplink.counters.blackout += 1
                continue
            for message in self._parse(endpoint, data):
                if self._virtual:
                    now = self.fleet.t
                if is_clock_control(message):  # what every vehicle's socket and link holds is taken in first
                    if not self._draining:
                        self._draining = True
                        try:
                            for other in self.endpoints:
                                if other is not endpoint:
                                    self._read(other, now)
                        finally:
                            self._draining = False
                    for other in self.endpoints:
                        if other is not endpoint:
                            for held in other.uplink.release_all():
                                self._dispatch(other, held, now)
                    through = endpoint.uplink.submit_in_order(message, now)
                else:
                    through = endpoint.uplink.submit(message, now, message.get_type() in PERIODIC_TYPES)
                for passed in through:
                    self._dispatch(endpoint, passed, now)

    def _parse(self, endpoint: Endpoint, datagram: bytes) -> list[Any]:
        """The good messages of a datagram; malformed, unsigned and badly signed ones are counted and dropped."""
        parser = endpoint.parser
        counters = endpoint.counters
        badsig_before = parser.signing.badsig_count
        if parser.buf_len():  # a datagram is whole: a truncated packet must not swallow the next datagram
            counters.malformed += 1
            _reset_parser(parser)
        try:
            messages = parser.parse_buffer(datagram) or []
        except Exception:  # pymavlink raises assorted errors on garbage; count and drop, never crash
            counters.malformed += 1
            _reset_parser(parser)
            return []
        if parser.buf_len():  # the tail of the datagram was not a whole packet
            counters.malformed += 1
            _reset_parser(parser)
        good = []
        for message in messages:
            kind = message.get_type()
            if kind == "BAD_DATA":
                if getattr(message, "reason", "") == "Invalid signature":
                    if parser.signing.badsig_count > badsig_before:
                        counters.bad_signature += 1
                        badsig_before = parser.signing.badsig_count
                    else:
                        counters.unsigned += 1
                else:
                    counters.malformed += 1
            elif not kind.startswith("UNKNOWN"):
                good.append(message)
        return good

    def _dispatch(self, endpoint: Endpoint, message: Any, now: float) -> None:
        if message.get_type() not in PERIODIC_TYPES:
            endpoint.counters.messages_in += 1
        if self._virtual:
            now = self.fleet.t
        try:
            outs = self.fleet.receive(message, endpoint.sysid, now)
        except Exception:  # a handler that fails on odd input must not stop the fleet
            endpoint.counters.handler_errors += 1
            return
        self.send(outs, self.fleet.t if self._virtual else now)

    # ------------------------------------------------------------------------------------------------ loop

    def stop(self) -> None:
        """Ask :meth:`run` to return (thread- and signal-safe)."""
        self._stop.set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def _target_steps(self, now: float) -> int:
        return math.floor((now - self._wall0) * self.config.speedup / self.fleet.dt + 1e-9)

    def run(self) -> None:
        """Loop until :meth:`stop` is called or the virtual duration is reached."""
        fleet, config = self.fleet, self.config
        cpu0 = time.process_time()
        self._wall0 = now = self.clock()
        next_status = now + config.status_s if config.status_s > 0 else math.inf
        next_keepalive = now + config.keepalive_s if fleet.options.lockstep and config.keepalive_s > 0 else math.inf
        self.send(fleet.start(), fleet.t if self._virtual else now)
        if self._virtual:  # t = 0 ends with a barrier: a delay held back, on virtual time, until an advance
            self._send_packets([(endpoint, endpoint.downlink.release_all()) for endpoint in self.endpoints])
        while not self._stop.is_set():
            now = self.clock()
            timed = fleet.t if self._virtual else now  # the time of the fleet's and the links' timers
            if not fleet.options.lockstep:
                target = self._target_steps(now)
                budget_end = now + STEP_BUDGET_S
                while fleet.steps < target and not self._reached_duration():
                    self.send(fleet.step(), now)
                    if self.clock() >= budget_end:
                        break
                    now = self.clock()
                self.lag_s = max(0.0, (target - fleet.steps) * fleet.dt)
            if self._reached_duration():
                break
            deadline = fleet.deadline()
            if deadline is not None and timed >= deadline:
                self.send(fleet.poll(timed), timed, wall_paced=True)
            for endpoint in () if self._virtual else self.endpoints:  # held packets whose time has come
                if (d := endpoint.downlink.deadline()) is not None and d <= timed:
                    self._send_packets([(endpoint, endpoint.downlink.due(timed))])
                if (d := endpoint.uplink.deadline()) is not None and d <= timed:
                    for message in endpoint.uplink.due(timed):
                        self._dispatch(endpoint, message, timed)
            if now >= next_status:
                self._status(now)
                next_status = now + config.status_s
            if now >= next_keepalive:
                self._keepalive()
                next_keepalive = now + config.keepalive_s
            wake = [next_status, next_keepalive, now + MAX_SLEEP_S]
            if not fleet.options.lockstep and self.lag_s == 0.0:
                wake.append(self._wall0 + (fleet.steps + 1) * fleet.dt / config.speedup)
            elif not fleet.options.lockstep:
                wake.append(now)
            if not self._virtual:  # virtual timers fall due only as virtual time moves, when a request comes
                if (deadline := fleet.deadline()) is not None:
                    wake.append(deadline)
                for endpoint in self.endpoints:
                    for link in (endpoint.uplink, endpoint.downlink):
                        if (d := link.deadline()) is not None:
                            wake.append(d)
            timeout = max(0.0, min(wake) - self.clock())
            for key, _ in self.selector.select(timeout):
                if key.data is None:
                    self._check_lifeline()
                else:
                    self._read(key.data, self.clock())
            if self.config.lifeline is not None and os.getppid() != self._parent:
                self._orphan("the process that started the fleet is gone (its parent changed)")
        self.cpu_s = time.process_time() - cpu0

    def _check_lifeline(self) -> None:
        """The lifeline is readable: bytes are ignored, end of file (or an error) means the station is gone."""
        fd = self.config.lifeline
        if fd is None:
            return
        try:
            while os.read(fd, 4096):
                pass
        except BlockingIOError:
            return  # bytes only, no end of file yet
        except OSError as error:
            self._orphan(f"its lifeline failed ({error.strerror})")
            return
        self._orphan("its lifeline reached end of file: the station that started the fleet is gone")

    def _orphan(self, why: str) -> None:
        if self.orphaned is None:
            self.orphaned = why
            if self.config.lifeline is not None:
                with contextlib.suppress(KeyError, ValueError):
                    self.selector.unregister(self.config.lifeline)
        self.stop()

    def _reached_duration(self) -> bool:
        duration = self.config.duration_s
        return duration is not None and self.fleet.t + 1e-9 >= duration

    def _keepalive(self) -> None:
        """Lockstep only: a HEARTBEAT per live vehicle on the wall clock, outside the fault model."""
        for sysid in self.fleet.sysids:
            if self.fleet.alive(sysid):
                autopilot = self.fleet.autopilots[sysid]
                encoder = self.encoders[sysid]
                data = self.framer.pack(autopilot.telemetry.heartbeat(self.fleet.t), encoder)
                encoder.seq = (encoder.seq + 1) % 256
                self._sendto(self.by_sysid[sysid], data)

    # ------------------------------------------------------------------------------------------------ reports

    def counters(self) -> dict[str, int]:
        """Totals over all endpoints and links (non-periodic link counters as ``uplink_*``/``downlink_*``)."""
        totals: dict[str, int] = {}
        for endpoint in self.endpoints:
            for name, value in vars(endpoint.counters).items():
                totals[name] = totals.get(name, 0) + value
            for prefix, link in (("uplink", endpoint.uplink), ("downlink", endpoint.downlink)):
                for name, value in vars(link.counters).items():
                    key = f"{prefix}_{name}"
                    totals[key] = totals.get(key, 0) + value
        return totals

    def status_line(self) -> str:
        fleet = self.fleet
        vehicles = [a.vehicle for a in fleet.autopilots.values()]
        alive = sum(not v.dead for v in vehicles)
        armed = sum(v.armed for v in vehicles)
        flying = sum(not v.landed for v in vehicles)
        in_mission = sum(v.mode.value == "mission" for v in vehicles)
        c = self.counters()
        truth = ",".join(str(int(x)) for x in fleet.world.truth(fleet.t))
        clock = "lockstep" if fleet.options.lockstep else f"x{self.config.speedup:g} lag {self.lag_s:.1f}s"
        wall, cpu = self.clock(), time.process_time()
        last_wall, last_cpu = self._last_load
        self._last_load = (wall, cpu)
        load = 100 * (cpu - last_cpu) / (wall - last_wall) if wall > last_wall else 0.0
        return (f"sitl_mock t={fleet.t:.1f}s {clock} cpu {load:.0f}% | {alive}/{len(vehicles)} alive {armed} armed "
                f"{flying} flying {in_mission} mission | demand [{truth}] units done {len(fleet.world.completions)} | "
                f"rx {c['messages_in']} tx {c['sent']} lost up/down {c['uplink_lost']}/{c['downlink_lost']} "
                f"| malformed {c['malformed']} unsigned {c['unsigned']} badsig {c['bad_signature']}")

    def _status(self, now: float) -> None:
        if self.status_stream is not None:
            self.status_stream.write(self.status_line() + "\n")
            self.status_stream.flush()

    def summary(self) -> dict[str, Any]:
        """The fleet's summary plus link counters.

        Everything outside the ``"wall"`` section is identical for a lockstep run with the same seed, scenario
        and requests; ``"wall"`` holds what depends on wall-clock pacing (a ground station's heartbeats, the
        datagrams sent to peers, CPU time).
        """
        summary = self.fleet.summary()
        link: dict[str, Any] = {}
        wall: dict[str, Any] = {"cpu_s": self.cpu_s, "lag_s": self.lag_s, "endpoints": {}}
        for e in self.endpoints:
            name = str(e.sysid if e.sysid is not None else 0)
            link[name] = {"uplink": vars(e.uplink.counters).copy(), "downlink": vars(e.downlink.counters).copy(),
                          "messages_in": e.counters.messages_in}
            wall["endpoints"][name] = {
                "uplink_periodic": vars(e.uplink.periodic_counters).copy(),
                "downlink_periodic": vars(e.downlink.periodic_counters).copy(),
                **{k: v for k, v in vars(e.counters).items() if k != "messages_in"}}
        summary["link"] = link
        summary["wall"] = wall
        return summary

    def write_summary(self, path: str) -> None:
        with open(path, "w", encoding="utf-8") as stream:
            json.dump(self.summary(), stream, indent=1, sort_keys=True)
            stream.write("\n")


class RunningFleet:
    """A fleet running in a background thread of this process (``start_in_process``); a context manager."""

    def __init__(self, runner: FleetRunner) -> None:
        self.runner = runner
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="sitl_mock", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            self.runner.run()
        except BaseException as error:  # reported by stop()
            self.error = error

    @property
    def fleet(self) -> Fleet:
        return self.runner.fleet

    @property
    def ports(self) -> dict[int, int]:
        """sysid → the UDP port of that vehicle's socket."""
        return {s: self.runner.by_sysid[s].port for s in self.runner.fleet.sysids}

    def stop(self, timeout: float = 10.0) -> dict[str, Any]:
        """Stop the loop, close the sockets; the summary. Re-raises an error the loop died of."""
        self.runner.stop()
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise RuntimeError("sitl_mock loop did not stop")
        self.runner.close()
        if self.error is not None:
            raise self.error
        return self.runner.summary()

    def __enter__(self) -> RunningFleet:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.runner.closed:
            self.stop()


def start_in_process(scenario: Any, options: Any = None, config: RunConfig | None = None, *,
                     clock: Callable[[], float] = time.monotonic) -> RunningFleet:
    """Bind a fleet's sockets and run it in a background thread; returns once the sockets are bound."""
    from sitl_mock.fleet import FleetOptions

    options = options or FleetOptions()
    fleet = Fleet(scenario, options, wall_start=0.0 if options.virtual_timers else clock())
    runner = FleetRunner(fleet, config or RunConfig(gcs=None, listen=("127.0.0.1", 0)), clock=clock)
    runner.open()
    return RunningFleet(runner)
