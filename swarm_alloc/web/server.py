"""The console's HTTP server (aiohttp): the page, its assets, a websocket of live snapshots, and the actions.

Routes (all behind :class:`~swarm_alloc.web.security.Guard`; anything refused gets 403)::

    GET  /                 the page (the token is put in a <meta> of it; the cookie is set)
    GET  /static/{name}    the page's own script and style (package data; no CDN, no map tiles)
    GET  /api/layout       the mission's static layout (classes, areas, drones, homes)
    GET  /api/state        one live snapshot (the same JSON the websocket pushes)
    GET  /ws               websocket: {"type": "state", ...} every push interval and at once on a new review
    POST /api/rate         {"cycle": k, "answer": "good" | "bad" | "skip"}   the flown plan of ended cycle k
    POST /api/answer       {"question": q, "answer": "good" | "bad" | "skip"}      question q (a plan not flown)
                           {"question": q, "answer": "first" | "second" | "skip"}  (a comparison of two)
    POST /api/override     {"cycle": k, "flows": [[...], ...]}   the operator's own plan for cycle k: flown if k
                           is running, learned if k waits for its rating
    POST /api/pause        hold the fleet and the station's clock
    POST /api/resume       continue

Statuses: 400 with {"error": ...} for a malformed body, a bad answer or an infeasible plan; 409 for an answer
to something no longer asked (another console answered first, a timeout, the cycle ended); 404 for a question
number never given out.

POST bodies must be ``application/json``. Responses carry a strict Content-Security-Policy (only the console's
own origin), ``Referrer-Policy: no-referrer`` (the token is in the URL) and ``Cache-Control: no-store``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from importlib import resources
from typing import Any

from aiohttp import WSMsgType, web

from swarm_alloc.errors import (
    CannotCorrect,
    ConsoleNotStarted,
    InvalidProblemError,
    NoPendingQuestion,
    NoPendingReview,
    StationError,
)
from swarm_alloc.station.jsonable import jsonable
from swarm_alloc.web.pause import FleetPause, PausableDriver
from swarm_alloc.web.security import COOKIE, Guard
from swarm_alloc.web.view import ConsoleView, mission_layout

_log = logging.getLogger(__name__)

#: the page's assets (package data of swarm_alloc.web) and their content types
ASSETS = {"console.js": "text/javascript", "console.css": "text/css"}


def _asset(name: str) -> str:
    return resources.files("swarm_alloc.web").joinpath("static", name).read_text(encoding="utf-8")


class ConsoleServer:
    """Serves one operator's console for one station on ``host``:``port`` (0 = a free port)."""

    def __init__(self, operator: Any, station: Any, *, host: str, port: int, token: str,
                 push_interval_s: float = 0.5) -> None:
        self.operator = operator
        self.station = station
        self.host = host
        self.requested_port = port
        self.token = token
        self.push_interval_s = push_interval_s
        self.driver = station.driver if isinstance(station.driver, PausableDriver) else PausableDriver(station.driver)
        station.driver = self.driver  # the console can stop the station's clock (pause)
        self.pause = FleetPause(station, self.driver)
        # heartbeat ages on the link's own clock (a replay's is the fleet's virtual time; a link without one: monotonic)
        link_clock = getattr(station.link, "clock", None)
        self.view = ConsoleView(station, station.link, time.monotonic if link_clock is None else link_clock.now)
        self.guard: Guard | None = None
        self._runner: web.AppRunner | None = None
        self._sockets: set[web.WebSocketResponse] = set()
        self._changed = asyncio.Event()

    # -- life cycle --------------------------------------------------------------------------------------

    def app(self) -> web.Application:
        app = web.Application(middlewares=[self._guard_middleware], client_max_size=256 * 1024)
        app.router.add_get("/", self._index)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/favicon.ico", self._no_icon)
        app.router.add_get("/api/layout", self._layout)
        app.router.add_get("/api/state", self._state)
        app.router.add_get("/ws", self._websocket)
        app.router.add_post("/api/rate", self._rate)
        app.router.add_post("/api/answer", self._answer)
        app.router.add_post("/api/override", self._override)
        app.router.add_post("/api/pause", self._pause)
        app.router.add_post("/api/resume", self._resume)
        return app

    async def start(self) -> None:
        self._runner = web.AppRunner(self.app(), access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.requested_port)
        await site.start()
        address = self._runner.addresses[0]
        self.guard = Guard(self.token, self.host, int(address[1]))

    async def stop(self) -> None:
        for ws in list(self._sockets):
            with contextlib.suppress(Exception):
                await ws.close()
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    @property
    def port(self) -> int:
        if self.guard is None:
            raise ConsoleNotStarted("the console's port")
        return self.guard.port

    @property
    def url(self) -> str:
        """``http://host:port/?token=…`` — what the operator opens."""
        if self.guard is None:
            raise ConsoleNotStarted("the console's URL")
        return f"{self.guard.origin()}/?token={self.token}"

    def notify(self) -> None:
        """Push a snapshot to every open console now (a review arrived or was answered, …)."""
        self._changed.set()
        self._changed = asyncio.Event()

    # -- security ----------------------------------------------------------------------------------------

    @web.middleware
    async def _guard_middleware(self, request: web.Request, handler: Any) -> web.StreamResponse:
        if self.guard is None:  # the app serves only after start()
            raise web.HTTPServiceUnavailable()
        websocket = request.path == "/ws"
        reason = self.guard.refusal(request.method, request.query.get("token"), request.headers, request.cookies,
                                    websocket=websocket)
        if reason is not None:
            response: web.StreamResponse = web.Response(status=403, text=f"403 forbidden: {reason}\n")
        else:
            if request.method == "POST" and request.content_type != "application/json":
                response = web.json_response({"error": "expected an application/json body"}, status=415)
            else:
                response = await handler(request)
        if not response.prepared:
            hosts = self.guard.allowed_hosts(request.headers.get("Host", ""))
            connect = " ".join(f"ws://{h}" for h in sorted(hosts) if not h.startswith("["))
            response.headers["Content-Security-Policy"] = (
                f"default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
                f"connect-src 'self' {connect}; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
            )
            response.headers["X-Frame-Options"] = "DENY"
            response.headers["X-Content-Type-Options"] = "nosniff"
            response.headers["Referrer-Policy"] = "no-referrer"
            response.headers["Cache-Control"] = "no-store"
        return response

    # -- pages and data ----------------------------------------------------------------------------------

    async def _index(self, request: web.Request) -> web.Response:
        page = _asset("index.html").replace("{{TOKEN}}", self.token)
        response = web.Response(text=page, content_type="text/html")
        response.set_cookie(COOKIE, self.token, httponly=True, samesite="Strict", path="/")
        return response

    async def _no_icon(self, request: web.Request) -> web.Response:
        return web.Response(status=204)

    async def _static(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        if name not in ASSETS:
            raise web.HTTPNotFound()
        return web.Response(text=_asset(name), content_type=ASSETS[name])

    async def _layout(self, request: web.Request) -> web.Response:
        return web.json_response(mission_layout(self.station.mission))

    def state(self) -> dict[str, Any]:
        """One live snapshot plus the console's own state (pending review, pending question, paused)."""
        snapshot = self.view.snapshot()
        pending = self.operator.pending
        snapshot["review"] = None if pending is None or pending.answer.done() else pending.as_json()
        question = self.operator.question
        snapshot["question"] = None if question is None or question.answer.done() else question.as_json(
            self.view.estimate(), [c.name for c in self.station.mission.classes], list(self.station.sysids))
        snapshot["paused"] = self.pause.paused
        snapshot["type"] = "state"
        return snapshot

    async def _state(self, request: web.Request) -> web.Response:
        return web.json_response(self.state(), dumps=_dumps)

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=20.0)
        await ws.prepare(request)
        self._sockets.add(ws)
        reader = asyncio.ensure_future(self._drain(ws))
        try:
            while not ws.closed and not reader.done():
                changed = self._changed
                await ws.send_str(_dumps(self.state()))
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(changed.wait(), self.push_interval_s)
        except (ConnectionResetError, RuntimeError):
            pass
        finally:
            reader.cancel()
            self._sockets.discard(ws)
        return ws

    @staticmethod
    async def _drain(ws: web.WebSocketResponse) -> None:
        async for message in ws:  # the page sends nothing that matters; this notices the close
            if message.type == WSMsgType.ERROR:
                break

    # -- actions -----------------------------------------------------------------------------------------

    async def _body(self, request: web.Request) -> dict[str, Any]:
        """The request's JSON object, or 400 saying why not (never a 500 for what a client sends)."""
        try:
            body = json.loads(await request.text())
        except RecursionError:
            raise _bad_request(f"expected a JSON object nested at most {MAX_NESTING} deep") from None
        except ValueError as error:  # JSONDecodeError, and an integer of more than 4300 digits
            raise _bad_request(f"expected a JSON body ({error})") from None
        if not isinstance(body, dict):
            raise _bad_request("expected a JSON object")
        if _depth(body) > MAX_NESTING:
            raise _bad_request(f"expected a JSON object nested at most {MAX_NESTING} deep")
        return body

    @staticmethod
    def _cycle(body: dict[str, Any]) -> int:
        cycle = body.get("cycle")
        if not isinstance(cycle, int) or isinstance(cycle, bool):
            raise InvalidProblemError(f"cycle: expected an integer, got {cycle!r}")
        return cycle

    async def _rate(self, request: web.Request) -> web.Response:
        body = await self._body(request)
        try:
            self.operator.answer(self._cycle(body), _text(body, "answer"))
        except InvalidProblemError as error:
            return _error(error)
        self.notify()
        return web.json_response({"ok": True})

    async def _answer(self, request: web.Request) -> web.Response:
        body = await self._body(request)
        number = body.get("question")
        try:
            if not isinstance(number, int) or isinstance(number, bool):
                raise InvalidProblemError(f"question: expected the question's number, got {number!r}")
            self.operator.answer_question(number, _text(body, "answer"))
        except InvalidProblemError as error:
            return _error(error)
        self.notify()
        return web.json_response({"ok": True})

    async def _override(self, request: web.Request) -> web.Response:
        body = await self._body(request)
        try:
            result = await self.operator.override(self._cycle(body), body.get("flows"))
        except (InvalidProblemError, StationError) as error:
            return _error(error)
        self.notify()
        return web.json_response({"ok": True, **result})

    async def _pause(self, request: web.Request) -> web.Response:
        result = await self.pause.pause()
        self.view.add_event(self.driver.now(), "paused", None, result.as_json())
        self.notify()
        return web.json_response(result.as_json())

    async def _resume(self, request: web.Request) -> web.Response:
        result = await self.pause.resume()
        self.view.add_event(self.driver.now(), "resumed", None, result.as_json())
        self.notify()
        return web.json_response(result.as_json())


