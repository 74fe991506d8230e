"""A replay on real autopilots: the mission flown by ArduCopter SITL vehicles the replay starts itself.

What changes against the ``sitl_mock`` replay (:mod:`swarm_alloc.station.replay`):

- **pace** — ArduPilot's SITL runs on its own clock, ``speedup`` × real time; it cannot be held step by step, so
  the station's clock is wall time × ``speedup`` (:class:`~swarm_alloc.station.clock.RealTimeDriver`) and two
  runs of the same seed differ in their timing (and so in what was done when): ``report.json`` says
  ``"lockstep": false``.
- **demand** — the vehicles report no demand (nothing sends ``NAMED_VALUE_FLOAT demand.k``): the work is the
  mission's own sites (its work units), and there is no truth to score sensed demand against (the demand RMSEs
  are null).
- **units done** — counted as the station saw them (MISSION_ITEM_REACHED and the vehicle passing on), as there
  is no fleet summary to check them against.
- **faults** — of the mission's ``[faults]`` only ``loss`` applies: a :class:`LossyRelay` between the vehicles
  and the station loses that share of the datagrams each way; the others (duplicates, reordering, delays,
  vehicles lost, blackouts, sensor failures) are the simulated fleet's and are not applied.

The mission's drones are flown as ArduPilot vehicles (``flavor = "ardupilot"``: item 0 home, the GUIDED → arm →
takeoff → AUTO start) whatever their flavor in the file.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from swarm_alloc.station.arducopter_fleet import ArduCopterFleet, LossyRelay, find_arducopter

#: what a test may do to the fleet at each station step (kill a vehicle, …): (station time, fleet)
Chaos = Callable[[float, ArduCopterFleet], None]


def as_ardupilot(mission: Any) -> Any:
    """The mission with every drone an ArduPilot one."""
    drones = tuple(dataclasses.replace(d, flavor="ardupilot") for d in mission.drones)
    return dataclasses.replace(mission, drones=drones)


def real_settings(speedup: float) -> Any:
    """Station settings for a real-time fleet at ``speedup``: a drone is lost after 3 s of wall-clock silence
    (at least the usual 5 s of station time)."""
    from swarm_alloc.station.shell import StationSettings

    return StationSettings(lost_after_s=max(5.0, 3.0 * speedup))


async def replay_arducopter(
    mission: Any,
    seed: int,
    out_dir: Path,
    duration: float | None,
    progress: bool,
    settings: Any | None,
    log: Callable[[str], None] | None,
    *,
    arducopter: str | None,
    speedup: float,
    first_instance: int = 0,
    operator: Any | None = None,
    console: Any | None = None,
    chaos: Chaos | None = None,
) -> Any:
    """Fly ``mission`` on ArduCopter SITL vehicles (module docstring); returns the replay's run record."""
    from link import GroundLink, LinkError
    from link.streams import StreamKeeper
    from swarm_alloc.errors import StationError
    from swarm_alloc.station.clock import RealTimeDriver
    from swarm_alloc.station.operators import SimOperator
    from swarm_alloc.station.replay import _progress, _Run
    from swarm_alloc.station.session import open_session, simulated_operator
    from swarm_alloc.station.shell import Station
    from swarm_alloc.station.store import Store

    binary = find_arducopter(arducopter)
    mission = as_ardupilot(mission)
    model, truth = simulated_operator(mission, seed)
    total = mission.timing.duration_s if duration is None else float(duration)
    say = log or (lambda _line: None)
    with Store.open(out_dir / "station.db") as store:
        session = open_session(store, mission, seed=seed, resume=False,
                               config={"replay": True, "seed": seed, "fleet": "arducopter", "speedup": speedup})
        if session.note is not None:
            say(session.note)
        async with GroundLink("udpin:127.0.0.1:0", tlog=out_dir / "session.tlog") as link, StreamKeeper(link):
            port = link.local_port
            if port is None:  # pragma: no cover - a udpin link always has a port
                raise StationError("the station's link has no port")
            loss = float(mission.faults.loss)
            relay = LossyRelay(("127.0.0.1", port), loss, seed) if loss > 0 else None
            gcs_port = port if relay is None else relay.port
            with contextlib.ExitStack() as stack, ArduCopterFleet(
                binary, mission, ("127.0.0.1", gcs_port), speedup=speedup, first_instance=first_instance
            ) as fleet:
                if relay is not None:
                    stack.callback(relay.close)
                sysids = [d.sysid for d in mission.drones]
                found = await asyncio.gather(*(link.wait_vehicle(s, timeout=30.0) for s in sysids),
                                             return_exceptions=True)
                heard = [s for s, r in zip(sysids, found, strict=True) if not isinstance(r, BaseException)]
                for result in found:
                    if isinstance(result, BaseException) and not isinstance(result, LinkError):
                        raise result
                if not heard:
                    raise StationError(f"no ArduCopter vehicle of the replay answered ({binary})")
                driver = RealTimeDriver(speedup=speedup)

                def step(t: float) -> None:
                    advance(t)
                    if chaos is not None:
                        chaos(t, fleet)

                with _progress(progress, total) as advance:
                    station = Station(
                        mission, link=link, driver=driver, operator=operator or SimOperator(model),
                        estimator=session.estimator, store=store, session_id=session.session_id, seed=seed,
                        truth=truth, duration_s=total, settings=settings or real_settings(speedup), on_step=step,
                        log=log,
                    )
                    loop_started = time.perf_counter()
                    async with console(station) if console is not None else contextlib.nullcontext():
                        records = await station.run()
                    loop_wall = time.perf_counter() - loop_started
                from swarm_alloc.station.replay import _export_missions

                mission_files = _export_missions(station, out_dir / "missions")
                statuses = fleet.stop()
    end = driver.now()
    units = [{"uid": u.uid, "class": u.class_index, "done_by": station.done_by.get(u.uid)}
             for u in station.units.values() if u.appear_s <= end + 1e-9]
    fleet_info = {
        "kind": "arducopter", "binary": binary.name, "speedup": speedup, "lockstep": False,
        "pace": f"real time × {speedup:g} (the autopilots' own clocks; not repeatable step for step)",
        "demand_truth": None,
        "sensed_demand": "none (the vehicles report no demand.k): the mission's sites are the work",
        "units_done_from": "the station's view (MISSION_ITEM_REACHED and passing on); no fleet summary",
        "vehicles_heard": heard, "exit_status": {str(k): v for k, v in statuses.items()},
        "link_loss": loss,
        "relay": None if relay is None else {"passed": dict(relay.passed), "dropped": dict(relay.dropped)},
        "notes": [n for n in (session.note,) if n],
    }
    return _Run(station, records, {"units": units}, mission_files, 0, 0, end, loop_wall, fleet=fleet_info)


__all__ = ["as_ardupilot", "real_settings", "replay_arducopter"]
