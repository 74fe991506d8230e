"""The upload and telemetry benchmarks run end to end (tiny sizes) and report what they promise."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import pytest

pytestmark = pytest.mark.timeout(180)


def _bench(*args: str, quiet: bool = False) -> dict[str, object]:
    done = subprocess.run(
        [sys.executable, "-m", "swarm_alloc", "bench", *args, "--json"],
        capture_output=True,
        text=True,
        timeout=170,
        check=False,
    )
    assert done.returncode == 0, f"bench {' '.join(args)} exited {done.returncode}:\n{done.stderr[-3000:]}"
    if quiet:  # what a user reads is the figures: no peer's debug or info log beside them
        assert not [line for line in done.stderr.splitlines() if "Debug]" in line or "Info ]" in line], done.stderr
    result: dict[str, object] = json.loads(done.stdout[done.stdout.index("{") :])
    return result


def test_bench_upload_times_all_three_stations_on_every_case() -> None:
    result = _bench("upload", "--reps", "1", "--vehicles", "2", quiet=True)
    medians = result["median_s"]
    assert isinstance(medians, dict) and set(medians) == {"link", "mavsdk", "pymavlink"}
    for times in medians.values():
        assert set(times) == {"1x20", "1x200", "2x200"} and all(t > 0 for t in times.values())
    ratios = result["ratios"]
    assert isinstance(ratios, dict) and set(ratios) == {"link/mavsdk", "link/pymavlink"}
    cpu = result["cpu_ratios"]
    assert (
        isinstance(cpu, dict) and set(cpu) == {"link/pymavlink"} and all(r > 0 for r in cpu["link/pymavlink"].values())
    )


def test_a_failed_peer_upload_is_reported_and_run_again_then_raised() -> None:
    import asyncio

    from swarm_alloc.bench import upload

    class Flaky:  # a station whose uploads fail ``fail`` times, then succeed
        def __init__(self, fail: int) -> None:
            self.fail = fail

        def settle(self) -> None: ...

        def prepare(self, missions: dict[int, list[object]]) -> dict[int, list[object]]:
            return missions

        async def upload(self, items: dict[int, list[object]]) -> None:
            if self.fail:
                self.fail -= 1
                raise RuntimeError("timeout\n" + "item " * 100)

    raw: dict[str, dict[str, list[float]]] = {"peer": {}}
    cpu: dict[str, dict[str, list[float]]] = {"peer": {}}
    failures: dict[str, list[str]] = {"peer": []}
    stations: dict[str, Any] = {"peer": Flaky(upload.UPLOAD_TRIES - 1)}
    asyncio.run(upload._cases(stations, {"peer": [1]}, ((1, 3),), 1, raw, cpu, failures))
    assert len(raw["peer"]["1x3"]) == 1 and failures["peer"] == ["1x3: RuntimeError: timeout"] * 2
    stations = {"peer": Flaky(upload.UPLOAD_TRIES)}
    with pytest.raises(RuntimeError):
        asyncio.run(upload._cases(stations, {"peer": [1]}, ((1, 3),), 1, raw, cpu, failures))


def test_bench_telemetry_compares_the_ingest_path_with_the_raw_parser() -> None:
    result = _bench("telemetry", "--vehicles", "2", "--record-s", "1.5", "--messages", "3000", "--reps", "1")
    rates = result["messages_per_s"]
    assert isinstance(rates, dict) and set(rates) == {"raw parse_buffer", "pymavlink + dict", "link"}
    assert result["vehicles_in_state"] == 2 and all(r > 0 for r in rates.values())
