"""``swarm-alloc bench station``: the ground station's decision cycle and replay speed, against real fleets.

Two measurements, each against a ``sitl_mock`` fleet running as a subprocess on loopback:

1. **Cycle latency** at ``--drones`` (50) drones × ``--classes`` (4) task classes: a mission like ``survey-10``
   widened to that many drones (and work) and classes (copies of its four, in other places), its fleet in
   lockstep so virtual time stands still while one cycle is timed. One cycle =
   telemetry snapshot → situation {a, b} → DTP under the estimate (experiment mode: the estimator's choice) →
   per-drone missions → every drone's upload acknowledged and its mission started; what the cycle leaves for after
   that (the last rating's commit with the estimator's state, the new cycle's question: chosen, answered, learned,
   stored — :meth:`~swarm_alloc.station.shell.Station.settle`) is timed on its own ("after"). Between two timed cycles
   the fleet flies ``--gap`` virtual seconds so that each cycle has new positions and new missions.
   p50 / p95 / max over ``--cycles`` cycles, and how much of a cycle planned the new one and uploaded it
   (situation, decision, missions, uploads) and how much learned the last answer and stored it; and where each
   cycle's time goes, part by part (:data:`PARTS`, which add up to the cycle, and :data:`SUBPARTS` within them):
   the calls of that one station timed (wrapped on its instances), p50, mean and mean share of a cycle. The
   widened mission learns with ``--estimator`` (default ``bayes``, the station's default: ``survey-10``'s own
   ``gaussian`` suits its ten drones, and at 200 its state per answer would be 24 covariances of 800 × 800).
2. **Replay speed** of ``survey-10`` (10 drones): ``--replay-s`` seconds of mission time replayed end to end
   (fleet, station, simulated operator, store, report), as simulated seconds per wall second.

Goals: cycle p95 < 0.25 s at 50 drones and < 1 s at 200 drones (issue 14; also at 10 classes); replay ≥ 150×
real time at 10 drones (issue 14; issue 6 asked 60×). In experiment mode the estimator's choice runs within its
budget: the figures say how much of the candidates it scored, on how many particles, and in how many cycles the
budget cut the work.
The machine is shared: run it twice and compare.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import re
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--drones", type=int, default=50, help="drones in the latency fleet (default: %(default)s)")
    parser.add_argument(
        "--classes",
        type=int,
        default=4,
        help="task classes (≥ 4: survey-10's four and copies of them; default: %(default)s)",
    )
    parser.add_argument(
        "--estimator",
        default="bayes",
        help="the widened mission's learner (default: %(default)s, the station's default)",
    )
    parser.add_argument("--cycles", type=int, default=20, help="timed cycles (default: %(default)s)")
    parser.add_argument(
        "--gap",
        type=float,
        default=15.0,
        metavar="S",
        help="virtual seconds flown between two timed cycles (default: %(default)s)",
    )
    parser.add_argument(
        "--replay-s",
        type=float,
        default=900.0,
        metavar="S",
        help="mission seconds of the survey-10 replay (default: %(default)s; 0 skips it)",
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def widened_mission_text(base: str, drones: int, classes: int | None = None) -> str:
    """``survey-10``'s text with ``drones`` drones (its ten kinds repeated on rings around the station),
    ``drones / 10`` times its initial work and, if ``classes`` exceeds its own count, copies of its classes
    (``survey-2``, …: the same kind of work in an area turned about the station, served and sensed by the drones
    that serve and sense the original)."""
    blocks = re.split(r"(?m)^(?=\[\[fleet\.drones\]\])", base.split("[[classes]]", 1)[0])
    head, kinds = blocks[0], blocks[1:]
    rest = "[[classes]]" + base.split("[[classes]]", 1)[1]
    if classes is not None:
        kinds, rest = _more_classes(kinds, rest, classes)
    out = [head]
    for k in range(drones):
        block = kinds[k % len(kinds)]
        ring, angle = divmod(k, 10)
        east = (40.0 + 25.0 * ring) * math.cos(2 * math.pi * angle / 10)
        north = (40.0 + 25.0 * ring) * math.sin(2 * math.pi * angle / 10)
        block = re.sub(r"(?m)^sysid = \d+", f"sysid = {k + 1}", block)
        block = re.sub(r'(?m)^name = "([a-z]+)-\d+"', rf'name = "\g<1>-{k + 1}"', block)
        block = re.sub(r"(?m)^home = \{.*\}", f"home = {{ east_m = {east:.1f}, north_m = {north:.1f} }}", block)
        out.append(block)
    scale = max(1, drones // 10)
    rest = re.sub(r"(?m)^initial_units = (\d+)", lambda m: f"initial_units = {int(m.group(1)) * scale}", rest)
    return "".join(out) + rest


def _more_classes(kinds: list[str], rest: str, classes: int) -> tuple[list[str], str]:
    """The drone blocks and the class part of a mission with its classes copied up to ``classes``."""
    parts = re.split(r"(?m)^(?=\[)", rest)
    own = [p for p in parts if p.startswith("[[classes]]")]
    tail = "".join(p for p in parts if not p.startswith("[[classes]]"))
    if classes < len(own):
        raise ValueError(f"classes: expected at least {len(own)} (the mission's own), got {classes}")
    names = [re.search(r'(?m)^name = "(.*)"', block).group(1) for block in own]  # type: ignore[union-attr]
    copies: dict[str, list[str]] = {name: [] for name in names}
    added = []
    for k in range(len(own), classes):
        block, name = own[k % len(own)], names[k % len(own)]
        copy = f"{name}-{k // len(own) + 1}"
        copies[name].append(copy)
        turn = 2 * math.pi * k / classes

        def turned(match: re.Match[str], turn: float = turn) -> str:
            east, north = float(match.group(1)), float(match.group(2))
            east, north = east * math.cos(turn) - north * math.sin(turn), east * math.sin(turn) + north * math.cos(turn)
            return f"area = {{ east_m = {east:.1f}, north_m = {north:.1f},"

        block = re.sub(r'(?m)^name = ".*"', f'name = "{copy}"', block)
        added.append(re.sub(r"(?m)^area = \{ east_m = (-?[\d.]+), north_m = (-?[\d.]+),", turned, block))

    def widen(match: re.Match[str]) -> str:
        listed = re.findall(r'"([^"]+)"', match.group(2))
        listed += [copy for name in listed for copy in copies.get(name, [])]
        return match.group(1) + "[" + ", ".join(f'"{name}"' for name in listed) + "]"

    kinds = [re.sub(r"(?m)^(capabilities = |senses = )\[(.*)\]", widen, block) for block in kinds]
    return kinds, "".join(own) + "".join(added) + tail


#: the parts of a timed cycle, in the order it runs them (they add up to the cycle), and what each one is
PARTS = {
    "look": "the fleet's telemetry taken in (Station.look)",
    "finish": "the last cycle ended: its review rated by the operator, learned, the estimator's state taken",
    "situation": "the situation {a, b} (planning.situation: smoothing, capacities)",
    "decide": "the decision core's plan (DecisionCore.decide: the estimate that plans, the experiment choice)",
    "store_plan": "the plan and the uploads stored (Store.record_plan, record_uploads)",
    "missions": "the plan turned into per-drone missions (planning.routes: units, routes, items)",
    "uploads": "every drone's mission uploaded and started (Flight.fly)",
    "question": "the rest of the new cycle (its question is asked after it)",
}
#: the parts within ``finish`` and ``decide``
SUBPARTS = {
    "learn": "finish: the estimator learns the rating (DecisionCore.learn)",
    "estimator_state": "finish (and after, for a question): the estimator's state for the store (Estimator.state)",
    "store_rating": "after: the rating and that state stored, committed (Store.record_rating)",
    "planning_estimate": (
        "decide: the estimate that plans chosen afresh (PlanningEstimate.choose; after a simulated operator's answer "
        "to a question, after the cycle: DecisionCore.refresh)"
    ),
    "choose": "decide: the estimator's experiment choice (choose: candidate plans, their scores)",
    "regret": "decide: the expected regret of the experiment, and the least any plan could have (DecisionCore."
    "expected_regret, regret_draws, least_expected_regret)",
    "compare": "after: a comparison chosen (DecisionCore.compare: the estimator's choose_comparison)",
    "learn_question": "after: the estimator learns the answer (DecisionCore.learn_question)",
    "store_event": "after (and in the cycle): an event stored, an answer with the estimator's state (record_event)",
}


#: the calls of the work a cycle leaves for after its missions are started (Station.settle), as in SUBPARTS
AFTER_PARTS = ("store_rating", "compare", "learn_question", "store_event", "estimator_state", "planning_estimate")


class _Parts:
    """Wall seconds spent in named calls of one station, summed per timed cycle: each call is wrapped on its
    instance (``wrap``), so only that station's calls count, and only between ``start`` and ``stop``."""

    def __init__(self) -> None:
        self.cycles: list[dict[str, float]] = []
        #: per cycle, the calls made after it (Station.settle: the last rating's commit, the question)
        self.after: list[dict[str, float]] = []
        self._now: dict[str, float] | None = None

    def wrap(self, owner: Any, name: str, part: str) -> None:
        function = getattr(owner, name)

        def add(started: float) -> None:
            if self._now is not None:
                self._now[part] = self._now.get(part, 0.0) + time.perf_counter() - started

        if asyncio.iscoroutinefunction(function):

            async def timed_async(*args: Any, **kwargs: Any) -> Any:
                started = time.perf_counter()
                try:
                    return await function(*args, **kwargs)
                finally:
                    add(started)

            setattr(owner, name, timed_async)
        else:

            def timed(*args: Any, **kwargs: Any) -> Any:
                started = time.perf_counter()
                try:
                    return function(*args, **kwargs)
                finally:
                    add(started)

            setattr(owner, name, timed)

    def start(self) -> None:
        self._now = {}

    def stop(self, total: float) -> None:
        """End a cycle of ``total`` wall seconds: its parts (:data:`PARTS`, :data:`SUBPARTS`) from the calls."""
        now, self._now = self._now or {}, None
        get = now.get
        parts = {
            "look": get("look", 0.0),
            "finish": get("finish", 0.0),
            "situation": get("situation", 0.0),
            "decide": get("decide", 0.0),
            "store_plan": get("record_plan", 0.0) + get("record_uploads", 0.0),
            "missions": get("fly", 0.0) - get("uploads", 0.0) - get("record_uploads", 0.0),
            "uploads": get("uploads", 0.0),
        }
        parts["question"] = get("start_cycle", 0.0) - sum(
            parts[k] for k in ("situation", "decide", "store_plan", "missions", "uploads")
        )
        parts.update({k: get(k, 0.0) for k in SUBPARTS})
        parts["other"] = total - sum(parts[k] for k in PARTS)
        self.cycles.append(parts)

    def stop_after(self, total: float) -> None:
        """End the work a cycle left for after its missions started (``total`` wall seconds): its calls."""
        now, self._now = self._now or {}, None
        calls = {k: now.get(k, 0.0) for k in AFTER_PARTS}
        calls["other"] = total - sum(calls.values())
        calls["total"] = total
        self.after.append(calls)

    def after_summary(self) -> dict[str, dict[str, float]]:
        """Per part of the work after the cycles: the median and the mean (s)."""
        return (
            {
                part: {
                    "p50_s": float(np.median([c[part] for c in self.after])),
                    "mean_s": float(np.mean([c[part] for c in self.after])),
                }
                for part in (*AFTER_PARTS, "other", "total")
            }
            if self.after
            else {}
        )

    def summary(self) -> dict[str, dict[str, float]]:
        """Per part: the median and the mean over the cycles (s), and the mean share of a cycle."""
        totals = [sum(c[k] for k in (*PARTS, "other")) for c in self.cycles]  # each cycle's wall time
        return {
            part: {
                "p50_s": float(np.median([c[part] for c in self.cycles])),
                "mean_s": float(np.mean([c[part] for c in self.cycles])),
                "share": float(
                    np.mean([c[part] / t if t > 0 else 0.0 for c, t in zip(self.cycles, totals, strict=True)])
                ),
            }
            for part in (*PARTS, "other", *SUBPARTS)
        }


