"""``.tlog`` recording: every packet in and out, each preceded by its 8-byte big-endian Unix time in µs.

That is the format of MAVProxy and QGroundControl telemetry logs, which pymavlink's ``mavlogdump.py`` reads.
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Callable
from typing import BinaryIO

__all__ = ["TlogWriter"]

_TIMESTAMP = struct.Struct(">Q")


class TlogWriter:
    """Append packets to a ``.tlog`` file (``path`` is created or truncated; or pass an open binary ``file``).

    ``wall_time`` gives the Unix time in seconds stamped on each packet.
    """

    def __init__(
        self,
        target: str | os.PathLike[str] | BinaryIO,
        *,
        wall_time: Callable[[], float] = time.time,
    ) -> None:
        if isinstance(target, (str, os.PathLike)):
            self._file: BinaryIO = open(target, "wb")  # noqa: SIM115 - closed by close()
            self._owns = True
        else:
            self._file = target
            self._owns = False
        self._wall_time = wall_time
        self.packets = 0
        self.closed = False

    def write(self, packet: bytes | bytearray) -> None:
        """Record one whole MAVLink packet, stamped with the current wall time."""
        if self.closed:
            return
        self._file.write(_TIMESTAMP.pack(int(self._wall_time() * 1e6)) + bytes(packet))
        self.packets += 1

    def flush(self) -> None:
        if not self.closed:
            self._file.flush()

    def close(self) -> None:
        """Flush, and close the file if this writer opened it."""
        if self.closed:
            return
        self._file.flush()
        if self._owns:
            self._file.close()
        self.closed = True
