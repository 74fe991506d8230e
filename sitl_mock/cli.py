"""``python -m sitl_mock`` / ``swarm-alloc sim``: run a simulated fleet until Ctrl-C, SIGTERM or ``--duration``
— or, with ``--exit-with-stdin``, until its stdin reaches end of file (the launcher's pipe: the fleet ends with
the station that started it, even one killed with SIGKILL).

On start it prints one JSON line to stdout, ``{"event": "ready", "vehicles": [{"sysid": 1, "port": P}, …], …}``
(the launcher in :mod:`sitl_mock.process` waits for it); a status line goes to stderr every ``--status-s``
seconds; on exit it writes ``--summary`` (JSON: truth over time, units done and by whom, counters) and prints
``{"event": "stopped", …}``. Exit status 0 on a clean stop, 2 on bad options or a bad scenario file.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Sequence
from typing import Any

from sitl_mock.errors import ScenarioError

OPTIONS = "<options>"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The fleet's options (no heavy imports here: the ground station's CLI builds its parser from this)."""
    who = parser.add_argument_group("vehicles")
    who.add_argument("--drones", type=int, default=None, metavar="N", help="N vehicles, system ids 1..N (default 1)")
    who.add_argument("--sysids", default=None, metavar="LIST", help="system ids, e.g. 1,2,7 (instead of --drones)")
    who.add_argument("--scenario", default=None, metavar="PATH", help="scenario TOML (format: sitl_mock.scenario)")
    who.add_argument("--flavor", choices=("px4", "ardupilot"), default=None, help="autopilot flavor (default px4)")
    who.add_argument("--home", default=None, metavar="LAT,LON,ALT", help="home of the first vehicle (deg, deg, m AMSL)")
    who.add_argument("--demand", default=None, metavar="K0,K1,…",
                     help="random work units: this many of each class around the first home")
    who.add_argument("--area-m", type=float, default=200.0, help="side of the square the random units lie in, m")
    who.add_argument("--hold-s", type=float, default=5.0, help="hold time of the random units, s")
    net = parser.add_argument_group("network")
    net.add_argument("--gcs", default=None, metavar="HOST:PORT",
                     help="ground station address every vehicle sends to (default 127.0.0.1:14550 unless --listen)")
    net.add_argument("--listen", default=None, metavar="HOST:PORT",
                     help="vehicle i listens on PORT+i-1 (PORT 0: any free port) and answers whoever sends to it")
    net.add_argument("--shared-socket", action="store_true", help="one socket for the whole fleet (routing by sysid)")
    net.add_argument("--sign-key", default=None, metavar="HEX", help="MAVLink 2 signing key (64 hex digits)")
    net.add_argument("--rate", type=float, default=5.0, metavar="HZ", help="GLOBAL_POSITION_INT rate, Hz")
    net.add_argument("--no-stream", default=None, metavar="NAMES",
                     help="telemetry streams that start off, e.g. GPS_RAW_INT,HOME_POSITION (MAVLink names)")
    time_ = parser.add_argument_group("time")
    time_.add_argument("--speedup", type=float, default=1.0, metavar="K", help="virtual time runs K× wall time")
    time_.add_argument("--lockstep", action="store_true",
                       help="virtual time advances only on COMMAND_LONG MAV_CMD_USER_1 (param1 = seconds)")
    time_.add_argument("--dt", type=float, default=None, metavar="S", help="physics step, virtual s (default 0.05)")
    time_.add_argument("--seed", type=int, default=None, help="seed of every random stream (default: scenario's, 0)")
    time_.add_argument("--duration", type=float, default=None, metavar="S", help="stop at this virtual time, s")
    time_.add_argument("--virtual-timers", action="store_true",
                       help="lockstep: mission-protocol timers and link delays on virtual time, not wall time")
    time_.add_argument("--keepalive-s", type=float, default=0.0, metavar="S",
                       help="lockstep: also send a HEARTBEAT every S wall seconds (outside the fault model)")
    faults = parser.add_argument_group("faults (seeded per vehicle and direction; --loss etc. set both directions)")
    faults.add_argument("--loss", type=float, default=None, metavar="P", help="datagram loss probability")
    faults.add_argument("--dup", type=float, default=None, metavar="P", help="duplication probability")
    faults.add_argument("--reorder", type=float, default=None, metavar="P", help="reordering probability")
    faults.add_argument("--delay-ms", type=float, default=None, metavar="MS", help="one-way delay, wall ms")
    faults.add_argument("--uplink", default=None, metavar="K=V,…",
                        help="ground station → vehicle faults only, e.g. loss=0.1,dup=0,reorder=0,delay_ms=20")
    faults.add_argument("--downlink", default=None, metavar="K=V,…", help="vehicle → ground station faults only")
    faults.add_argument("--blackout", action="append", default=[], metavar="T0:T1[:SYSIDS]",
                        help="no link in virtual [T0, T1) for the vehicles (e.g. 30:40:1,2); repeatable")
    faults.add_argument("--kill", action="append", default=[], metavar="SYSID@T", help="vehicle dies at T; repeatable")
    faults.add_argument("--sensor-fail", action="append", default=[], metavar="SYSID@T[:CLASS]",
                        help="vehicle stops reporting demand (of CLASS) from T; repeatable")
    faults.add_argument("--noise", type=float, default=None, metavar="SIGMA", help="sensed demand noise sigma")
    faults.add_argument("--dropout", type=float, default=None, metavar="P", help="demand report dropout probability")
    faults.add_argument("--demand-rate", type=float, default=None, metavar="HZ", help="demand reports per second")
    out = parser.add_argument_group("output")
    out.add_argument("--summary", default=None, metavar="PATH", help="write a JSON summary here on exit")
    out.add_argument("--status-s", type=float, default=5.0, metavar="S", help="status line period, s (0: none)")
    out.add_argument("--ardupilot-ready-s", type=float, default=3.0, metavar="S",
                     help="ArduPilot flavor: uploads are refused (NO_SPACE) for this long after start, wall s")
    out.add_argument("--mission-capacity", type=int, default=None, metavar="N", help="mission store size, items")
    out.add_argument("--exit-with-stdin", action="store_true",
                     help="stop when stdin reaches end of file or the parent process changes (a launcher pipes "
                          "stdin: the fleet ends with the process that started it, however that one ended)")