def _instrument(station: Any, store: Any, parts: _Parts) -> None:
    """Wrap the calls of one station that make up a cycle's :data:`PARTS` and :data:`SUBPARTS`."""
    for name, part in (
        ("look", "look"),
        ("_finish_cycle", "finish"),
        ("_start_cycle", "start_cycle"),
        ("_situation", "situation"),
        ("_fly", "fly"),
    ):
        parts.wrap(station, name, part)
    parts.wrap(station.flight, "fly", "uploads")
    parts.wrap(station.core, "decide", "decide")
    parts.wrap(station.core, "learn", "learn")
    for name in ("expected_regret", "regret_draws", "least_expected_regret"):
        parts.wrap(station.core, name, "regret")
    parts.wrap(station.core, "compare", "compare")
    parts.wrap(station.core, "learn_question", "learn_question")
    parts.wrap(station.core.learner, "choose", "choose")
    parts.wrap(station.core.estimator, "state", "estimator_state")
    if station.core.planning is not None:
        parts.wrap(station.core.planning, "choose", "planning_estimate")
    for name, part in (
        ("record_plan", "record_plan"),
        ("record_uploads", "record_uploads"),
        ("record_rating", "store_rating"),
        ("record_event", "store_event"),
    ):
        parts.wrap(store, name, part)


