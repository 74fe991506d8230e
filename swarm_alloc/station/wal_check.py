"""A SQLite write-ahead log read as SQLite's own recovery reads it, so that the store can refuse a log whose damage
would make SQLite silently drop committed transactions (sqlite.org/fileformat2.html#walformat)."""

from __future__ import annotations

import functools
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class WalCheck:
    """What a write-ahead log holds, read as SQLite's recovery reads it (sqlite.org/fileformat2.html#walformat).

    ``frames``: frames in the file (whole ones); ``applied``: those SQLite applies (up to the last commit frame
    before the first frame that fails its salt or checksum); ``lost_commits``: commit frames of the log's
    current generation (its salts) at or after that first failing frame — committed transactions SQLite would
    silently drop; ``damaged_frame``: that frame (1-based) when some are lost, else None. Frames of an earlier
    generation (other salts) and an unfinished transaction's frames are stale by design and count for nothing.
    ``header_ok`` False: SQLite would ignore the whole log (any frame in it counts as a lost commit).
    """

    frames: int
    applied: int
    damaged_frame: int | None
    lost_commits: int
    header_ok: bool = True


_WAL_MAGIC = (0x377F0682, 0x377F0683)  # checksums over little-endian / big-endian 32-bit words
_WAL_VERSION = 3007000
_WAL_HEADER_BYTES = 32
_FRAME_HEADER_BYTES = 24
#: frames checksummed per numpy block (bounds the temporary arrays at ~ 16 MiB for 4 KiB pages)
_WAL_BLOCK_FRAMES = 256


def check_wal(path: str | Path) -> WalCheck:
    """Read the WAL at ``path`` (a missing or empty file holds nothing) without SQLite; see :class:`WalCheck`."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        return WalCheck(0, 0, None, 0)
    if len(data) < _WAL_HEADER_BYTES:
        return WalCheck(0, 0, None, 0)
    magic, version, page_size, _sequence, salt1, salt2, sum1, sum2 = struct.unpack(">8I", data[:32])
    header_ok = (
        magic in _WAL_MAGIC and version == _WAL_VERSION and 512 <= page_size <= 65536
        and page_size & (page_size - 1) == 0
    )
    big = magic == _WAL_MAGIC[1]
    if not header_ok or _wal_checksum(data[:24], big) != (sum1, sum2):
        # SQLite ignores a log with a bad header: all of it. Frames there → their commits would be lost.
        some = (len(data) - _WAL_HEADER_BYTES) // (_FRAME_HEADER_BYTES + 512)  # at least this many frames
        return WalCheck(some, 0, 1 if some else None, 1 if some else 0, header_ok=False)
    frame_bytes = _FRAME_HEADER_BYTES + page_size
    count = (len(data) - _WAL_HEADER_BYTES) // frame_bytes
    if not count:
        return WalCheck(0, 0, None, 0)
    raw = np.frombuffer(data, dtype=np.uint8, count=count * frame_bytes, offset=_WAL_HEADER_BYTES)
    frames = raw.reshape(count, frame_bytes)
    head = frames[:, :_FRAME_HEADER_BYTES].copy().view(">u4")  # page, commit size, salt 1, salt 2, sum 1, sum 2
    current = (head[:, 2] == salt1) & (head[:, 3] == salt2)
    stored = head[:, 4:6].astype(np.uint64)
    seeds = np.vstack([np.array([[sum1, sum2]], dtype=np.uint64), stored[:-1]])
    whole = np.empty(count, dtype=bool)
    for start in range(0, count, _WAL_BLOCK_FRAMES):
        block = slice(start, min(count, start + _WAL_BLOCK_FRAMES))
        body = np.concatenate([frames[block, :8], frames[block, _FRAME_HEADER_BYTES:]], axis=1)
        whole[block] = (_frame_checksums(body, seeds[block], big) == stored[block]).all(axis=1)
    valid = current & whole & (head[:, 0] != 0)
    first_bad = int(np.argmin(valid)) if not valid.all() else count
    commits = np.flatnonzero(valid[:first_bad] & (head[:first_bad, 1] != 0))
    applied = int(commits[-1]) + 1 if commits.size else 0
    if first_bad == count:
        return WalCheck(count, applied, None, 0)
    lost = int(np.count_nonzero(current[first_bad:] & (head[first_bad:, 1] != 0)))
    return WalCheck(count, applied, first_bad + 1 if lost else None, lost)


def _wal_checksum(data: bytes, big: bool, s0: int = 0, s1: int = 0) -> tuple[int, int]:
    """SQLite's WAL checksum of ``data`` (a multiple of 8 bytes) from (s0, s1), in pure Python (the header)."""
    words = struct.unpack(f"{'>' if big else '<'}{len(data) // 4}I", data)
    for k in range(0, len(words), 2):
        s0 = (s0 + words[k] + s1) & 0xFFFFFFFF
        s1 = (s1 + words[k + 1] + s0) & 0xFFFFFFFF
    return s0, s1


