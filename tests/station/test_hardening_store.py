"""A damaged store is refused on open, in one line naming the file and what to do — never used without a word:
a store cut in half or with garbage inside, a WAL whose frames fail their checksums, a read-only store, a device.
And an acknowledged rating is never only in the WAL: a damaged WAL set aside loses none."""

from __future__ import annotations

import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from swarm_alloc.cli import main
from swarm_alloc.station.session import open_session, resolve_mission
from swarm_alloc.station.store import Store, StoreError, check_wal

RATER = Path(__file__).with_name("rater_process.py")
FRAME = 24 + 4096  # a WAL frame: its header and one 4 KiB page


def _resumable_store(db: Path, ratings: int = 12) -> int:
    """A store with one session of the demo mission, ``ratings`` rated plans and their estimator states."""
    mission = resolve_mission("demo")
    with Store.open(db) as store:
        session = open_session(store, mission, seed=1, resume=False, config={})
        flows = np.zeros((mission.m, mission.n), dtype=np.int64)
        for cycle in range(ratings):
            plan = store.record_plan(session.session_id, cycle=cycle, t=10.0 * cycle, trigger="period",
                                     mode="normal", supply=[1] * mission.m, demand=[1] * mission.n, flows=flows,
                                     objective=0.0, estimate=np.ones((mission.m, mission.n)),
                                     sysids=[d.sysid for d in mission.drones])
            store.record_rating(session.session_id, plan, t=10.0 * cycle + 5, answer="good", supply=[1] * mission.m,
                                demand=[1] * mission.n, flows=flows, effect=0.0, operator="sim",
                                estimator=session.estimator.name, estimator_state=session.estimator.state())
    return ratings


