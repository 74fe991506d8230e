"""The console in a real browser (headless Chromium) against a station flying a simulated fleet.

One station (``swarm-alloc gcs --operator web``) and one ``swarm-alloc sim`` fleet serve the whole module; each
test waits for the console's next question where it needs one.
"""

from __future__ import annotations

import json
import math
import socket
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from threading import Thread
from typing import Any

import pytest
from playwright.sync_api import expect

from swarm_alloc.station.session import resolve_mission

from .conftest import KILLED, LiveConsole

MISSION = resolve_mission("demo")
SYSIDS = {d.sysid for d in MISSION.drones}


def http(console: LiveConsole, path: str, *, method: str = "GET", body: Any = None,
         headers: dict[str, str] | None = None) -> tuple[int, str]:
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    request = urllib.request.Request(console.base + path, data=data, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            return response.status, response.read().decode()
    except urllib.error.HTTPError as error:
        return error.code, error.read().decode()


def state(console: LiveConsole) -> dict[str, Any]:
    status, text = http(console, f"/api/state?token={console.token}")
    assert status == 200, text
    result: dict[str, Any] = json.loads(text)
    return result


def wait_until(check: Callable[[], Any], timeout: float = 90.0, what: str = "condition") -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def page(live_console: LiveConsole, browser_context: Any) -> Iterator[Any]:
    page = browser_context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(live_console.url)
    page.wait_for_selector("body[data-ready='1']", timeout=60_000)
    yield page
    assert errors == [], f"script errors on the page: {errors}"
    page.close()


def strip(extended: list[list[int]]) -> list[list[int]]:
    """A plan (m, n) from the whole decision's extended one (m + 1, n + 1)."""
    return [row[1:] for row in extended[1:]]


def pending_review(page: Any) -> int:
    """Wait until the console asks for a rating; the cycle it asks about."""
    page.wait_for_selector("#review:not(.hidden)", timeout=120_000)
    return int(page.locator("#review-cycle").inner_text())


def stored_rating(console: LiveConsole, cycle: int) -> tuple[str, str, dict[str, Any]]:
    """(answer, operator, estimator state after it) of the rating of ``cycle``'s plan, once committed."""

    def find() -> tuple[str, str, dict[str, Any]] | None:
        rows = console.query(
            "SELECT r.answer, r.operator, s.state_json FROM ratings r JOIN plans p ON p.id = r.plan_id "
            "LEFT JOIN estimator_states s ON s.rating_id = r.id WHERE p.cycle = ?", cycle)
        if not rows:
            return None
        answer, operator, state_json = rows[0]
        return answer, operator, json.loads(state_json)

    found: tuple[str, str, dict[str, Any]] = wait_until(find, what=f"the rating of cycle {cycle} in the store")
    return found


# ------------------------------------------------------------------------------------------------ access


def test_requests_without_the_token_are_refused(live_console: LiveConsole) -> None:
    for path in ("/", "/api/state", "/api/layout", "/static/console.js", "/ws"):
        status, text = http(live_console, path)
        assert status == 403, (path, status)
        assert "forbidden" in text
    assert http(live_console, "/api/state?token=not-the-token")[0] == 403
    assert http(live_console, f"/api/state?token={live_console.token}")[0] == 200
    status, page = http(live_console, f"/?token={live_console.token}")
    assert status == 200 and "swarm-alloc console" in page


def test_cross_site_and_forged_state_changes_are_refused(live_console: LiveConsole) -> None:
    token = live_console.token
    json_type = {"Content-Type": "application/json"}
    attempts = [
        {**json_type},                                                           # no token at all
        {**json_type, "Cookie": f"swarm_console={token}"},                       # the cookie alone (a form)
        {**json_type, "X-Console-Token": token, "Origin": "http://evil.example"},
        {**json_type, "X-Console-Token": token, "Sec-Fetch-Site": "cross-site"},
        {**json_type, "X-Console-Token": token, "Host": "evil.example"},         # DNS rebinding
    ]
    for headers in attempts:
        status, _ = http(live_console, f"/api/pause?token={token}", method="POST", body={}, headers=headers)
        assert status == 403, headers
    status, _ = http(live_console, "/api/pause", method="POST", body=b"a=1",
                     headers={"X-Console-Token": token, "Content-Type": "application/x-www-form-urlencoded"})
    assert status == 415
    assert state(live_console)["paused"] is False


def test_a_hostile_page_in_the_browser_cannot_pause_the_fleet(live_console: LiveConsole, browser_context: Any,
                                                              page: Any) -> None:
    """A page of another origin, opened in the same browser (which holds the console's cookie), POSTs to the
    console with credentials: the browser sends no token header, so the request is refused."""
    target = live_console.base + "/api/pause"
    html = f"""<!doctype html><script>
      fetch({json.dumps(target)}, {{method: "POST", credentials: "include", mode: "no-cors",
        headers: {{"Content-Type": "text/plain"}}, body: "{{}}"}}).then(() => document.title = "sent",
        () => document.title = "failed");
    </script>""".encode()

    class Hostile(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.end_headers()
            self.wfile.write(html)

        def log_message(self, *args: Any) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Hostile)
    Thread(target=server.serve_forever, daemon=True).start()
    hostile = browser_context.new_page()
    try:
        hostile.goto(f"http://localhost:{server.server_address[1]}/")
        hostile.wait_for_function("document.title !== ''", timeout=30_000)
    finally:
        hostile.close()
        server.shutdown()
    time.sleep(0.5)
    assert state(live_console)["paused"] is False


# ------------------------------------------------------------------------------------------------ the view


def test_page_loads_and_the_map_shows_every_drone(page: Any, tmp_path: Path) -> None:
    expect(page.locator("#map g.drone")).to_have_count(len(SYSIDS), timeout=60_000)
    shown = {int(s) for s in page.eval_on_selector_all("#map g.drone", "els => els.map(e => e.dataset.sysid)")}
    assert shown == SYSIDS
    assert page.locator("#drones tbody tr").count() == len(SYSIDS)
    # task sites with their smoothed demand, one label per class of the mission
    labels = page.eval_on_selector_all("#map text.site", "els => els.map(e => e.textContent)")
    assert [label.split(":")[0] for label in labels] == [c.name for c in MISSION.classes]
    assert all("demand" in label for label in labels)
    assert page.locator("#connection").inner_text() == "live"
    shot = tmp_path / "console.png"
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 10_000


def test_routes_of_the_current_missions_are_drawn(live_console: LiveConsole, page: Any) -> None:
    def routed() -> list[int]:
        return [d["sysid"] for d in state(live_console)["drones"] if d["route"]]

    flying = wait_until(routed, what="a drone with a mission")
    page.wait_for_selector("#map polyline.route", state="attached", timeout=30_000)
    drawn = {int(s) for s in page.eval_on_selector_all("#map polyline.route", "els => els.map(e => e.dataset.sysid)")}
    assert drawn & set(flying)


# ---------------------------------------------------------------------------------------- what the operator does


def test_a_good_click_reaches_the_estimator_and_is_stored(live_console: LiveConsole, page: Any) -> None:
    cycle = pending_review(page)
    flows = state(live_console)["review"]["flows"]
    page.click("#rate-good")
    answer, operator, estimator_state = stored_rating(live_console, cycle)
    assert (answer, operator) == ("good", "web")
    # the estimator took it: the state stored with the rating ends with this plan, rated good (the estimator
    # learns the whole decision: its plans are extended by a dummy row and column)
    assert strip(estimator_state["plans"][-1]) == flows
    assert estimator_state["good"][-1] is True
    page.wait_for_selector(f"#rating-list li[data-cycle='{cycle}'].good", timeout=30_000)


def test_the_b_key_rates_bad(live_console: LiveConsole, page: Any) -> None:
    cycle = pending_review(page)
    page.keyboard.press("b")
    answer, operator, estimator_state = stored_rating(live_console, cycle)
    assert (answer, operator) == ("bad", "web")
    assert estimator_state["good"][-1] is False
    assert "agreement" in page.locator("#agreement-caption").inner_text()


def _an_edit(review: dict[str, Any]) -> list[list[int]] | None:
    """A feasible change of the shown plan: one unit moved to another capable drone with room, or a swap."""
    x = [row[:] for row in review["flows"]]
    b = review["demand"]
    m, n = len(x), len(b)
    capable = [set(d.capabilities) for d in MISSION.drones]
    load = [sum(x[i][j] for i in range(m)) for j in range(n)]
    for i in range(m):
        for j in range(n):
            for k in range(n):
                if x[i][j] and k != j and load[k] < b[k] and i in capable[k]:
                    x[i][j] -= 1
                    x[i][k] += 1
                    return x
    for i in range(m):
        for j in range(n):
            for i2 in range(m):
                for j2 in range(n):
                    if (i != i2 and j != j2 and x[i][j] and x[i2][j2] and i in capable[j2] and i2 in capable[j]):
                        x[i][j] -= 1
                        x[i2][j2] -= 1
                        x[i][j2] += 1
                        x[i2][j] += 1
                        return x
    return None


def _type_plan(page: Any, flows: list[list[int]]) -> None:
    for i, row in enumerate(flows):
        for j, value in enumerate(row):
            cell = page.locator(f"#review-table input[data-row='{i}'][data-col='{j}']")
            if cell.is_enabled():
                cell.fill(str(value))


def test_an_override_of_an_ended_cycle_is_checked_then_learned_not_flown(live_console: LiveConsole,
                                                                         page: Any) -> None:
    """The operator's own plan for a cycle that ended and waits for its rating: learned through the core as a
    correction (the rating is then skip), stored as a ``correction`` event, not flown."""
    for _ in range(10):  # the first plan that can be edited at all
        cycle = pending_review(page)
        review = state(live_console)["review"]
        edit = _an_edit(review)
        if edit is not None:
            break
        page.keyboard.press("s")
        wait_until(lambda: (r := state(live_console)["review"]) is None or r["cycle"] != cycle,  # noqa: B023
                   what=f"the rating of cycle {cycle} to be taken")
    else:
        raise AssertionError("ten plans in a row left nothing to edit")
    page.keyboard.press("e")
    page.wait_for_selector("#review-table input", timeout=10_000)
    # infeasible first: one more unit of class 0 than is open
    too_many = [row[:] for row in review["flows"]]
    j = next(j for j, d in enumerate(MISSION.drones) if 0 in d.capabilities)
    too_many[0][j] += review["supply"][0] + 1
    _type_plan(page, too_many)
    page.click("#override")
    expect(page.locator("#review-error")).not_to_have_text("", timeout=10_000)
    assert "open (a)" in page.locator("#review-error").inner_text() or "can take" in page.locator(
        "#review-error").inner_text()
    assert not live_console.query("SELECT id FROM events WHERE kind IN ('demonstration', 'correction')")
    # then a feasible one, submitted with Enter
    _type_plan(page, edit)
    page.locator("#review-table input:not([disabled])").first.press("Enter")
    answer, _operator, _estimator_state = stored_rating(live_console, cycle)
    stored = live_console.query("SELECT detail_json FROM events WHERE kind IN ('demonstration', 'correction')")
    assert len(stored) == 1
    detail = json.loads(stored[0][0])
    assert detail["cycle"] == cycle and detail["corrected"] == edit and detail["shown"] == review["flows"]
    assert detail["flown"] is False
    assert answer == "skip"  # the correction is the answer
    page.wait_for_selector("#event-list li[data-kind='correction']", timeout=30_000)


def test_pause_holds_the_fleet_and_resume_continues(live_console: LiveConsole, page: Any) -> None:
    def flying() -> list[int]:
        return [d["sysid"] for d in state(live_console)["drones"]
                if d["mode"] == "MISSION" and d["armed"] and d["route"] and d["link"] == "ok" and (d["alt"] or 0) > 5]

    def flying_or_answer() -> list[int]:
        if page.locator("#review:not(.hidden)").count():
            page.keyboard.press("g")  # the station plans the next cycle and sends the drones out
        return flying()

    wait_until(flying_or_answer, what="a drone flying a mission")
    page.click("#pause")
    now = wait_until(lambda: (s := state(live_console))["paused"] and any(e["kind"] == "paused" for e in s["events"])
                     and s, what="the console to pause")
    paused_event = [e for e in now["events"] if e["kind"] == "paused"][-1]
    held = [int(s) for s in paused_event["detail"]["commanded"]]
    assert held, paused_event
    assert "NAV_LOITER_UNLIM" in "".join(paused_event["detail"]["commanded"].values())  # sitl_mock's fall-back
    wait_until(lambda: all(d["mode"] != "MISSION" for d in state(live_console)["drones"] if d["sysid"] in held),
               what="the held drones to leave MISSION mode")

    def positions() -> dict[int, tuple[float, float]]:
        return {d["sysid"]: (d["east"], d["north"]) for d in state(live_console)["drones"] if d["sysid"] in held}

    def moved(before: dict[int, tuple[float, float]], after: dict[int, tuple[float, float]]) -> float:
        return max(math.dist(before[s], after[s]) for s in held)

    time.sleep(0.5)
    before = positions()
    time.sleep(1.0)  # 20 s of mission time: a drone still flying would have gone ~200 m
    assert moved(before, positions()) < 5.0, "a held drone kept flying"
    assert page.locator("#pause").inner_text() == "Resume fleet"
    page.keyboard.press("p")
    wait_until(lambda: not state(live_console)["paused"], what="the console to resume")
    resumed = wait_until(lambda: [e for e in state(live_console)["events"] if e["kind"] == "resumed"],
                         what="the resume to be reported")[-1]
    assert resumed["detail"]["commanded"], resumed  # (a command lost on a loaded machine is reported as failed)
    wait_until(lambda: moved(before, positions()) > 20.0, what=f"a held drone to fly on (resume: {resumed})")
    page.wait_for_selector("#event-list li[data-kind='resumed']", timeout=30_000)


def test_a_lost_drone_is_shown_on_the_map_and_in_the_events(live_console: LiveConsole, page: Any,
                                                             tmp_path: Path) -> None:
    def lost_event() -> bool:
        if page.locator("#review:not(.hidden)").count():
            page.keyboard.press("s")  # the station looks at the fleet again once the rating is answered
        kinds = [(e["kind"], e["sysid"]) for e in state(live_console)["events"]]
        return ("vehicle_lost", KILLED) in kinds

    wait_until(lost_event, what=f"drone {KILLED} to be reported lost")
    page.wait_for_selector(f"#map g.drone[data-sysid='{KILLED}'][data-link='lost']", timeout=30_000)
    page.wait_for_selector("#event-list li[data-kind='vehicle_lost']", timeout=30_000)
    assert "lost" in page.locator(f"#drones tr[data-sysid='{KILLED}']").inner_text()
    # the console as the operator sees it after a while: a question pending, ratings, a lost drone
    pending_review(page)
    shot = tmp_path / "console-late.png"
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 10_000


def test_signing_rejects_and_malformed_packets_are_reported(live_console: LiveConsole, page: Any) -> None:
    """The station and the fleet sign their traffic: an unsigned HEARTBEAT sent to the station's port is rejected
    as a bad signature, a frame with a broken checksum is dropped; the console reports both."""
    from pymavlink.dialects.v20 import common as mavlink

    intruder = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
    heartbeat = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(intruder)
    broken = bytearray(heartbeat)
    broken[-1] ^= 0xFF
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        for _ in range(3):
            sock.sendto(heartbeat, ("127.0.0.1", live_console.mavlink_port))
            sock.sendto(bytes(broken), ("127.0.0.1", live_console.mavlink_port))

    def reported() -> bool:
        if page.locator("#review:not(.hidden)").count():
            page.keyboard.press("s")
        kinds = {e["kind"] for e in state(live_console)["events"]}
        return {"signing_rejects", "malformed_packets"} <= kinds

    wait_until(reported, what="the rejected packets to be reported")
    page.wait_for_selector("#event-list li[data-kind='signing_rejects']", timeout=30_000)
    assert "bad signature" in page.locator("#event-list li[data-kind='signing_rejects']").first.inner_text()
    assert 42 not in {d["sysid"] for d in state(live_console)["drones"]}