# ---------------------------------------------------------------------------------------------------- parsing


def _streams(names: str | None) -> frozenset[int]:
    """--no-stream: MAVLink message names of telemetry streams → their ids."""
    from pymavlink.dialects.v20 import common as mavlink

    from sitl_mock.telemetry import DEFAULT_RATES_HZ

    if not names:
        return frozenset()
    known = {mavlink.mavlink_map[i].msgname: i for i in DEFAULT_RATES_HZ}
    ids = []
    for name in names.split(","):
        if name.strip().upper() not in known:
            raise _fail("--no-stream", f"names among {', '.join(sorted(known))}", name)
        ids.append(known[name.strip().upper()])
    return frozenset(ids)


def _fail(option: str, expected: str, got: object) -> ScenarioError:
    return ScenarioError(OPTIONS, option, expected, got)


def parse_address(text: str, option: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise _fail(option, "HOST:PORT with a port in 0..65535", text)
    return host, int(port)


def _int_list(text: str, option: str, low: int, high: int) -> list[int]:
    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise _fail(option, f"comma-separated integers in [{low}, {high}]", text) from None
    if not values or any(not low <= v <= high for v in values):
        raise _fail(option, f"comma-separated integers in [{low}, {high}]", text)
    return values


def _float(text: str, option: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise _fail(option, "a number", text) from None
    if value != value or value < 0:
        raise _fail(option, "a non-negative number", text)
    return value


def _probability(value: float | None, option: str) -> None:
    if value is not None and not 0.0 <= value <= 1.0:
        raise _fail(option, "a probability in [0, 1]", value)


def build(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """(Scenario, FleetOptions, RunConfig) from parsed options; raises ScenarioError on bad input."""
    import dataclasses
    import math

    from sitl_mock.fleet import FleetOptions
    from sitl_mock.runner import RunConfig
    from sitl_mock.scenario import (
        Blackout,
        SensorFailure,
        VehicleDeath,
        load_scenario,
        scenario_from_options,
    )

    base = load_scenario(args.scenario) if args.scenario else None
    sysids = None
    if args.sysids is not None:
        sysids = _int_list(args.sysids, "--sysids", 1, 255)
        if len(set(sysids)) != len(sysids):
            raise _fail("--sysids", "distinct system ids", args.sysids)
    if args.drones is not None:
        if not 1 <= args.drones <= 255:
            raise _fail("--drones", "an integer in [1, 255]", args.drones)
        if sysids is not None:
            raise _fail("--drones", "either --drones or --sysids, not both", args.drones)
        sysids = list(range(1, args.drones + 1))
    if base is not None and sysids is not None:
        raise _fail("--drones", "no vehicle count with --scenario (its [[vehicles]] are the fleet)", args.drones)
    home = None
    if args.home is not None:
        try:
            lat, lon, alt = (float(x) for x in args.home.split(","))
        except ValueError:
            raise _fail("--home", "LAT,LON,ALT", args.home) from None
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise _fail("--home", "a latitude in [-90, 90] and a longitude in [-180, 180]", args.home)
        home = (lat, lon, alt)
    demand = None if args.demand is None else _int_list(args.demand, "--demand", 0, 10_000)
    if args.dt is not None and not 0 < args.dt <= 1:
        raise _fail("--dt", "a step in (0, 1] s", args.dt)
    if args.seed is not None and args.seed < 0:
        raise _fail("--seed", "a non-negative integer", args.seed)
    for name in ("loss", "dup", "reorder", "dropout"):
        _probability(getattr(args, name), f"--{name.replace('_', '-')}")
    for name in ("speedup", "rate"):
        value = getattr(args, name)
        if not value > 0 or math.isinf(value):
            raise _fail(f"--{name}", "a positive number", value)

    scenario = scenario_from_options(base, sysids=sysids, home=home, demand=demand, area_m=args.area_m,
                                     hold_s=args.hold_s, seed=args.seed, dt=args.dt, flavor=args.flavor)
    sensors = scenario.sensors
    if args.noise is not None:
        sensors = dataclasses.replace(sensors, noise_sigma=_float(str(args.noise), "--noise"))
    if args.dropout is not None:
        sensors = dataclasses.replace(sensors, dropout=args.dropout)
    if args.demand_rate is not None:
        if not 0 < args.demand_rate <= 100:
            raise _fail("--demand-rate", "a rate in (0, 100] Hz", args.demand_rate)
        sensors = dataclasses.replace(sensors, rate_hz=args.demand_rate)
    faults = scenario.faults
    link_options = {"loss": args.loss, "dup": args.dup, "reorder": args.reorder, "delay_ms": args.delay_ms}
    given = {k: v for k, v in link_options.items() if v is not None}
    if given:
        if "delay_ms" in given:
            given["delay_ms"] = _float(str(given["delay_ms"]), "--delay-ms")
        faults = dataclasses.replace(faults, uplink=dataclasses.replace(faults.uplink, **given),
                                     downlink=dataclasses.replace(faults.downlink, **given))
    for option in ("uplink", "downlink"):
        text = getattr(args, option)
        if text is None:
            continue
        values: dict[str, float] = {}
        for part in text.split(","):
            name, sep, value = part.partition("=")
            name = name.strip()
            if not sep or name not in ("loss", "dup", "reorder", "delay_ms"):
                raise _fail(f"--{option}", "comma-separated loss=P, dup=P, reorder=P, delay_ms=MS", text)
            values[name] = _float(value, f"--{option}")
            if name != "delay_ms":
                _probability(values[name], f"--{option}")
        faults = dataclasses.replace(faults, **{option: dataclasses.replace(getattr(faults, option), **values)})
    known = {v.sysid for v in scenario.vehicles}

    def sysid_of(text: str, option: str) -> int:
        value = _int_list(text, option, 1, 255)
        if len(value) != 1 or value[0] not in known:
            raise _fail(option, "the sysid of a vehicle of the fleet", text)
        return value[0]

    blackouts = list(faults.blackouts)
    for text in args.blackout:
        parts = text.split(":")
        if len(parts) not in (2, 3):
            raise _fail("--blackout", "T0:T1[:SYSIDS]", text)
        t0, t1 = _float(parts[0], "--blackout"), _float(parts[1], "--blackout")
        if t1 < t0:
            raise _fail("--blackout", "T1 ≥ T0", text)
        ids = tuple(_int_list(parts[2], "--blackout", 1, 255)) if len(parts) == 3 else ()
        if any(i not in known for i in ids):
            raise _fail("--blackout", "sysids of vehicles of the fleet", text)
        blackouts.append(Blackout(t0, t1, ids))
    deaths = list(faults.deaths)
    for text in args.kill:
        sysid_text, sep, at = text.partition("@")
        if not sep:
            raise _fail("--kill", "SYSID@T", text)
        deaths.append(VehicleDeath(sysid_of(sysid_text, "--kill"), _float(at, "--kill")))
    failures = list(faults.sensor_failures)
    for text in args.sensor_fail:
        sysid_text, sep, rest = text.partition("@")
        if not sep:
            raise _fail("--sensor-fail", "SYSID@T[:CLASS]", text)
        at, _, cls = rest.partition(":")
        task_class = None
        if cls:
            task_class = _int_list(cls, "--sensor-fail", 0, scenario.classes - 1)[0]
        failures.append(SensorFailure(sysid_of(sysid_text, "--sensor-fail"), _float(at, "--sensor-fail"),
                                      task_class, math.inf))
    faults = dataclasses.replace(faults, blackouts=tuple(blackouts), deaths=tuple(deaths),
                                 sensor_failures=tuple(failures))
    scenario = dataclasses.replace(scenario, sensors=sensors, faults=faults)

    key = None
    if args.sign_key is not None:
        try:
            key = bytes.fromhex(args.sign_key)
        except ValueError:
            raise _fail("--sign-key", "64 hexadecimal digits (a 32-byte key)", args.sign_key) from None
        if len(key) != 32:
            raise _fail("--sign-key", "64 hexadecimal digits (a 32-byte key)", args.sign_key)
    gcs = parse_address(args.gcs, "--gcs") if args.gcs else None
    listen = parse_address(args.listen, "--listen") if args.listen else None
    if gcs is None and listen is None:
        gcs = ("127.0.0.1", 14550)
    if listen is not None and args.shared_socket:
        raise _fail("--listen", "no --shared-socket with --listen (one port per vehicle)", args.listen)
    if args.duration is not None and not args.duration > 0:
        raise _fail("--duration", "a positive number of virtual seconds", args.duration)
    if args.mission_capacity is not None and not 1 <= args.mission_capacity <= 65534:
        raise _fail("--mission-capacity", "an integer in [1, 65534]", args.mission_capacity)
    if args.virtual_timers and not args.lockstep:
        raise _fail("--virtual-timers", "--lockstep as well (virtual timers need virtual time)", "no --lockstep")
    options = FleetOptions(lockstep=args.lockstep, position_rate_hz=args.rate,
                           ardupilot_ready_s=args.ardupilot_ready_s, mission_capacity=args.mission_capacity,
                           virtual_timers=args.virtual_timers, streams_off=_streams(args.no_stream))
    lifeline = sys.stdin.fileno() if args.exit_with_stdin and sys.stdin is not None else None
    config = RunConfig(gcs=gcs, listen=listen, shared_socket=args.shared_socket, speedup=args.speedup,
                       duration_s=args.duration, sign_key=key, status_s=args.status_s, keepalive_s=args.keepalive_s,
                       lifeline=lifeline)
    return scenario, options, config


# ---------------------------------------------------------------------------------------------------- running


def run(args: argparse.Namespace) -> int:
    """Run the fleet in the foreground until Ctrl-C, SIGTERM or the duration; raises ScenarioError on bad input."""
    import json
    import signal
    import threading

    from sitl_mock.fleet import Fleet
    from sitl_mock.runner import FleetRunner

    scenario, options, config = build(args)
    import time

    fleet = Fleet(scenario, options, wall_start=0.0 if options.virtual_timers else time.monotonic())
    runner = FleetRunner(fleet, config, status_stream=sys.stderr)
    runner.open()
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGTERM, signal.SIGINT):
            previous[signum] = signal.signal(signum, lambda *_: runner.stop())
    try:
        _say(sys.stdout, json.dumps(runner.ready_info()))
        runner.run()
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        runner.close()
        if args.summary:
            runner.write_summary(args.summary)
        if runner.orphaned is not None:
            _say(sys.stderr, f"sitl_mock: stopping: {runner.orphaned}")
        _say(sys.stderr, runner.status_line())
        _say(sys.stdout, json.dumps({"event": "stopped", "virtual_time_s": fleet.t, "cpu_s": runner.cpu_s,
                                     "orphaned": runner.orphaned}))
    return 0


def _say(stream: Any, line: str) -> None:
    """One line, flushed; a reader that went away (the station died) silences the stream instead of raising."""
    import os

    try:
        stream.write(line + "\n")
        stream.flush()
    except (BrokenPipeError, ValueError):  # ValueError: the stream was closed
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), stream.fileno())


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl_mock", description="A simulated fleet of MAVLink vehicles.")
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ScenarioError as error:
        sys.stderr.write(f"sitl_mock: error: {error}\n")
        return 2