def _resume(db: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``swarm-alloc gcs --resume --db DB`` (no fleet: an intact store resumes, then finds no vehicle)."""
    status = main(["gcs", "--connect", "udpin:127.0.0.1:0", "--mission", "demo", "--operator", "sim", "--resume",
                   "--db", str(db), "--wait", "0.2"])
    out, err = capsys.readouterr()
    return status, out, err


def _refused_in_one_line(db: Path, capsys: pytest.CaptureFixture[str], says: str) -> str:
    status, out, err = _resume(db, capsys)
    assert status == 2
    assert "resumed" not in out
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"swarm-alloc: error: {db}: ") and says in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def intact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("store") / "station.db"
    _resumable_store(db)
    return db


def test_an_intact_store_resumes(intact: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    copy = tmp_path / "station.db"
    shutil.copy(intact, copy)
    status, out, _err = _resume(copy, capsys)
    assert "resumed session 1: 12 ratings so far" in out  # what the damaged copies below must not say
    assert status == 2  # no fleet answered


def test_a_store_cut_in_half_is_refused_by_resume(intact: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "station.db"
    shutil.copy(intact, db)
    os.truncate(db, db.stat().st_size // 2)
    _refused_in_one_line(db, capsys, "damaged")


@pytest.mark.parametrize("where", [0.25, 0.5, 0.75])
def test_a_store_with_64_kib_of_garbage_inside_is_refused_by_resume(
    intact: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], where: float
) -> None:
    db = tmp_path / "station.db"
    shutil.copy(intact, db)
    with db.open("r+b") as stream:
        stream.seek(int(db.stat().st_size * where))
        stream.write(np.random.default_rng(64).bytes(64 * 1024))
    line = _refused_in_one_line(db, capsys, "damaged")
    assert "backup" in line


def test_a_store_with_garbage_in_its_header_is_refused(intact: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "station.db"
    shutil.copy(intact, db)
    with db.open("r+b") as stream:
        stream.write(np.random.default_rng(0).bytes(64 * 1024))
    _refused_in_one_line(db, capsys, "not a usable SQLite database")


def test_dev_null_and_a_folder_are_refused_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _refused_in_one_line(Path(os.devnull), capsys, "not a regular file")
    _refused_in_one_line(tmp_path, capsys, "not a regular file (a folder)")


@pytest.fixture
def read_only(tmp_path: Path) -> Iterator[Path]:
    """A store this process may read but not write: mode 0444 — or, for root (who writes through mode bits),
    the immutable attribute (``chattr +i``, Linux, ext2/3/4 and others)."""
    db = tmp_path / "station.db"
    _resumable_store(db, ratings=2)
    if os.geteuid() != 0:
        db.chmod(0o444)
        yield db
        db.chmod(0o644)
        return
    chattr = shutil.which("chattr")
    if chattr is None or subprocess.run([chattr, "+i", str(db)], capture_output=True).returncode != 0:
        pytest.skip("running as root without chattr +i on this file system: no way to make a file read-only")
    try:
        yield db
    finally:
        subprocess.run([chattr, "-i", str(db)], check=True)


def test_a_read_only_store_is_refused_in_one_line(read_only: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _refused_in_one_line(read_only, capsys, "read-only")
    assert "writable" in line


# -- the write-ahead log -------------------------------------------------------------------------------------


def _killed_rater(db: Path, acks: int) -> list[int]:
    """Run the rater (a real process acknowledging ratings as the station does), kill -9 it after ``acks``."""
    process = subprocess.Popen([sys.executable, str(RATER), str(db), "3"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    assert process.stdout is not None
    acked: list[int] = []
    deadline = time.monotonic() + 120
    while len(acked) < acks and time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            break
        acked.append(int(line.split()[1]))
    os.kill(process.pid, signal.SIGKILL)
    rest, err = process.communicate(timeout=30)
    acked += [int(line.split()[1]) for line in rest.splitlines() if line.startswith("ack ")]
    assert len(acked) >= acks, err
    return acked


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[int]]:
    """A store whose writer was killed -9 mid-run: its WAL holds committed frames not yet in the file."""
    db = tmp_path_factory.mktemp("killed") / "station.db"
    acked: list[int] = []
    for _attempt in range(10):  # the kill may land just after a checkpoint restarted the log: no commit in it yet
        acked += _killed_rater(db, 300)
        wal = check_wal(f"{db}-wal")
        assert wal.lost_commits == 0, wal  # a kill -9 damages nothing
        if wal.applied > 0:
            return db, acked
    raise AssertionError(f"ten kills, never a committed frame in the WAL: {wal}")


def _copy(db: Path, folder: Path) -> Path:
    folder.mkdir(exist_ok=True)
    for suffix in ("", "-wal"):
        shutil.copy(f"{db}{suffix}", folder / f"station.db{suffix}")
    return folder / "station.db"


def _sqlite_applies(db: Path) -> int:
    """How many WAL frames SQLite's own recovery keeps (``wal_checkpoint`` reports the log's size)."""
    with sqlite3.connect(db) as raw:
        _busy, log, _done = raw.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
    return int(log)


def test_the_wal_check_reads_the_frames_as_sqlite_recovers_them(killed: tuple[Path, list[int]],
                                                                  tmp_path: Path) -> None:
    db, _acked = killed
    frames = check_wal(f"{db}-wal").frames
    rng = np.random.default_rng(7)
    for k, frame in enumerate([0, *rng.integers(0, frames, size=5)]):
        copy = _copy(db, tmp_path / str(k))
        with open(f"{copy}-wal", "r+b") as stream:  # one flipped bit in one frame's page
            stream.seek(32 + int(frame) * FRAME + 24 + int(rng.integers(0, 4096)))
            byte = stream.read(1)[0]
            stream.seek(-1, os.SEEK_CUR)
            stream.write(bytes([byte ^ (1 << int(rng.integers(0, 8)))]))
        expected = check_wal(f"{copy}-wal").applied
        assert _sqlite_applies(copy) == expected, f"frame {frame}"
    intact = _copy(db, tmp_path / "intact")
    assert _sqlite_applies(intact) == check_wal(f"{intact}-wal").applied > 0


def test_a_damaged_wal_is_refused_instead_of_silently_dropping_commits(
    killed: tuple[Path, list[int]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db, _acked = killed
    copy = _copy(db, tmp_path / "damaged")
    applied = check_wal(f"{copy}-wal").applied
    with open(f"{copy}-wal", "r+b") as stream:  # a flipped bit in a frame well before the last commit
        stream.seek(32 + (applied // 2) * FRAME + 24 + 100)
        byte = stream.read(1)[0]
        stream.seek(-1, os.SEEK_CUR)
        stream.write(bytes([byte ^ 0x10]))
    before = Path(f"{copy}-wal").read_bytes()
    with pytest.raises(StoreError, match=r"station\.db-wal is damaged at frame \d+ of \d+: SQLite would silently "
                                         r"drop the committed transactions") as refused:
        Store.open(copy)
    assert "move station.db-wal aside" in str(refused.value)
    assert Path(f"{copy}-wal").read_bytes() == before  # the evidence is kept (SQLite never opened it)
    line = _refused_in_one_line(copy, capsys, "write-ahead log")
    assert "Traceback" not in line


def test_a_wal_with_a_damaged_header_is_refused(killed: tuple[Path, list[int]], tmp_path: Path) -> None:
    db, _acked = killed
    copy = _copy(db, tmp_path / "header")
    with open(f"{copy}-wal", "r+b") as stream:
        stream.seek(16)  # salt 1: every frame then belongs to no log, and SQLite would ignore them all
        stream.write(b"\xde\xad\xbe\xef")
    with pytest.raises(StoreError, match="damaged in its header"):
        Store.open(copy)


def test_no_acknowledged_rating_lives_only_in_the_wal(killed: tuple[Path, list[int]], tmp_path: Path) -> None:
    """Each rating is checkpointed into the file before it is acknowledged: even a WAL lost whole (set aside,
    as the refusal above says to do) loses no acknowledged rating."""
    db, acked = killed
    copy = _copy(db, tmp_path / "aside")
    Path(f"{copy}-wal").rename(tmp_path / "aside" / "station.db-wal.damaged")
    with Store.open(copy) as store:
        stored = {r.id for r in store.ratings([s.id for s in store.sessions()])}
    missing = sorted(set(acked) - stored)
    assert not missing, f"acknowledged ratings only in the WAL: {missing[:10]} ({len(missing)})"


def test_an_intact_wal_after_kill_9_opens_with_every_acknowledged_rating(killed: tuple[Path, list[int]],
                                                                         tmp_path: Path) -> None:
    db, acked = killed
    copy = _copy(db, tmp_path / "whole")
    with Store.open(copy) as store:
        stored = {r.id for r in store.ratings([s.id for s in store.sessions()])}
    assert set(acked) <= stored


def test_the_store_syncs_every_commit(tmp_path: Path) -> None:
    with Store.open(tmp_path / "s.db") as store:
        assert store._db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
        assert store._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_a_damaged_estimator_state_is_one_clear_error_on_resume(intact: Path, tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "station.db"
    shutil.copy(intact, db)
    with sqlite3.connect(db) as raw:  # bytes damaged inside a page: quick_check cannot see them
        raw.execute("UPDATE estimator_states SET state_json = substr(state_json, 1, 100) || 'garbage'"
                    " WHERE id = (SELECT MAX(id) FROM estimator_states)")
    _refused_in_one_line(db, capsys, "the latest estimator state is damaged")
    with sqlite3.connect(db) as raw:
        raw.execute("UPDATE estimator_states SET state_json = '{\"name\": \"bayes\"}'"
                    " WHERE id = (SELECT MAX(id) FROM estimator_states)")
    _refused_in_one_line(db, capsys, "cannot be restored")
