"""The console's rules without a browser: access checks, plan-edit feasibility, the pausable clock, options."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest
from multidict import CIMultiDict

from swarm_alloc.errors import InputFileError
from swarm_alloc.station.operators import PlanReview
from swarm_alloc.web import PlanEditError, check_override
from swarm_alloc.web.options import parse_listen
from swarm_alloc.web.pause import PausableDriver
from swarm_alloc.web.security import COOKIE, HEADER, Guard, new_token

TOKEN = "t" * 43
GUARD = Guard(TOKEN, "127.0.0.1", 8123)
HOST = {"Host": "127.0.0.1:8123"}


def refusal(method: str = "GET", query: str | None = None, cookies: dict[str, str] | None = None,
            websocket: bool = False, **headers: str) -> str | None:
    merged = CIMultiDict({**HOST, **{k.replace("_", "-"): v for k, v in headers.items()}})
    return GUARD.refusal(method, query, merged, cookies or {}, websocket=websocket)


def test_tokens_are_random_and_long() -> None:
    tokens = {new_token() for _ in range(50)}
    assert len(tokens) == 50
    assert all(len(t) >= 43 for t in tokens)


def test_reads_need_the_token_in_query_cookie_or_header() -> None:
    assert refusal() == "missing or wrong access token"
    assert refusal(query="wrong") == "missing or wrong access token"
    assert refusal(query=TOKEN[:-1]) is not None
    assert refusal(query=TOKEN) is None
    assert refusal(cookies={COOKIE: TOKEN}) is None
    assert refusal(**{HEADER.replace("-", "_"): TOKEN}) is None


def test_foreign_host_header_is_refused_even_with_the_token() -> None:
    assert refusal(query=TOKEN, Host="evil.example:8123") is not None
    assert refusal(query=TOKEN, Host="127.0.0.1:9999") is not None
    assert refusal(query=TOKEN, Host="localhost:8123") is None


def test_a_console_on_every_interface_takes_any_host_but_checks_the_origin_against_it() -> None:
    guard = Guard(TOKEN, "0.0.0.0", 8123)
    lan = CIMultiDict({"Host": "192.168.1.20:8123", HEADER: TOKEN})
    assert guard.refusal("GET", TOKEN, lan, {}) is None
    assert guard.refusal("POST", None, lan, {}) is None
    assert guard.refusal("POST", None, CIMultiDict({**lan, "Origin": "http://192.168.1.20:8123"}), {}) is None
    assert guard.refusal("POST", None, CIMultiDict({**lan, "Origin": "http://evil.example"}), {}) is not None
    assert guard.refusal("GET", TOKEN, CIMultiDict({"Host": "192.168.1.20:9999"}), {}) is not None
    assert guard.refusal("GET", None, lan, {}) is None  # the header carries the token
    assert guard.refusal("GET", None, CIMultiDict({"Host": "192.168.1.20:8123"}), {}) is not None
    assert guard.origin() == "http://127.0.0.1:8123"


def test_state_changes_need_the_header_not_just_the_cookie() -> None:
    assert refusal("POST", cookies={COOKIE: TOKEN}) is not None
    assert refusal("POST", query=TOKEN) is not None
    assert refusal("POST", X_Console_Token=TOKEN) is None
    assert refusal("POST", X_Console_Token=TOKEN, Origin="http://127.0.0.1:8123", Sec_Fetch_Site="same-origin") is None


def test_cross_site_state_changes_are_refused() -> None:
    assert "cross-site" in (refusal("POST", X_Console_Token=TOKEN, Origin="http://evil.example") or "")
    assert "cross-site" in (refusal("POST", X_Console_Token=TOKEN, Sec_Fetch_Site="cross-site") or "")
    assert "cross-site" in (refusal("POST", X_Console_Token=TOKEN, Sec_Fetch_Site="same-site") or "")
    assert refusal("POST", X_Console_Token=TOKEN, Origin="null") is not None


def test_websocket_needs_token_and_own_origin() -> None:
    own = "http://127.0.0.1:8123"
    assert refusal(query=TOKEN, websocket=True, Origin=own) is None
    assert refusal(cookies={COOKIE: TOKEN}, websocket=True, Origin=own) is None
    assert refusal(query=TOKEN, websocket=True, Origin="http://evil.example") is not None
    assert refusal(query=TOKEN, websocket=True) is not None
    assert refusal(websocket=True, Origin=own) is not None


def review(flows: list[list[int]], supply: list[int], demand: list[int]) -> PlanReview:
    m, n = len(supply), len(demand)
    x = np.array(flows, dtype=np.int64)
    return PlanReview(
        cycle=3, t=0.0, trigger="period", mode="normal", class_names=("inspect", "photo"),
        sysids=tuple(range(1, n + 1)), supply=np.array(supply), demand=np.array(demand), flows=x, effect=1.0,
        estimate=np.zeros((m, n)), done=np.zeros((m, n), dtype=np.int64),
        unserved=np.array(supply) - x.sum(axis=1),
    )


CAPABLE = [(0, 1), (0, 1), (0,)]  # drone 3 cannot do "photo"
SHOWN = review([[2, 0, 1], [0, 2, 0]], supply=[3, 2], demand=[2, 2, 2])


def test_feasible_edit_is_returned_as_int64() -> None:
    plan = check_override(SHOWN, [[1, 0, 2], [1, 1, 0]], CAPABLE)
    assert plan.dtype == np.int64
    assert plan.tolist() == [[1, 0, 2], [1, 1, 0]]


@pytest.mark.parametrize(
    ("flows", "says"),
    [
        ([[3, 0, 1], [0, 1, 0]], "class inspect: 4 units planned, only 3 open"),
        ([[2, 1, 0], [0, 2, 0]], "drone 2: 3 units planned, it can take 2"),
        ([[2, 1, 0], [0, 0, 1]], "drone 3 cannot do class photo"),
        ([[2, 0, 0], [0, 2, 0]], "4 units in all, expected 5"),
        ([[2, 0, 1.5], [0, 2, 0]], "whole number"),
        ([[2, 0, -1], [1, 2, 1]], "whole number"),
        ([[2, 0], [0, 2]], "expected 2 rows (classes) × 3 columns"),
        ("three", "whole numbers"),
    ],
)
def test_infeasible_edits_are_refused_with_the_reason(flows: object, says: str) -> None:
    with pytest.raises(PlanEditError, match=says.replace("(", r"\(").replace(")", r"\)")):
        check_override(SHOWN, flows, CAPABLE)


class CountingDriver:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    async def advance(self, seconds: float) -> None:
        self.t += seconds

    async def ahead(self, seconds: float) -> bool:
        return False  # like real time: nothing to start ahead


async def test_paused_clock_does_not_advance_until_resumed() -> None:
    driver = PausableDriver(CountingDriver())
    await driver.advance(1.0)
    driver.pause()
    step = asyncio.ensure_future(driver.advance(1.0))
    await asyncio.sleep(0.05)
    assert not step.done()
    assert driver.now() == 1.0
    driver.resume()
    await asyncio.wait_for(step, 5.0)
    assert driver.now() == 2.0


def test_listen_address_parsing() -> None:
    assert parse_listen("127.0.0.1:0") == ("127.0.0.1", 0)
    assert parse_listen("[::1]:8080") == ("::1", 8080)
    for bad in ("127.0.0.1", ":80", "host:port", "127.0.0.1:70000"):
        with pytest.raises(InputFileError, match="--web-listen"):
            parse_listen(bad)


async def test_the_first_answer_for_the_asked_cycle_counts() -> None:
    from swarm_alloc.errors import InvalidProblemError
    from swarm_alloc.web import NoPendingReview, WebOperator

    operator = WebOperator()
    asked = asyncio.ensure_future(operator.rate(SHOWN))
    await asyncio.sleep(0)
    assert operator.pending is not None and operator.pending.cycle == SHOWN.cycle
    with pytest.raises(NoPendingReview, match="cycle 4"):
        operator.answer(4, "good")
    with pytest.raises(InvalidProblemError, match="good, bad or skip"):
        operator.answer(SHOWN.cycle, "maybe")
    operator.answer(SHOWN.cycle, "bad")
    with pytest.raises(NoPendingReview):
        operator.answer(SHOWN.cycle, "good")  # a second console's late click
    assert await asyncio.wait_for(asked, 5.0) == "bad"
    assert operator.pending is None


async def test_a_rating_not_given_in_time_is_lost() -> None:
    from swarm_alloc.web import WebOperator

    said: list[str] = []
    operator = WebOperator(rating_timeout_s=0.05, say=said.append)
    assert await asyncio.wait_for(operator.rate(SHOWN), 5.0) == "lost"
    assert operator.pending is None
    assert said == [f"cycle {SHOWN.cycle}: waiting for your rating in the console"]


def test_a_resumed_session_shows_the_ratings_of_the_sessions_before_it(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from swarm_alloc.station.store import Store
    from swarm_alloc.web.view import earlier_ratings

    with Store.open(tmp_path / "s.db") as store:
        session = dict(mission="demo", mission_sha256="0" * 64, estimator="bayes", m=2, n=3, seed=1, config={},
                       initial_state=None)
        first = store.start_session(resumed_from=None, **session)
        flows = np.array([[1, 0, 1], [0, 1, 0]])
        plan = store.record_plan(first, cycle=4, t=10.0, trigger="period", mode="normal", supply=[2, 1],
                                 demand=[1, 1, 1], flows=flows, objective=3.0, estimate=np.ones((2, 3)),
                                 sysids=[1, 2, 3])
        store.record_rating(first, plan, t=12.0, answer="good", supply=[2, 1], demand=[1, 1, 1], flows=flows,
                            effect=3.0, operator="web", estimator="bayes", estimator_state=None)
        second = store.start_session(resumed_from=first, **session)
        assert earlier_ratings(SimpleNamespace(store=store, session_id=first)) == []
        shown = earlier_ratings(SimpleNamespace(store=store, session_id=second))
    assert shown == [{"cycle": 4, "t": 12.0, "answer": "good", "effect": 3.0, "units_planned": 3, "units_done": None,
                      "earlier_session": first}]