#: the deepest nesting a request body may have (a plan is an object holding a list of lists: 3)
MAX_NESTING = 8


def _depth(value: Any, limit: int = MAX_NESTING + 1) -> int:
    """How deeply ``value`` nests lists and objects (stops counting past ``limit``)."""
    if limit <= 0 or not isinstance(value, list | dict):
        return 0
    items = value.values() if isinstance(value, dict) else value
    return 1 + max((_depth(item, limit - 1) for item in items), default=0)


def _text(body: dict[str, Any], key: str) -> str:
    value = body.get(key)
    if not isinstance(value, str):
        raise InvalidProblemError(f"{key}: expected a string, got {value!r}")
    return value


def _error(error: Exception) -> web.Response:
    """The status of a refused action: 404 a question never asked, 409 something no longer asked (or a cycle
    that cannot be corrected now), 400 anything wrong with what was sent."""
    if isinstance(error, NoPendingQuestion):
        status = 409 if error.issued else 404
    elif isinstance(error, NoPendingReview | CannotCorrect | StationError):
        status = 409
    else:
        status = 400
    return web.json_response({"error": str(error)}, status=status)


def _bad_request(problem: str) -> web.HTTPBadRequest:
    return web.HTTPBadRequest(text=json.dumps({"error": problem}), content_type="application/json")


def _dumps(value: Any) -> str:
    """JSON for the page: numpy values as plain ones, NaN and infinities as null."""
    try:  # the common case, all in json's C encoder: nothing to turn into null
        return json.dumps(value, allow_nan=False, default=jsonable, separators=(",", ":"))
    except ValueError:
        return json.dumps(jsonable(value, finite=True), allow_nan=False, separators=(",", ":"))