def _frame_checksums(body: np.ndarray, seeds: np.ndarray, big: bool) -> np.ndarray:
    """The WAL checksum of each row of ``body`` (F, bytes) started from ``seeds`` (F, 2); (F, 2) uint64.

    One step is linear mod 2³²: s0' = s0 + s1 + x0, s1' = s1 + x1 + s0' = s0 + 2 s1 + x0 + x1, i.e.
    s' = M s + w with M = [[1, 1], [1, 2]] and w = (x0, x0 + x1); after N steps s_N = M^N s_0 + Σ_k M^(N−1−k) w_k.
    uint64 arithmetic wraps mod 2⁶⁴, a multiple of 2³², so reducing at the end is exact.
    """
    words = body.view(">u4" if big else "<u4").astype(np.uint64)
    x0, x1 = words[:, 0::2], words[:, 1::2]
    steps = x0.shape[1]
    powers = _matrix_powers(steps)  # (N, 4): M^(N-1-k) as (a, b, c, d), k = 0 … N-1
    w1 = x0 + x1
    s0 = x0 @ powers[:, 0] + w1 @ powers[:, 1]
    s1 = x0 @ powers[:, 2] + w1 @ powers[:, 3]
    a, b, c, d = (int(v) for v in _matrix_power(steps))
    s0 = s0 + np.uint64(a) * seeds[:, 0] + np.uint64(b) * seeds[:, 1]
    s1 = s1 + np.uint64(c) * seeds[:, 0] + np.uint64(d) * seeds[:, 1]
    return np.stack([s0, s1], axis=1) & np.uint64(0xFFFFFFFF)


def _matrix_power(k: int) -> tuple[int, int, int, int]:
    """M^k mod 2³² for M = [[1, 1], [1, 2]], as (a, b, c, d) = [[a, b], [c, d]]."""
    a, b, c, d = 1, 0, 0, 1
    for _ in range(k):
        a, b, c, d = (a + c) & 0xFFFFFFFF, (b + d) & 0xFFFFFFFF, (a + 2 * c) & 0xFFFFFFFF, (b + 2 * d) & 0xFFFFFFFF
    return a, b, c, d


@functools.cache
def _matrix_powers(steps: int) -> np.ndarray:
    """Rows M^(steps−1−k) (a, b, c, d) for k = 0 … steps−1, uint64 (one table per page size)."""
    rows = [(1, 0, 0, 1)]
    for _ in range(steps - 1):
        a, b, c, d = rows[-1]
        rows.append(((a + c) & 0xFFFFFFFF, (b + d) & 0xFFFFFFFF, (a + 2 * c) & 0xFFFFFFFF, (b + 2 * d) & 0xFFFFFFFF))
    table = np.array(rows[::-1], dtype=np.uint64)
    table.flags.writeable = False
    return table
