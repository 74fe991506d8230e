"""The operator's console in the browser: a local, token-protected live view of the station and the ``web``
operator that rates its flown plans, answers its questions about plans not flown, and gives its own plans
(flown for the running cycle: :mod:`swarm_alloc.web.console_operator`).

``swarm-alloc gcs … --operator web`` (and ``swarm-alloc replay … --operator web``) serve it on 127.0.0.1 and a
free port (``--web-listen HOST:PORT`` to choose) and print ``console: http://127.0.0.1:PORT/?token=…``.
The page is self-contained package data (no CDN, no map tiles): the map is drawn from the mission file's
coordinates. See :mod:`swarm_alloc.web.server` for the routes and :mod:`swarm_alloc.web.security` for the
access rules.

Importing this package is cheap: aiohttp is imported only when a console starts.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarm_alloc.web.console_operator import NoPendingReview, PlanEditError, WebOperator, check_override

__all__ = ["NoPendingReview", "PlanEditError", "WebOperator", "check_override", "serving"]

_LAZY = {"NoPendingReview", "PlanEditError", "WebOperator", "check_override"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from swarm_alloc.web import console_operator

        return getattr(console_operator, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@asynccontextmanager
async def serving(operator: Any, station: Any) -> AsyncIterator[None]:
    """Around ``station.run()``: serve the console if ``operator`` is a :class:`WebOperator`, else do nothing."""
    from swarm_alloc.web.console_operator import WebOperator

    if not isinstance(operator, WebOperator):
        yield
        return
    await operator.start(station)
    try:
        yield
    finally:
        await operator.stop()
