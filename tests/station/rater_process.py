"""A small real process that rates through the store as fast as it can: ``python rater_process.py DB SEED``.

It prints ``ack <rating id> <plan id>`` (flushed) after each rating's transaction has committed — the same
acknowledgement contract as the ground station — so a test can ``kill -9`` it at any moment and check that
every acknowledged rating is in the database.
"""

from __future__ import annotations

import sys

import numpy as np

from swarm_alloc.station.store import Store


def main() -> None:
    path, seed = sys.argv[1], int(sys.argv[2])
    rng = np.random.default_rng(seed)
    with Store.open(path) as store:
        latest = store.latest_session()
        session_id = store.start_session(
            mission="rater", mission_sha256="0" * 64, estimator="fake", m=3, n=4, seed=seed,
            resumed_from=None if latest is None else latest.id,
        )
        for cycle in range(10_000_000):
            supply = rng.integers(1, 9, size=3)
            flows = np.zeros((3, 4), dtype=np.int64)
            flows[:, 0] = supply
            demand = flows.sum(axis=0)
            plan_id = store.record_plan(
                session_id, cycle=cycle, t=float(cycle), trigger="period", mode="normal", supply=supply,
                demand=demand, flows=flows, objective=1.0, estimate=np.ones((3, 4)), sysids=[1, 2, 3, 4],
            )
            answer = "good" if rng.random() < 0.5 else "bad"
            rating_id = store.record_rating(
                session_id, plan_id, t=float(cycle), answer=answer, supply=supply, demand=demand, flows=flows,
                effect=1.0, operator="sim", estimator="fake", estimator_state={"cycle": cycle, "big": [0.5] * 200},
            )
            print(f"ack {rating_id} {plan_id}", flush=True)


if __name__ == "__main__":
    main()
