"""The command-line options of the console (shared by ``gcs`` and ``replay``; no heavy imports here)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from swarm_alloc.errors import InputFileError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--web-listen`` and ``--web-rating-timeout`` (used with ``--operator web``)."""
    parser.add_argument("--web-listen", default="127.0.0.1:0", metavar="HOST:PORT",
                        help="with --operator web: where the browser console listens (default: %(default)s, a "
                             "free port on this machine only; the URL with its access token is printed)")
    parser.add_argument("--web-rating-timeout", type=float, default=None, metavar="S",
                        help="with --operator web: count a rating, or a question about plans not flown, as lost "
                             "after S s without an answer (default: wait for the operator)")


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6) → (host, port); a bad one is an ``InputFileError``."""
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise InputFileError("--web-listen", "", "HOST:PORT, e.g. 127.0.0.1:8080 (port 0: a free one)", text)
    return host, int(port)


def web_operator(args: argparse.Namespace, say: Callable[[str], None]) -> Any:
    """The ``web`` operator the options ask for."""
    from swarm_alloc.web.console_operator import WebOperator

    host, port = parse_listen(getattr(args, "web_listen", "127.0.0.1:0"))
    timeout = getattr(args, "web_rating_timeout", None)
    if timeout is not None and not timeout > 0:
        raise InputFileError("--web-rating-timeout", "", "a number of seconds > 0", timeout)
    if host not in ("127.0.0.1", "localhost", "::1"):
        say(f"warning: the console listens on {host}, reachable from other machines (the token still guards it)")
    return WebOperator(host=host, port=port, rating_timeout_s=timeout, say=say)


def console_of(args: argparse.Namespace, say: Callable[[str], None]) -> tuple[Any | None, Any | None]:
    """(operator, console) for ``--operator web``: the web operator and the context that serves the browser
    console around the station's run; (None, None) for any other operator (the station picks its own)."""
    if getattr(args, "operator", None) != "web":
        return None, None
    from swarm_alloc.web import serving

    operator = web_operator(args, say)

    def console(station: Any) -> Any:
        return serving(operator, station)

    return operator, console
