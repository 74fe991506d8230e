"""Studies on a real Dask LocalCluster: real replays (sitl_mock subprocesses, loopback UDP, virtual time).

One 6-replay study is run once for the module; the other tests rerun it (resume), rerun part of it through the
scheduler's address into another folder (same seeds, same rows), make one of its replays fail, and kill a worker
process in the middle of a study.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil
import pytest
from distributed import Client, LocalCluster

from swarm_alloc.study import load_study, result_path, run_study
from swarm_alloc.study.summary import config_rows
from swarm_alloc.study.table import CYCLE_COLUMNS

ROOT = Path(__file__).resolve().parents[2]
CI_STUDY = ROOT / "missions" / "studies" / "ci-small.toml"


@pytest.fixture(scope="module")
def client() -> Iterator[Client]:
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0")
    with Client(cluster) as dask_client:
        yield dask_client
    cluster.close()


@pytest.fixture(scope="module")
def first_run(client: Client, tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Any, Path]:
    study = load_study(CI_STUDY)
    out = tmp_path_factory.mktemp("study")
    return study, run_study(study, out, client=client), out


def _cmdline(process: psutil.Process) -> str:
    try:
        return " ".join(process.cmdline())
    except psutil.Error:
        return ""


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as stream:
        return list(csv.DictReader(stream))


def test_a_small_study_runs_every_replay_into_one_table(first_run: tuple[Any, Any, Path]) -> None:
    study, result, out = first_run
    assert len(study.tasks) == 6
    assert [o.status for o in result.outcomes] == ["ok"] * 6
    assert result.failures == []
    # each replay's CPU (station and fleet), as its worker measured it, in the outcome and in result.json
    assert all(o.cpu_s is not None and o.cpu_s > 0 for o in result.outcomes)
    records = [json.loads((out / "replays" / t.folder / "result.json").read_text()) for t in study.tasks]
    assert [r["cpu_s"] for r in records] == [o.cpu_s for o in result.outcomes]
    table = rows(out / "cycles.csv")
    for task in study.tasks:
        report = json.loads((out / "replays" / task.folder / "report.json").read_text())
        mine = [r for r in table if r["task_id"] == task.task_id]
        assert [int(r["cycle"]) for r in mine] == [c["cycle"] for c in report["cycles"]]  # one row per cycle
        assert {r["learning.estimator"] for r in mine} == {report["mission"]["estimator"]}
        assert {r["seed"] for r in mine} == {str(task.seed)}
        assert [float(r["coincidence"]) for r in mine] == [c["coincidence"] for c in report["cycles"]]
        # keep = "reports" (the default): the tlog, the database and the fleet's files are gone once it finished
        assert {p.name for p in (out / "replays" / task.folder).iterdir()} == {
            "mission.toml", "report.json", "report.html", "result.json"}
    assert set(CYCLE_COLUMNS) <= set(table[0])
    replays = rows(out / "replays.csv")
    assert [r["status"] for r in replays] == ["ok"] * 6
    summary = (out / "summary.html").read_text()
    assert "data:image/png;base64," in summary and "estimator=bayes" in summary
    by_config = {r["config"]: r for r in config_rows(study, {json.loads(p.read_text())["key"]: json.loads(p.read_text())
                                                          for p in out.glob("replays/*/result.json")}, {})}
    assert set(by_config) == {"estimator=seed", "estimator=bayes"}
    assert all(r["finished"] == 3 for r in by_config.values())


def test_rerunning_skips_finished_replays_and_writes_the_same_tables(
    first_run: tuple[Any, Any, Path], client: Client
) -> None:
    study, _result, out = first_run
    before = {name: (out / name).read_bytes() for name in ("cycles.csv", "replays.csv")}
    stamps = {t.key: result_path(out, t).stat().st_mtime_ns for t in study.tasks}
    again = run_study(load_study(CI_STUDY), out, client=client)
    assert [o.status for o in again.outcomes] == ["skipped"] * 6
    assert {t.key: result_path(out, t).stat().st_mtime_ns for t in study.tasks} == stamps
    assert {name: (out / name).read_bytes() for name in before} == before


def test_a_failing_replay_is_retried_once_then_reported_while_the_rest_finish(client: Client, tmp_path: Path) -> None:
    study = load_study(CI_STUDY, seeds=[1], duration_s=40.0)
    doomed = study.tasks[0]
    (tmp_path / "replays").mkdir()
    (tmp_path / "replays" / doomed.folder).write_text("in the way")  # the replay cannot write its folder
    result = run_study(study, tmp_path, client=client)
    assert [(o.task.key, o.status) for o in result.outcomes] == [(doomed.key, "failed"), (study.tasks[1].key, "ok")]
    failure = result.failures[0]
    assert failure.attempts == 2 and failure.cpu_s is not None and failure.cpu_s >= 0
    assert "it is a file" in (failure.error or "")
    assert json.loads((tmp_path / "failures.json").read_text())[0]["task_id"] == doomed.task_id
    replays = rows(tmp_path / "replays.csv")
    assert replays[0]["status"] == "failed" and "it is a file" in replays[0]["error"]
    assert "it is a file" in (tmp_path / "summary.html").read_text()
    (tmp_path / "replays" / doomed.folder).unlink()
    second = run_study(study, tmp_path, client=client)
    assert [o.status for o in second.outcomes] == ["ok", "skipped"]
    assert json.loads((tmp_path / "failures.json").read_text()) == []


def test_a_worker_killed_mid_study_loses_no_finished_result_and_the_study_completes(tmp_path: Path) -> None:
    keep_all = tmp_path / "keep-all.toml"
    keep_all.write_text(CI_STUDY.read_text().replace("retries = 1\n", 'retries = 1\nkeep = "all"\n'))
    study = load_study(keep_all, seeds=[1], duration_s=40.0)
    assert study.keep == "all"
    out = tmp_path / "out"
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0")
    with Client(cluster) as dask_client:
        outcome: dict[str, Any] = {}

        def run() -> None:
            try:
                outcome["result"] = run_study(study, out, client=dask_client)
            except BaseException as error:  # surfaced below
                outcome["error"] = error

        runner = threading.Thread(target=run)
        runner.start()
        deadline = time.monotonic() + 240
        finished: list[Path] = []
        while not finished and time.monotonic() < deadline and runner.is_alive():
            finished = list(out.glob("replays/*/result.json"))
            time.sleep(0.1)
        assert finished, "no replay finished"
        saved = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in finished}
        (pid,) = dask_client.run(os.getpid).values()
        fleets: list[psutil.Process] = []
        while not fleets and time.monotonic() < deadline:  # wait for the next replay's fleet to be up
            fleets = [p for p in psutil.Process(pid).children(recursive=True) if "sitl_mock" in _cmdline(p)]
            time.sleep(0.05)
        assert fleets, "the next replay is not running in the worker"
        os.kill(pid, signal.SIGKILL)  # a real kill of the worker process, mid-replay
        runner.join(timeout=280)
        assert not runner.is_alive()
    cluster.close()
    assert "error" not in outcome, outcome.get("error")
    result = outcome["result"]
    assert [o.status for o in result.outcomes] == ["ok"] * 2
    for path, (content, stamp) in saved.items():  # what had finished is kept as it was, not redone
        assert path.read_bytes() == content and path.stat().st_mtime_ns == stamp
    assert len({r["task_id"] for r in rows(out / "cycles.csv")}) == 2
    assert all((out / "replays" / t.folder / "session.tlog").stat().st_size > 0 for t in study.tasks)  # keep = "all"
    _gone, alive = psutil.wait_procs(fleets, timeout=30)
    assert not alive, "the killed worker's fleet subprocess outlived it"


def test_the_same_study_runs_on_an_existing_scheduler_and_the_same_seeds_give_the_same_rows(
    first_run: tuple[Any, Any, Path], client: Client, tmp_path: Path
) -> None:
    _study, _result, out = first_run
    study = load_study(CI_STUDY, seeds=[2])
    result = run_study(study, tmp_path, scheduler=client.scheduler.address)
    assert [o.status for o in result.outcomes] == ["ok", "ok"]
    for task in study.tasks:
        folder = tmp_path / "replays" / task.folder
        # not a shared folder: the worker replayed in its scratch space and the report came back with the result
        assert not (folder / "session.tlog").exists()
        assert json.loads((folder / "report.json").read_text())["mission"]["seed"] == 2
        assert (folder / "report.html").stat().st_size > 0
        assert (folder / "mission.toml").read_text() == task.mission_text
    ids = {t.task_id for t in study.tasks}
    fresh = rows(tmp_path / "cycles.csv")
    assert {r["task_id"] for r in fresh} == ids
    assert fresh == [r for r in rows(out / "cycles.csv") if r["task_id"] in ids]


def test_the_command_on_a_finished_study_skips_everything_and_prints_its_table(
    first_run: tuple[Any, Any, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    from swarm_alloc.cli import main

    _study, _result, out = first_run
    assert main(["study", str(CI_STUDY), "--out", str(out), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "0 replay(s) run, 6 skipped" in err
    assert "study “ci-small”" in err and err.count("3/3") == 2  # the table: both configurations, 3 of 3 seeds


_HOLDER = """
import sys
from pathlib import Path

