"""Putting a ground-station session together: the store, the estimator (fresh or resumed), the operator, and
``swarm-alloc gcs`` itself. The replay (``swarm_alloc.station.replay``) uses the same pieces.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import hashlib
import sys
from collections.abc import Callable
from contextlib import AbstractAsyncContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm_alloc.errors import InputFileError, InvalidProblemError, StoreError
from swarm_alloc.station.store import Store

#: what the composition root enters around a station's run, given the station (the browser console)
Console = Callable[[Any], AbstractAsyncContextManager[None]]


@dataclass
class Session:
    """A session in the store: its id, the estimator it learns with, and the first cycle number it plans."""

    store: Store
    session_id: int
    estimator: Any
    first_cycle: int
    resumed_from: int | None
    ratings_before: int
    #: one line for the operator about how this session learns (None: as the mission file says)
    note: str | None = None


def mission_digest(path: str | Path) -> str:
    """SHA-256 of the mission file's bytes (stored with each session)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def open_session(store: Store, mission: Any, *, seed: int, resume: bool, config: dict[str, Any]) -> Session:
    """Start a session: a fresh estimator, or — with ``resume`` — the latest session's estimator state.

    Resuming needs a previous session of the same shape (m classes × n drones); otherwise a ``StoreError``
    says what is there. The new session records which one it resumed, so cycles and ratings go on counting.
    """
    from swarm_alloc.learning.estimators import make_estimator, restore
    from swarm_alloc.learning.estimators.fixed import FixedEstimator, learnable
    from swarm_alloc.learning.value_model import prior_matrix

    learning = mission.learning
    resumed_from: int | None = None
    first_cycle = 0
    ratings_before = 0
    estimator: Any
    if resume:
        previous = store.latest_session()
        if previous is None:
            raise StoreError(store.path, "--resume: there is no session in this database to resume")
        if (previous.m, previous.n) != (mission.m, mission.n):
            raise StoreError(
                store.path,
                f"--resume: session {previous.id} learned {previous.m} classes × {previous.n} drones, "
                f"this mission has {mission.m} × {mission.n}",
            )
        lineage = store.lineage(previous.id)
        saved = store.latest_estimator_state(lineage)
        if saved is None:
            raise StoreError(store.path, f"--resume: session {previous.id} has no estimator state")
        try:
            estimator = FixedEstimator.from_state(saved[1]) if saved[1].get("name") == "fixed" else restore(saved[1])
        except (InvalidProblemError, KeyError, TypeError, ValueError) as error:  # a state damaged inside its JSON
            raise StoreError(store.path, f"--resume: the estimator state of session {previous.id} cannot be "
                                         f"restored ({type(error).__name__}: {error}); start a new session without "
                                         "--resume, or from a backup") from None
        resumed_from = previous.id
        first_cycle = store.last_cycle(lineage) + 1
        ratings_before = store.count("ratings", lineage)
    elif not learnable(mission.m, mission.n):
        from swarm_alloc.learning.value_model import value_matrix

        prior = prior_matrix(mission)
        estimator = FixedEstimator(mission.m, mission.n, prior=value_matrix(mission) if prior is None else prior,
                                   seed=seed)
    else:
        # the whole decision (planning.whole_decision): an estimator of the extended (m + 1) × (n + 1) problem
        from swarm_alloc.planning.whole_decision import extend_matrix

        prior = prior_matrix(mission)
        extended = None if prior is None else extend_matrix(prior)
        try:
            estimator = make_estimator(learning.estimator, mission.m + 1, mission.n + 1, prior=extended, seed=seed,
                                       **dict(learning.options))
        except InvalidProblemError as error:  # options it does not take, or a size it cannot hold
            try:
                make_estimator(learning.estimator, mission.m + 1, mission.n + 1, prior=extended, seed=seed)
            except InvalidProblemError:
                raise InputFileError(str(mission.path), "learning.estimator",
                                     f"a learner for {mission.m} classes × {mission.n} drones ({error})",
                                     learning.estimator) from None
            raise InputFileError(str(mission.path), "learning.options",
                                 f"options that {learning.estimator!r} takes ({error})",
                                 dict(learning.options)) from None
    note = None if learnable(mission.m, mission.n) else (
        f"learning needs m, n ≥ 2 (this mission has {mission.m} class{'es' if mission.m != 1 else ''} × "
        f"{mission.n} drone{'s' if mission.n != 1 else ''}): planning with the prior value matrix, not learning "
        f"from ratings")
    session_id = store.start_session(
        mission=mission.name, mission_sha256=mission_digest(mission.path), estimator=estimator.name, m=mission.m,
        n=mission.n, seed=seed, resumed_from=resumed_from, config=config, initial_state=estimator.state(),
    )
    return Session(store, session_id, estimator, first_cycle, resumed_from, ratings_before, note)


