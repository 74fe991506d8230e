"""``swarm-alloc bench study`` on a tiny study: every way in every round, the speed-ups from the same rounds'
wall times, CPU and load accounted, start-up apart; and the CPU seconds a task reports."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarm_alloc import cli
from swarm_alloc.bench import study as bench

pytestmark = pytest.mark.timeout(300)


def test_every_way_runs_in_every_round_in_a_rotated_order(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "bench",
        "study",
        "--replays",
        "2",
        "--duration",
        "3",
        "--workers",
        "2",
        "--rounds",
        "2",
        "--round-trips",
        "3",
        "--json",
    ]
    assert cli.main(argv) == 0
    figures = json.loads(capsys.readouterr().out)
    rounds = figures["rounds_detail"]
    ways = [["loop", "workers-2", "processes-2"], ["workers-2", "processes-2", "loop"]]
    assert [list(entry) for entry in rounds] == ways
    assert figures["rounds"] == 2 and figures["replays"] == 2 and figures["goal_speedup_2_workers"] == 1.8
    (two,) = figures["cluster"]
    expected = [r["loop"]["wall_s"] / r["workers-2"]["wall_s"] for r in rounds]
    assert two["workers"] == 2 and two["speedup_per_round"] == pytest.approx(expected)
    assert two["speedup"] == pytest.approx(sum(expected) / 2)  # the median of 2
    assert two["startup_s"] > 0 and two["tables_and_summary_s"] >= 0
    for entry in (r[way] for r in rounds for way in r):
        assert entry["replay_cpu_s_mean"] > 0 and entry["replay_cores"] > 0 and entry["other_cores"] >= 0
        assert entry["per_min"] == pytest.approx(60.0 * 2 / entry["wall_s"])
    assert "noop_round_trip_ms" in figures["cluster"][-1] and figures["ship"]["task_bytes"] > 0
    # the speed-up is the CPU share times the CPU efficiency, round by round, and the verdict says which fell short
    for speedup, share, efficiency in zip(
        two["speedup_per_round"], two["cpu_share_per_round"], two["cpu_efficiency_per_round"], strict=True
    ):
        assert speedup == pytest.approx(share * efficiency)
    for entry in (r[way] for r in rounds for way in r):
        assert 0 < entry["workers_busy"] <= 1.0 and isinstance(entry["saturated"], bool)
        assert entry["machine_cores"] >= entry["replay_cores"]
    (control,) = figures["processes"]  # the same tasks on two plain processes, no Dask
    assert control["processes"] == 2
    assert control["speedup_per_round"] == pytest.approx(
        [r["loop"]["wall_s"] / r["processes-2"]["wall_s"] for r in rounds]
    )
    assert two["diagnosis"] == bench.diagnosis(two, 2, control=control)


def test_the_loop_runs_in_a_fresh_process_with_the_workers_numerical_settings() -> None:
    before = os.environ.get("OPENBLAS_NUM_THREADS")
    with bench.loop_process() as pool:
        pid, blas = pool.submit(bench._process_settings).result()
    assert pid != os.getpid() and blas == "1"
    assert os.environ.get("OPENBLAS_NUM_THREADS") == before  # this process's environment is left as it was


def test_the_diagnosis_names_what_fell_short() -> None:
    base = {
        "workers": 2,
        "speedup": 1.4,
        "cpu_share": 1.5,
        "cpu_efficiency": 0.95,
        "workers_busy": 0.97,
        "saturated_rounds": 0,
    }
    assert bench.diagnosis({**base, "speedup": 1.85}, 3).startswith("meets the goal")
    assert bench.diagnosis({**base, "saturated_rounds": 2}, 3).startswith(
        "the machine's load: its cores were all busy in 2 of 3 round(s)"
    )
    assert "1.25× the CPU" in bench.diagnosis({**base, "cpu_efficiency": 0.8}, 3)
    assert "only 80% of their time" in bench.diagnosis({**base, "workers_busy": 0.8}, 3)
    assert bench.diagnosis(base, 3).startswith("the replays:")
    control = {"speedup": 1.9}
    assert bench.diagnosis(base, 3, control=control).endswith(
        "plain processes (no Dask): 1.90×, so Dask is what falls short"
    )
    control["speedup"] = 1.3
    assert bench.diagnosis(base, 3, control=control).endswith("so Dask is not what falls short")


def test_the_table_says_the_goal_and_whether_the_machine_was_busy(capsys: pytest.CaptureFixture[str]) -> None:
    def way(wall: float, others: float) -> dict[str, float]:
        return {
            "wall_s": wall,
            "per_min": 60.0 / wall,
            "replay_cpu_s_mean": 1.0,
            "replay_cores": 0.5,
            "other_cores": others,
            "tables_and_summary_s": 0.1,
            "replay_s_mean": wall,
        }

    loop = {**way(10.0, 0.0), "speedup": 1.0, "speedup_per_round": [1.0], "busy_machine": False}
    two = {
        **way(5.2, 0.5),
        "workers": 2,
        "startup_s": 3.0,
        "speedup": 1.92,
        "speedup_per_round": [1.92],
        "busy_machine": True,
    }
    figures = {
        "mission": "demo",
        "replays": 2,
        "duration_s": 4.0,
        "rounds": 1,
        "loop": loop,
        "cluster": [two],
        "ship": {"task_bytes": 1024, "result_bytes_shared_dir": 2048, "result_bytes_remote": 4096},
    }
    bench.print_figures(figures)
    out = capsys.readouterr().out
    assert "2 workers ÷ one process: 1.92× — meets the goal ≥ 1.8×" in out
    assert "the machine was busy" in out
    two.update(speedup=1.5, busy_machine=False)
    bench.print_figures(figures)
    out = capsys.readouterr().out
    assert "1.50× — misses the goal" in out and "the machine was busy" not in out


def test_rounds_and_replays_must_be_positive(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["bench", "study", "--rounds", "0"]) == 2
    assert "--rounds" in capsys.readouterr().err
    with pytest.raises(Exception, match="--replays"):
        bench.run(argparse.Namespace(replays=0, rounds=1))


SCRIPT = """
import json, os, sys