from swarm_alloc.study.runner import _folder_lock

with _folder_lock(Path(sys.argv[1])):
    print("held", flush=True)
    sys.stdin.readline()
print("released", flush=True)
sys.stdin.readline()
"""


class _Reached(Exception):
    """Raised by the stand-in Dask client: the run got past the folder's lock."""


class _ClientPastTheLock:
    def scheduler_info(self) -> dict[str, Any]:
        raise _Reached


def test_a_second_run_on_a_locked_folder_is_refused_and_proceeds_once_the_lock_is_released(tmp_path: Path) -> None:
    import subprocess
    import sys

    from swarm_alloc.errors import StudyError

    study = load_study(CI_STUDY)
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(tmp_path)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdin is not None and holder.stdout is not None
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(StudyError, match=f"process {holder.pid}") as refused:
            run_study(study, tmp_path, client=_ClientPastTheLock())
        assert refused.value.where == str(tmp_path)
        holder.stdin.write("\n")
        holder.stdin.flush()
        assert holder.stdout.readline().strip() == "released"
        # the lock file still names a live process: only the lock itself counts, not a process id
        assert (tmp_path / ".lock").read_text().strip() == str(holder.pid) and holder.poll() is None
        with pytest.raises(_Reached):
            run_study(study, tmp_path, client=_ClientPastTheLock())
        with pytest.raises(_Reached):  # and a run that failed released the lock too
            run_study(study, tmp_path, client=_ClientPastTheLock())
    finally:
        holder.kill()
        holder.wait()
