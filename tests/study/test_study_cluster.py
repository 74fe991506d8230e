"""A study on a Dask cluster started the way a user starts one across machines: ``dask scheduler`` and two
``dask worker`` processes, each started on its own, then ``swarm-alloc study … --scheduler tcp://HOST:PORT``.
All of them separate processes on this machine (loopback, port 0 for the scheduler)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import psutil
import pytest

from ..processes import LineProcess

pytestmark = pytest.mark.timeout(300)

ROOT = Path(__file__).resolve().parents[2]
CI_STUDY = ROOT / "missions" / "studies" / "ci-small.toml"
DASK = str(Path(sys.executable).with_name("dask"))


def _stop(process: subprocess.Popen[str]) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(10)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, list[subprocess.Popen[str]]]]:
    """(the scheduler's address, the two worker processes)."""
    folder = tmp_path_factory.mktemp("cluster")
    address_file = folder / "scheduler.json"
    scheduler = subprocess.Popen(
        [
            DASK,
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(address_file),
        ],
        cwd=folder,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    workers: list[subprocess.Popen[str]] = []
    try:
        deadline = time.monotonic() + 60
        while not address_file.exists() or not address_file.read_text().strip():
            if scheduler.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"dask scheduler did not start (exit {scheduler.poll()})")
            time.sleep(0.2)
        address = json.loads(address_file.read_text())["address"]
        for k in range(2):
            workers.append(
                subprocess.Popen(
                    [
                        DASK,
                        "worker",
                        address,
                        "--nworkers",
                        "1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--name",
                        f"w{k}",
                        "--local-directory",
                        str(folder / f"w{k}"),
                    ],
                    cwd=folder,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    text=True,
                )
            )
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address, workers
    finally:
        for process in [*workers, scheduler]:
            _stop(process)


def _descendants(processes: list[subprocess.Popen[str]]) -> set[int]:
    pids = set()
    for process in processes:
        try:
            parent = psutil.Process(process.pid)
            pids |= {parent.pid, *(child.pid for child in parent.children(recursive=True))}
        except psutil.NoSuchProcess:
            continue
    return pids


def test_a_study_runs_on_a_cluster_of_separately_started_scheduler_and_workers(
    cluster: tuple[str, list[subprocess.Popen[str]]], tmp_path: Path
) -> None:
    address, workers = cluster
    out = tmp_path / "results"
    study = LineProcess.swarm_alloc(
        "study",
        str(CI_STUDY),
        "--out",
        str(out),
        "--scheduler",
        address,
        "--seeds",
        "1",
        "--duration",
        "40",
        "--no-progress",
    )
    assert study.popen.wait(240) == 0, "\n".join(study.seen[-40:])
    with (out / "replays.csv").open(newline="") as stream:
        replays = list(csv.DictReader(stream))
    assert len(replays) == 2 and [r["status"] for r in replays] == ["ok", "ok"]
    # every replay ran in one of the separately started workers (their processes or their nannies' children)
    ran_in = set()
    for folder in (out / "replays").iterdir():
        result = json.loads((folder / "result.json").read_text())
        ran_in.add(int(str(result["worker"]).rsplit(":", 1)[1]))
        # the workers do not share DIR: each replay's reports came back with its result and were written here
        report = json.loads((folder / "report.json").read_text())
        assert report["cycles"] == result["report"]["cycles"] and (folder / "report.html").stat().st_size > 0
    assert ran_in and ran_in <= _descendants(workers), (ran_in, _descendants(workers))
    # the cycle table holds each replay's cycles, as a local run writes it
    with (out / "cycles.csv").open(newline="") as stream:
        cycles = list(csv.DictReader(stream))
    assert {r["task_id"] for r in cycles} == {r["task_id"] for r in replays}
