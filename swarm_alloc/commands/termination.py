"""SIGTERM and SIGHUP end a long-running command as Ctrl-C does: cleanly, its children stopped.

Not a subcommand: what ``gcs`` and ``replay`` wrap their run in. Inside :func:`terminated_as_interrupted`, a
SIGTERM (``kill``, a service manager, a Dask nanny) or a SIGHUP (the terminal closed) is handed to the SIGINT
handler in force: while ``asyncio.run`` runs, that is asyncio's, which cancels the main task — every ``with`` and
``async with`` around the run unwinds (the fleet subprocess is stopped, the link and the store closed) — and then
raises :class:`KeyboardInterrupt` (the CLI's exit status 130); outside it, Python's, which raises at once.
A second signal while unwinding raises at once too (asyncio's rule), for a station that does not stop.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

#: the signals that end a run as SIGINT does
SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _as_interrupt(signum: int, frame: FrameType | None) -> None:
    handler = signal.getsignal(signal.SIGINT)
    if callable(handler):
        handler(signal.SIGINT, frame)
    else:  # SIG_IGN or SIG_DFL: nobody catches SIGINT, so end the run the way Python's default would
        raise KeyboardInterrupt


@contextmanager
def terminated_as_interrupted() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP act as SIGINT (module docstring); a no-op off the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {number: signal.signal(number, _as_interrupt) for number in SIGNALS}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
