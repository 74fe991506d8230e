"""Replays: a mission flown end to end by the simulated fleet, the ground station and the simulated operator.

``run_replay(mission, seed=S, out_dir=DIR)``:

1. writes the fleet's scenario from the mission file (``scenario.toml``, :mod:`swarm_alloc.mission.scenario_export`);
2. opens the station's link on a free loopback port (recording ``session.tlog``) and starts ``sitl_mock`` as a
   subprocess in ``--lockstep`` mode talking to it;
3. runs :class:`~swarm_alloc.station.shell.Station` with a :class:`~swarm_alloc.station.clock.LockstepDriver` — the
   station's clock is the fleet's virtual time, advanced step by step as fast as the machine allows — and the
   mission's simulated operator, persisting into ``station.db``. The link's timers run on that virtual time too
   (its clock is the driver's ``FakeClock``, the fleet runs ``--virtual-timers``), and the station's link calls
   let it pass while they wait (:class:`~swarm_alloc.station.clock.PacedLink`): a timeout costs no wall time;
4. stops the fleet (which writes ``fleet-summary.json``: the truth over time, units done and by whom), and writes
   ``report.json`` + ``report.html`` (:mod:`swarm_alloc.station.report`) and each drone's last mission as QGC WPL 110
   (``missions/drone-<sysid>.waypoints``) and QGC ``.plan``.

The same mission and seed give the same ``report.json`` apart from its ``timing`` section (and each cycle's
``replan_wall_s``): virtual time only moves when the station says so, no timer of the station, the link or the
fleet reads the wall clock, every random stream is seeded, and wall-clock figures live in ``timing``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarm_alloc.errors import InputFileError
from swarm_alloc.station.operators import SimOperator
from swarm_alloc.station.session import Console, open_session, resolve_mission, simulated_operator
from swarm_alloc.station.shell import CycleRecord
from swarm_alloc.station.store import Store


@dataclass
class ReplayResult:
    """What a replay produced: the report (as written), its files, and the wall time it took."""

    out_dir: Path
    report: dict[str, Any]
    json_path: Path
    html_path: Path
    wall_s: float
    files: list[Path] = field(default_factory=list)


def run_replay(
    mission_ref: str,
    *,
    seed: int | None,
    out_dir: Path,
    duration: float | None = None,
    progress: bool = True,
    settings: Any | None = None,
    log: Callable[[str], None] | None = None,
    operator: Any | None = None,
    console: Console | None = None,
    fleet: str = "sitl_mock",
    arducopter: str | None = None,
    speedup: float = 10.0,
    first_instance: int = 0,
    chaos: Any | None = None,
    models_from: Path | None = None,
) -> ReplayResult:
    """Replay the mission (a path or a built-in name) with ``seed`` into ``out_dir``; see the module docstring.

    ``models_from``: a station database whose kept models (the simulated operator's, on this mission) the session
    may switch to, as a ``gcs`` session does from its own database (a replay's own database starts empty).

    ``fleet``: ``"sitl_mock"`` (lockstep, repeatable) or ``"arducopter"`` — ArduCopter SITL vehicles
    (``arducopter``: the binary, default from ``SWARM_ALLOC_ARDUCOPTER``) at ``speedup`` × real time, instances
    from ``first_instance`` (:mod:`swarm_alloc.station.real_replay` says what that changes)."""
    if fleet not in ("sitl_mock", "arducopter"):
        raise InputFileError("--fleet", "", "sitl_mock or arducopter", fleet)
    mission = resolve_mission(mission_ref)
    seed = mission.seed if seed is None else int(seed)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputFileError(str(out_dir), "", "a folder to write the replay into (it is a file)")
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("station.db", "station.db-wal", "station.db-shm", "session.tlog", "fleet-summary.json"):
        (out_dir / stale).unlink(missing_ok=True)
    kept = None
    if models_from is not None:
        with Store.open(models_from) as earlier:
            kept = earlier.models("sim", mission.name, shape=(mission.m, mission.n))
    started = time.perf_counter()
    if fleet == "arducopter":
        from swarm_alloc.station.real_replay import replay_arducopter

        run = asyncio.run(
            replay_arducopter(
                mission,
                seed,
                out_dir,
                duration,
                progress,
                settings,
                log,
                arducopter=arducopter,
                speedup=speedup,
                first_instance=first_instance,
                operator=operator,
                console=console,
                chaos=chaos,
            )
        )
    else:
        run = asyncio.run(
            _replay(
                mission, seed, out_dir, duration, progress, settings, log, operator=operator, console=console, kept=kept
            )
        )
    wall = time.perf_counter() - started
    report = build_report(mission, seed, run, wall)
    from swarm_alloc.station.report import write_report

    json_path, html_path = write_report(out_dir, report)
    report["timing"]["wall_s_with_report"] = time.perf_counter() - started
    files = [json_path, html_path, out_dir / "session.tlog", out_dir / "station.db", *run.mission_files]
    return ReplayResult(out_dir, report, json_path, html_path, wall, files)


@dataclass
class _Run:
    station: Any
    records: list[Any]
    summary: dict[str, Any]
    mission_files: list[Path]
    fleet_status: int | None
    lockstep_steps: int
    sim_s: float
    loop_wall_s: float
    #: a real-autopilot fleet's description (None: the lockstep sitl_mock fleet)
    fleet: dict[str, Any] | None = None
    #: lockstep advances made while link calls waited, advances started ahead, and barriers asked for (None: not a
    #: lockstep fleet)
    wait_steps: int | None = None
    steps_ahead: int | None = None
    barriers: int | None = None


async def _replay(
    mission: Any,
    seed: int,
    out_dir: Path,
    duration: float | None,
    progress: bool,
    settings: Any | None,
    log: Callable[[str], None] | None,
    operator: Any | None = None,
    console: Console | None = None,
    kept: Any | None = None,
) -> _Run:
    from link import GroundLink
    from link.clock import FakeClock
    from sitl_mock.process import start_fleet
    from swarm_alloc.station.clock import PacedLink
    from swarm_alloc.station.scenario_export import write_scenario
    from swarm_alloc.station.shell import Station

    scenario_path = out_dir / "scenario.toml"
    write_scenario(mission, scenario_path, seed=seed)
    summary_path = out_dir / "fleet-summary.json"
    model, truth = simulated_operator(mission, seed)
    total = mission.timing.duration_s if duration is None else float(duration)
    with Store.open(out_dir / "station.db") as store:
        session = open_session(store, mission, seed=seed, resume=False, config={"replay": True, "seed": seed})
        clock = FakeClock()
        async with GroundLink("udpin:127.0.0.1:0", tlog=out_dir / "session.tlog", clock=clock) as link:
            fleet_args = [
                "--scenario",
                str(scenario_path),
                "--gcs",
                f"127.0.0.1:{link.local_port}",
                "--lockstep",
                "--virtual-timers",
                "--seed",
                str(seed),
                "--summary",
                str(summary_path),
                "--rate",
                str(REPLAY_POSITION_HZ),
                "--status-s",
                "0",
                "--no-stream",
                ",".join(REPLAY_STREAMS_OFF),
                *(["--shared-socket"] if _clean_link(mission) else []),
            ]
            with start_fleet(fleet_args) as fleet:
                driver = await _meet_fleet(link, mission, clock)
                with _progress(progress, total) as advance:
                    station = Station(
                        mission,
                        link=PacedLink(link, driver),
                        driver=driver,
                        operator=operator or SimOperator(model),
                        estimator=session.estimator,
                        store=store,
                        session_id=session.session_id,
                        seed=seed,
                        truth=truth,
                        duration_s=total,
                        settings=settings or replay_settings(mission),
                        on_step=advance,
                        log=log,
                        kept_models=kept,
                    )
                    loop_started = time.perf_counter()
                    async with console(station) if console is not None else contextlib.nullcontext():
                        records = await station.run()
                    loop_wall = time.perf_counter() - loop_started
                mission_files = _export_missions(station, out_dir / "missions")
                status = fleet.stop()
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    return _Run(
        station,
        records,
        summary,
        mission_files,
        status,
        driver.steps,
        driver.now(),
        loop_wall,
        wait_steps=driver.wait_steps,
        steps_ahead=driver.steps_ahead,
        barriers=driver.barriers,
    )


def replay_settings(mission: Any) -> Any:
    """The station's settings for a replay: 1 s lockstep steps; 2 s when the link drops or delays packets (fewer
    looks; longer steps would burst more telemetry than the station's socket buffers hold)."""
    from swarm_alloc.station.shell import StationSettings

    faults = mission.faults
    lossy = faults.loss > 0 or faults.duplicate > 0 or faults.reorder > 0 or faults.delay_ms > 0
    return StationSettings(step_s=2.0, min_cycle_s=10.0) if lossy else StationSettings()


def _clean_link(mission: Any) -> bool:
    """Whether the mission's link loses, duplicates, reorders, delays and blacks out nothing. Then the fleet
    serves every vehicle from one socket (``--shared-socket``): the station receives the same packets in the same
    order, in a third of the datagrams (each one costs a send, a wake-up and a receive on both sides); a faulty
    link keeps one socket — one fault model — per vehicle."""
    faults = mission.faults
    return not (faults.loss or faults.duplicate or faults.reorder or faults.delay_ms or faults.blackouts)


async def _meet_fleet(link: Any, mission: Any, clock: Any | None = None) -> Any:
    """Wait for the fleet's first HEARTBEATs and return the lockstep driver (on ``clock``, the link's
    ``FakeClock`` of a fleet with virtual timers; None: a link on the wall clock).

    In lockstep the fleet sends one HEARTBEAT per vehicle at t = 0 and then waits; on a lossy link some are
    lost. On the wall clock the vehicles are waited for 3 s each; with a clock, once one is heard (within
    ``_FIRST_HEARTBEAT_WALL_S``: the fleet process is up) a barrier brings in the others that came through. The
    vehicles not heard yet are then waited for while advancing virtual time a second at a time (at most
    ``_MEET_S``). Vehicles never heard count as lost from the start.
    """
    from link import LinkError
    from swarm_alloc.errors import StationError
    from swarm_alloc.station.clock import LockstepDriver

    sysids = [d.sysid for d in mission.drones]
    if clock is None:
        found = await asyncio.gather(*(link.wait_vehicle(s, timeout=3.0) for s in sysids), return_exceptions=True)
        for result in found:
            if isinstance(result, BaseException) and not isinstance(result, LinkError):
                raise result
    else:  # the link's clock stands still: these wait for the first HEARTBEAT in wall time
        waits = [asyncio.ensure_future(link.wait_vehicle(s, timeout=_MEET_S)) for s in sysids]
        try:
            await asyncio.wait(waits, timeout=_FIRST_HEARTBEAT_WALL_S, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for wait in waits:
                wait.cancel()
            await asyncio.gather(*waits, return_exceptions=True)
    if not link.vehicles():
        raise StationError(f"no vehicle of the replay's fleet answered ({', '.join(map(str, sysids))})")
    doomed = {f.sysid for f in mission.faults.vehicle_lost}
    doomed |= {s for b in mission.faults.blackouts for s in (b.sysids or sysids)}

    def driver_for(heard: list[int]) -> LockstepDriver:
        avoid = [s for s in sysids if s in doomed or s not in heard]
        order = heard + [s for s in sysids if s not in heard]
        if clock is None:
            return LockstepDriver(link, order, avoid=avoid)
        return LockstepDriver(
            link, order, avoid=avoid, clock=clock, packets_out=lambda: link.stats().packets_out, link_input=link
        )

    if clock is not None:
        await driver_for([s for s in sysids if s in link.vehicles()]).sync()  # every HEARTBEAT of t = 0 is in
    driver = driver_for([s for s in sysids if s in link.vehicles()])
    waited = 0.0
    while waited < _MEET_S and not set(sysids) <= link.vehicles().keys():  # one snapshot of the fleet per look
        await driver.advance(1.0)
        waited += 1.0
    return driver


#: GLOBAL_POSITION_INT per virtual second in replays: the station looks once a second, more only costs time
REPLAY_POSITION_HZ = 1.0
#: telemetry the station never reads (GPS_RAW_INT, HOME_POSITION) or reads twice (BATTERY_STATUS repeats the
#: battery of SYS_STATUS), not streamed in replays: ~20 % fewer packets to build, send, decode and record
REPLAY_STREAMS_OFF = ("GPS_RAW_INT", "HOME_POSITION", "BATTERY_STATUS")
#: how long (virtual s) a replay waits for vehicles whose first HEARTBEAT was lost
_MEET_S = 5.0
#: how long (wall s) a replay waits for the first HEARTBEAT of its fleet (a process that is up already)
_FIRST_HEARTBEAT_WALL_S = 10.0


class _progress:
    """A rich progress bar over mission time (or nothing)."""

    def __init__(self, enabled: bool, total: float) -> None:
        self.enabled = enabled
        self.total = total
        self._bar: Any = None
        self._task: Any = None

    def __enter__(self) -> Callable[[float], None]:
        if not self.enabled:
            return lambda _t: None
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self._bar = Progress(
            TextColumn("replay"),
            BarColumn(),
            TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
            TimeElapsedColumn(),
            transient=True,
        )
        self._bar.start()
        self._task = self._bar.add_task("mission", total=self.total)
        return lambda t: self._bar.update(self._task, completed=t)

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()


def _export_missions(station: Any, folder: Path) -> list[Path]:
    """Each drone's last uploaded mission as QGC WPL 110 (``drone-<sysid>.waypoints``) and QGC ``.plan``."""
    from swarm_alloc.mission import write_mission_files
    from swarm_alloc.planning.routes import MissionPlan

    missions = tuple(mission for _sysid, mission in sorted(station.last_missions.items()))
    if not missions:
        return []
    return write_mission_files(station.mission, MissionPlan(missions, (0,) * station.m), folder)


def _truth_series(history: list[dict[str, Any]], times: list[float], m: int) -> list[list[float]]:
    """The fleet's true open units per class (m,) in force at each of ``times`` (ascending), from its truth
    history (ascending ``t``); NaN before the first entry. One pass over both."""
    out: list[list[float]] = []
    current: list[float] = [math.nan] * m
    k = 0
    for t in times:
        while k < len(history) and history[k]["t"] <= t + 1e-9:
            current = [float(v) for v in history[k]["demand"]][:m]
            k += 1
        out.append(current)
    return out


def build_report(mission: Any, seed: int, run: _Run, wall_s: float) -> dict[str, Any]:
    """The ``report.json`` content of a replay (see :mod:`swarm_alloc.station.report`)."""
    station = run.station
    m = mission.m
    history = run.summary.get("truth", [])
    times = [t for t, _raw, _smooth in station.series]
    raw = [r for _t, r, _s in station.series]
    smoothed = [s for _t, _r, s in station.series]
    truth = _truth_series(history, times, m)
    cycles = []
    for record in run.records:
        data = record.as_json()
        span = [k for k, t in enumerate(times) if record.t_start - 1e-9 <= t <= (record.t_end or record.t_start) + 1e-9]
        data["demand_rmse_raw"] = _rmse([raw[k] for k in span], [truth[k] for k in span])
        data["demand_rmse_smoothed"] = _rmse([smoothed[k] for k in span], [truth[k] for k in span])
        data["demand_truth"] = truth[span[0]] if span else None
        data["demand_raw"] = raw[span[0]] if span else None
        data["demand_smoothed"] = smoothed[span[0]] if span else None
        data.pop("replan_wall_s", None)
        cycles.append(data)
    answers = [r.rating for r in run.records]
    last = run.records[-1] if run.records else None
    units = run.summary.get("units", [])
    lost = sorted(sysid for sysid, track in station.tracks.items() if track.lost)
    lost_episodes = sum(e["kind"] == "vehicle_lost" for e in station.events)
    summary = {
        "cycles": len(run.records),
        "ratings_good": answers.count("good"),
        "ratings_bad": answers.count("bad"),
        "ratings_skip": answers.count("skip"),
        "ratings_lost": answers.count("lost"),
        "first_coincidence": run.records[0].coincidence if run.records else None,
        "final_coincidence": last.coincidence if last else None,
        "final_regret": last.regret if last else None,
        "final_angle_deg": last.angle_deg if last else None,
        "units_done_fleet": sum(1 for u in units if u.get("done_by") is not None),
        "units_total": len(units),
        "units_done_seen_by_station": sum(r.units_done for r in run.records),
        "uploads": sum(len(r.uploads) for r in run.records),
        "upload_retries": sum(r.retries for r in run.records),
        "failed_uploads": sum(r.failed_uploads for r in run.records),
        "lost_drones": lost,
        "lost_episodes": lost_episodes,
        "demand_rmse_raw": _rmse(raw, truth),
        "demand_rmse_smoothed": _rmse(smoothed, truth),
        "triggers": {k: sum(r.trigger == k for r in run.records) for k in sorted({r.trigger for r in run.records})},
        "mission_time_s": run.sim_s,
        **learning_summary(run.records),
    }
    replans = [r.replan_wall_s for r in run.records if r.replan_wall_s is not None]
    timing = {
        "wall_s": wall_s,
        "station_loop_wall_s": run.loop_wall_s,
        "speed_x": run.sim_s / run.loop_wall_s if run.loop_wall_s > 0 else None,
        "lockstep_steps": run.lockstep_steps,
        "lockstep_wait_steps": run.wait_steps,
        "lockstep_steps_ahead": run.steps_ahead,
        "lockstep_barriers": run.barriers,
        "plan_and_upload_wall_s_p50": float(np.percentile(replans, 50)) if replans else None,
        "plan_and_upload_wall_s_p95": float(np.percentile(replans, 95)) if replans else None,
        "fleet_exit_status": run.fleet_status,
    }
    homes = {d.sysid: [d.home.lat, d.home.lon] for d in mission.drones}
    sites = [
        {"class": u.class_index, "lat": u.position.lat, "lon": u.position.lon, "done_by": station.done_by.get(u.uid)}
        for u in station.units.values()
    ]
    routes = {sysid: track.route for sysid, track in station.tracks.items()}
    report: dict[str, Any] = {
        "mission": {
            "name": mission.name,
            "sha256": _sha(mission.path),
            "seed": seed,
            "m": mission.m,
            "n": mission.n,
            "class_names": [c.name for c in mission.classes],
            "sysids": [d.sysid for d in mission.drones],
            "estimator": station.estimator.name,
            "mode": mission.learning.mode,
            "duration_s": run.sim_s,
        },
        "summary": summary,
        "cycles": cycles,
        "demand": {"t": times, "raw": raw, "smoothed": smoothed, "truth": truth},
        "map": {"homes": homes, "sites": sites, "routes": routes},
        "events": station.events,
        "timing": timing,
    }
    if run.fleet is not None:
        report["fleet"] = run.fleet
    return report


def learning_summary(records: Sequence[CycleRecord]) -> dict[str, Any]:
    """How learning went, from the cycle records: held-out regret of the prior (the first cycle's estimate), at
    the end and the worst on the way; the mean regret of the plans flown (weighted by their units, on the field's
    situation); experiments flown, questions about plans not flown (by answer), corrections."""
    held = [r.regret for r in records if r.regret is not None]
    flown = [(r.plan_regret, r.units_planned) for r in records if r.plan_regret is not None and r.units_planned]
    units = sum(u for _, u in flown)
    answers: dict[str, int] = {}
    for record in records:
        for question in record.questions:
            key = f"{question.kind}:{question.answer}"
            answers[key] = answers.get(key, 0) + 1
    return {
        "prior_regret": held[0] if held else None,
        "worst_regret": max(held) if held else None,
        "mean_flown_regret": sum(p * u for p, u in flown) / units if units else None,
        "experiments_flown": sum(r.experiment for r in records),
        "questions": sum(len(r.questions) for r in records),
        "question_answers": dict(sorted(answers.items())),
        "corrections": sum(r.corrected_from is not None for r in records),
    }


def _sha(path: str) -> str:
    from swarm_alloc.station.session import mission_digest

    return mission_digest(path)


def _rmse(values: list[list[float | None]], truth: list[list[float]]) -> float | None:
    errors = []
    for row, true_row in zip(values, truth, strict=True):
        for v, t in zip(row, true_row, strict=False):
            if v is not None and t is not None and math.isfinite(v) and math.isfinite(t):
                errors.append((v - t) ** 2)
    return float(math.sqrt(sum(errors) / len(errors))) if errors else None


def print_summary(result: ReplayResult) -> None:
    """The one-screen summary of a replay (rich)."""
    from rich.console import Console
    from rich.table import Table

    report = result.report
    summary = report["summary"]
    timing = report["timing"]
    mission = report["mission"]
    console = Console()
    table = Table(
        title=f"replay of “{mission['name']}”, seed {mission['seed']}: {mission['m']} classes × "
        f"{mission['n']} drones, estimator {mission['estimator']} ({mission['mode']} mode)"
    )
    table.add_column("what")
    table.add_column("value", justify="right")

    def fmt(value: Any, spec: str = ".3f") -> str:
        return "–" if value is None else format(value, spec)

    rows = [
        ("decision cycles", str(summary["cycles"])),
        ("triggers", ", ".join(f"{k} {v}" for k, v in summary["triggers"].items())),
        (
            "ratings good / bad / skip / lost",
            " / ".join(str(summary[f"ratings_{k}"]) for k in ("good", "bad", "skip", "lost")),
        ),
        ("coincidence first → final", f"{fmt(summary['first_coincidence'])} → {fmt(summary['final_coincidence'])}"),
        (
            "held-out regret prior → final (worst)",
            f"{fmt(summary['prior_regret'])} → {fmt(summary['final_regret'])} ({fmt(summary['worst_regret'])})",
        ),
        ("mean regret of the plans flown", fmt(summary["mean_flown_regret"])),
        (
            "experiments flown · questions (not flown) · corrections",
            f"{summary['experiments_flown']} · {summary['questions']} · {summary['corrections']}",
        ),
        ("final angle to the true matrix", f"{fmt(summary['final_angle_deg'], '.1f')}°"),
        ("work units done (fleet) / total", f"{summary['units_done_fleet']} / {summary['units_total']}"),
        (
            "uploads (retries, failed)",
            f"{summary['uploads']} ({summary['upload_retries']}, {summary['failed_uploads']})",
        ),
        (
            "drones lost at the end (episodes)",
            f"{', '.join(map(str, summary['lost_drones'])) or 'none'} ({summary.get('lost_episodes', 0)})",
        ),
        (
            "demand RMSE raw → smoothed",
            f"{fmt(summary['demand_rmse_raw'], '.2f')} → {fmt(summary['demand_rmse_smoothed'], '.2f')} units",
        ),
        (
            "mission time / wall time",
            f"{summary['mission_time_s']:.0f} s / {timing['wall_s']:.1f} s"
            f" ({fmt(timing['speed_x'], '.0f')}× real time)",
        ),
    ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
    console.print(
        f"report: {result.html_path}  ·  data: {result.json_path}  ·  tlog: {result.out_dir / 'session.tlog'}"
    )
