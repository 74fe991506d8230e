"""``swarm-alloc bench NAME``: benchmarks that run our code beside its peers in one process and print ratios.

Each benchmark is a module with ``configure(parser)`` and ``run(args) -> int``; register it in ``BENCHES``.
"""

from __future__ import annotations

import argparse

#: benchmark name → (module, one-line help)
BENCHES: dict[str, tuple[str, str]] = {
    "smoothing": ("swarm_alloc.bench.smoothing", "sensed demand: RMSE and plan regret, raw against Kalman-smoothed"),
    "upload": ("swarm_alloc.bench.upload", "mission upload time: link beside MAVSDK and a plain pymavlink loop"),
    "telemetry": ("swarm_alloc.bench.telemetry", "telemetry ingest rate: link beside pymavlink's raw parser"),
    "tp": ("swarm_alloc.bench.tp", "TP solver beside POT, OR-Tools, HiGHS, scipy: cold, assignment, re-solve"),
    "learning": (
        "swarm_alloc.bench.learning",
        "inverse TP: every estimator on the DESIGN §5 grid, both modes, every answer kind; mission replays",
    ),
    "study": ("swarm_alloc.bench.study", "studies on Dask: replays per minute, 1 and 2 workers vs a plain loop"),
    "station": ("swarm_alloc.bench.station", "ground station: decision-cycle latency at 50 drones, replay speed at 10"),
}


def configure(parser: argparse.ArgumentParser) -> None:
    from swarm_alloc.cli import add_commands

    add_commands(parser, BENCHES, "bench", key="_bench_module")


def run(args: argparse.Namespace) -> int:
    status: int = args._bench_module.run(args)
    return status