def simulated_operator(mission: Any, seed: int) -> Any:
    """The mission file's simulated operator (``swarm_alloc.SimulatedOperator``) and its true matrices.

    Returns (operator, truth): ``truth.at_cycle(k)`` is the matrix the operator holds at cycle k; drift entries
    of the mission file become the operator's ``replace`` drifts at those cycles (the station keeps the
    operator's round equal to the cycle number).
    """
    from swarm_alloc.learning.simulated_operator import Drift, SimulatedOperator
    from swarm_alloc.learning.value_model import operator_truth

    truth = operator_truth(mission)
    spec = mission.operator
    drift = [Drift(at=at, kind="replace", matrix=tuple(map(tuple, matrix.tolist()))) for at, matrix in truth.drift]
    operator = SimulatedOperator(
        truth.matrix, tolerance=spec.tolerance, type_one=spec.type_i, type_two=spec.type_ii, drift=drift,
        loss=spec.lost_rating, seed=spec.seed + seed,
    )
    return operator, truth


def resolve_mission(name_or_path: str) -> Any:
    """Load a mission file by path, or a built-in mission by name (``demo``, ``survey-10``, …)."""
    from swarm_alloc.mission import find_mission, load_mission

    return load_mission(find_mission(name_or_path))


def parse_sign_key(text: str | None) -> bytes | None:
    if text is None:
        return None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise InputFileError("--sign-key", "", "64 hexadecimal digits (a 32-byte key)", text)
    return key


def run_gcs(args: argparse.Namespace, *, operator: Any | None = None, console: Console | None = None) -> int:
    """``swarm-alloc gcs``: run the station against the fleet at ``--connect`` until the mission's duration.

    ``operator``: who rates (default: ``--operator`` sim or cli); ``console``: entered around the station's run
    with the station (the composition root passes the browser console's here)."""
    mission = resolve_mission(args.mission)
    seed = mission.seed if args.seed is None else int(args.seed)
    sign_key = parse_sign_key(args.sign_key)
    from link import LinkError
    from swarm_alloc.errors import StationError

    with Store.open(Path(args.db)) as store:
        if args.resume and store.latest_session() is None:
            raise StoreError(store.path, "--resume: there is no session in this database to resume")
        try:
            return asyncio.run(_gcs(args, mission, seed, sign_key, store, operator, console))
        except LinkError as error:
            raise StationError(f"{args.connect}: {error}") from None


def _say(line: str) -> None:
    print(line, flush=True)


async def _gcs(
    args: argparse.Namespace, mission: Any, seed: int, sign_key: bytes | None, store: Store, operator: Any | None,
    console: Console | None,
) -> int:
    from link import GroundLink
    from link.streams import StreamKeeper
    from swarm_alloc.station.clock import RealTimeDriver
    from swarm_alloc.station.operators import CliOperator, SimOperator
    from swarm_alloc.station.shell import Station

    truth = None
    if operator is not None:
        pass
    elif args.operator == "sim":
        model, truth = simulated_operator(mission, seed)
        operator = SimOperator(model)
    else:
        operator = CliOperator(class_names=[c.name for c in mission.classes], sysids=[d.sysid for d in mission.drones])
    async with GroundLink(args.connect, sign_key=sign_key, tlog=args.tlog) as link, StreamKeeper(link):
        session = open_session(
            store, mission, seed=seed, resume=bool(args.resume),
            config={"connect": args.connect, "operator": args.operator, "speedup": args.speedup},
        )
        port = link.local_port
        where = args.connect.rsplit(":", 1)[0]
        _say(f"listening on {where}:{port}" if port is not None else f"connected {args.connect}")
        if session.note is not None:
            _say(session.note)
        if session.resumed_from is not None:
            _say(f"resumed session {session.resumed_from}: {session.ratings_before} ratings so far, "
                 f"going on at cycle {session.first_cycle}")
        await _wait_fleet(link, mission, args.wait)
        driver = RealTimeDriver(speedup=args.speedup)
        station = Station(
            mission, link=link, driver=driver, operator=operator, estimator=session.estimator,
            store=session.store, session_id=session.session_id, seed=seed, truth=truth,
            first_cycle=session.first_cycle, duration_s=args.duration, log=_say,
        )
        async with console(station) if console is not None else contextlib.nullcontext():
            records = await station.run()
    good = sum(r.rating == "good" for r in records)
    bad = sum(r.rating == "bad" for r in records)
    _say(f"done: {len(records)} cycles, {good} rated good, {bad} bad; store {session.store.path}")
    return 0


async def _wait_fleet(link: Any, mission: Any, timeout: float) -> None:
    """Wait for every drone of the mission; go on with those that came (the rest count as lost)."""
    from link import LinkError

    results = await asyncio.gather(
        *(link.wait_vehicle(d.sysid, timeout) for d in mission.drones), return_exceptions=True
    )
    missing = [d.sysid for d, r in zip(mission.drones, results, strict=True) if isinstance(r, LinkError)]
    if len(missing) == len(mission.drones):
        from swarm_alloc.errors import SwarmAllocError

        raise SwarmAllocError(f"no vehicle of mission {mission.name!r} answered within {timeout:g} s")
    if missing:
        print(f"warning: drones {missing} did not answer within {timeout:g} s", file=sys.stderr, flush=True)