async def _latency(mission: Any, scenario: Path, cycles: int, gap: float, workdir: Path) -> dict[str, Any]:
    from link import GroundLink
    from sitl_mock.process import start_fleet
    from swarm_alloc.station.operators import SimOperator
    from swarm_alloc.station.replay import REPLAY_POSITION_HZ, _meet_fleet
    from swarm_alloc.station.session import open_session, simulated_operator
    from swarm_alloc.station.shell import Station, StationSettings
    from swarm_alloc.station.store import Store

    model, _truth = simulated_operator(mission, mission.seed)
    with Store.open(workdir / "bench.db") as store:
        session = open_session(store, mission, seed=mission.seed, resume=False, config={"bench": True})
        async with GroundLink("udpin:127.0.0.1:0") as link:
            args = [
                "--scenario",
                str(scenario),
                "--gcs",
                f"127.0.0.1:{link.local_port}",
                "--lockstep",
                "--status-s",
                "0",
                "--rate",
                str(REPLAY_POSITION_HZ),
            ]
            with start_fleet(args, timeout=60.0) as fleet:
                driver = await _meet_fleet(link, mission)
                station = Station(
                    mission,
                    link=link,
                    driver=driver,
                    operator=SimOperator(model),
                    estimator=session.estimator,
                    store=store,
                    session_id=session.session_id,
                    seed=mission.seed,
                    truth=None,
                    duration_s=1e9,
                    settings=StationSettings(held_out=0),
                )
                parts = _Parts()
                _instrument(station, store, parts)
                for _ in range(5):
                    await driver.advance(1.0)
                    station.look()
                await station.replan("start")
                wall: list[float] = []
                after: list[float] = []
                planning: list[float] = []
                units: list[int] = []
                uploads: list[int] = []
                choices: list[dict[str, Any]] = []
                skipped = first_skipped = station.core.skipped_experiments
                for _ in range(cycles):
                    await driver.advance(gap)  # one request: the fleet flies the whole gap
                    station.look()
                    parts.start()
                    started = time.perf_counter()
                    record = await station.replan("bench", settle=False)  # ends when every new mission is started
                    wall.append(time.perf_counter() - started)
                    parts.stop(wall[-1])
                    # what the cycle left for after its missions started: the last rating's commit, the question
                    parts.start()
                    started = time.perf_counter()
                    await station.settle()
                    after.append(time.perf_counter() - started)
                    parts.stop_after(after[-1])
                    planning.append(record.replan_wall_s or 0.0)
                    units.append(record.units_planned)
                    uploads.append(sum(not u["skipped"] for u in record.uploads))
                    choice = getattr(session.estimator, "last_choice", None)
                    # an experiment not chosen leaves the estimator's last choice as it was
                    fresh = station.core.skipped_experiments == skipped
                    if choice is not None and hasattr(choice, "as_dict") and fresh:
                        choices.append(choice.as_dict())
                    skipped = station.core.skipped_experiments
                fleet.stop()
    seconds = np.array(wall)
    settled = np.array(after)
    return {
        "drones": mission.n,
        "classes": mission.m,
        "cycles": cycles,
        "p50_s": float(np.percentile(seconds, 50)),
        "p95_s": float(np.percentile(seconds, 95)),
        "max_s": float(seconds.max()),
        # after the missions started, not in the cycle: the last rating's commit, the new cycle's question
        "after_p50_s": float(np.percentile(settled, 50)),
        "after_p95_s": float(np.percentile(settled, 95)),
        "after_max_s": float(settled.max()),
        "with_after_p95_s": float(np.percentile(seconds + settled, 95)),
        "mean_units_planned": float(np.mean(units)),
        "mean_missions_uploaded": float(np.mean(uploads)),
        # the new cycle (situation → plan → uploads started) and, before it, learning the last answer and storing it
        "plan_and_upload_p50_s": float(np.percentile(planning, 50)),
        "learn_and_store_p50_s": float(np.percentile(seconds - np.array(planning), 50)),
        "choices": choices,
        # cycles whose experiment was not chosen: no plan's expected regret could be within the budget
        "experiments_skipped": skipped - first_skipped,
        "parts": parts.summary(),
        "parts_per_cycle": parts.cycles,  # the slow cycles' parts: what makes the p95
        "after_parts": parts.after_summary(),
        "after_parts_per_cycle": parts.after,
    }