if __name__ == "__main__":
    from swarm_alloc.study.runner import local_cluster

    assert "distributed" not in sys.modules  # as in a fresh command: local_cluster imports it
    cluster = local_cluster(1)
    import dask
    from distributed import Client

    def settings():
        return (os.environ.get("OPENBLAS_NUM_THREADS"), dask.config.get("distributed.worker.profile.enabled"),
                os.environ.get("MALLOC_TRIM_THRESHOLD_"), dask.config.get("distributed.admin.tick.interval"))

    with Client(cluster) as client:
        print(json.dumps({"workers": list(client.run(settings).values()),
                          "client_timeout": dask.config.get("distributed.comm.timeouts.connect"),
                          "client_tick": dask.config.get("distributed.admin.tick.interval"),
                          "client_trim": os.environ.get("MALLOC_TRIM_THRESHOLD_")}))
    cluster.close()
"""


def test_a_local_cluster_runs_its_workers_with_one_blas_thread_no_profiler_and_no_malloc_trimming(
    tmp_path: Path,
) -> None:
    script = tmp_path / "cluster_settings.py"
    script.write_text(SCRIPT, encoding="utf-8")
    # from an environment without the threshold: a Dask nanny started earlier in this test process (another test's)
    # leaves it in os.environ, and what is checked here is that the study's own settings never set it
    env = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=True, env=env
    )
    answer = json.loads(done.stdout.strip().splitlines()[-1])
    # the workers: one BLAS thread, no profiler, no malloc trim threshold, a 1 s tick; and this process's dask
    # config still has distributed's defaults (the settings were only for the cluster), its environment no trim
    assert answer == {
        "workers": [["1", False, None, "1s"]],
        "client_timeout": "30s",
        "client_tick": "20ms",
        "client_trim": None,
    }