def _replay_speed(seconds: float, workdir: Path, mode: str | None = None) -> dict[str, Any]:
    """Replay ``survey-10`` (in ``mode`` if given: the shipped file runs the experiment mode, whose estimator
    ``choose`` is the dearest step of a cycle) and time it."""
    from swarm_alloc.mission import find_mission
    from swarm_alloc.station.replay import run_replay

    source = find_mission("survey-10")
    if mode is not None:
        text = re.sub(r'(?m)^mode = ".*"', f'mode = "{mode}"', source.read_text())
        source = workdir / f"survey-10-{mode}.toml"
        source.write_text(text)
    out = workdir / f"replay-{mode or 'shipped'}"
    result = run_replay(str(source), seed=None, out_dir=out, duration=seconds, progress=False)
    timing = result.report["timing"]
    return {
        "mission": "survey-10",
        "mode": result.report["mission"]["mode"],
        "drones": result.report["mission"]["n"],
        "mission_s": seconds,
        "wall_s": timing["wall_s"],
        "station_loop_wall_s": timing["station_loop_wall_s"],
        "speed_x": timing["speed_x"],
        "speed_x_with_startup_and_report": seconds / timing["wall_s"],
        "cycles": result.report["summary"]["cycles"],
    }


def run(args: argparse.Namespace) -> int:
    from swarm_alloc.mission import find_mission, parse_mission
    from swarm_alloc.station.scenario_export import write_scenario

    figures: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench-station-") as tmp:
        workdir = Path(tmp)
        text = widened_mission_text(find_mission("survey-10").read_text(), args.drones, args.classes)
        text = re.sub(r'(?m)^estimator = ".*"', f'estimator = "{args.estimator}"', text)
        path = workdir / f"survey-{args.drones}x{args.classes}.toml"
        path.write_text(text)
        mission = parse_mission(text, str(path))
        note = None
        try:
            from swarm_alloc.learning.estimators import make_estimator
            from swarm_alloc.learning.value_model import prior_matrix

            make_estimator(mission.learning.estimator, mission.m, mission.n, prior=prior_matrix(mission))
        except (ValueError, ArithmeticError) as error:
            note = f"estimator {mission.learning.estimator!r} fails at this size ({error}); timed with 'seed'"
            text = re.sub(r'(?m)^estimator = ".*"', 'estimator = "seed"', text)
            path.write_text(text)
            mission = parse_mission(text, str(path))
        scenario = workdir / "scenario.toml"
        write_scenario(mission, scenario)
        figures["cycle"] = asyncio.run(_latency(mission, scenario, args.cycles, args.gap, workdir))
        figures["cycle"]["estimator"] = mission.learning.estimator
        figures["cycle"]["mode"] = mission.learning.mode
        figures["cycle"]["note"] = note
        if args.replay_s > 0:
            figures["replay"] = _replay_speed(args.replay_s, workdir)
            figures["replay_normal_mode"] = _replay_speed(args.replay_s, workdir, "normal")
    if args.json:
        print(json.dumps(figures, indent=1))
        return 0
    from rich.console import Console
    from rich.table import Table

    cycle = figures["cycle"]
    table = Table(title="bench station (a shared 2-core machine: figures are noisy)")
    table.add_column("measure")
    table.add_column("value", justify="right")
    table.add_column("goal", justify="right")
    table.add_row(
        f"decision cycle, {cycle['drones']} drones × {cycle['classes']} classes, p50", f"{cycle['p50_s']:.3f} s", ""
    )
    table.add_row("decision cycle p95", f"{cycle['p95_s']:.3f} s", "< 0.25 s" if cycle["drones"] <= 50 else "< 1 s")
    table.add_row("decision cycle max", f"{cycle['max_s']:.3f} s", "")
    table.add_row(
        "after the cycle (last rating's commit, question) p50 / p95 / max",
        f"{cycle['after_p50_s']:.3f} / {cycle['after_p95_s']:.3f} / {cycle['after_max_s']:.3f} s",
        "",
    )
    table.add_row("cycle + after, p95", f"{cycle['with_after_p95_s']:.3f} s", "")
    table.add_row(
        "… p50 of: plan + uploads / learn the last answer + store it",
        f"{cycle['plan_and_upload_p50_s']:.3f} / {cycle['learn_and_store_p50_s']:.3f} s",
        "",
    )
    if cycle["choices"]:
        picks = cycle["choices"]
        hit = sum(c["budget_hit"] for c in picks)
        table.add_row(
            "experiment choice p50 (plans scored × particles; budget hit)",
            f"{np.median([c['wall_s'] for c in picks]):.3f} s ({picks[-1]['plans_evaluated']}/"
            f"{picks[-1]['plans']} × {picks[-1]['particles']}; {hit}/{len(picks)})",
            "",
        )
    table.add_row("experiments not chosen (no plan could fly within the budget)",
                  f"{cycle['experiments_skipped']} of {cycle['cycles']} cycles", "")
    table.add_row(
        "units planned / missions uploaded per cycle",
        f"{cycle['mean_units_planned']:.0f} / {cycle['mean_missions_uploaded']:.0f}",
        "",
    )
    for key in ("replay", "replay_normal_mode"):
        if key not in figures:
            continue
        replay = figures[key]
        table.add_row(
            f"replay speed, {replay['mission']} ({replay['drones']} drones, {replay['mission_s']:.0f} s,"
            f" {replay['mode']} mode, {replay['cycles']} cycles)",
            f"{replay['speed_x']:.0f}× real time",
            "≥ 150×",
        )
        table.add_row(
            "… including fleet start-up and the report", f"{replay['speed_x_with_startup_and_report']:.0f}×", ""
        )
    console = Console()
    console.print(table)
    parts = Table(title="where a cycle's time goes (p50 s, mean share of a cycle; indented: within the part above)")
    parts.add_column("part")
    parts.add_column("p50 s", justify="right")
    parts.add_column("share", justify="right")
    parts.add_column("what")
    inside = {
        "finish": ("learn", "estimator_state"),
        "decide": ("planning_estimate", "choose", "regret"),
    }
    for part, what in [*PARTS.items(), ("other", "the rest of the cycle (the event loop, the record)")]:
        figure = cycle["parts"][part]
        parts.add_row(part, f"{figure['p50_s']:.3f}", f"{figure['share']:.0%}", what)
        for sub in inside.get(part, ()):
            figure = cycle["parts"][sub]
            parts.add_row(
                f"  {sub}", f"{figure['p50_s']:.3f}", f"{figure['share']:.0%}", SUBPARTS[sub].split(": ", 1)[1]
            )
    for part, figure in cycle["after_parts"].items():
        what = "the work after the cycle, in all" if part == "total" else SUBPARTS.get(part, "the rest of it")
        parts.add_row(f"after: {part}", f"{figure['p50_s']:.3f}", "", what.split(": ", 1)[-1])
    console.print(parts)
    console.print(
        f"cycle estimator: {cycle['estimator']} ({cycle['mode']} mode)"
        + (f" — {cycle['note']}" if cycle["note"] else "")
    )
    return 0
