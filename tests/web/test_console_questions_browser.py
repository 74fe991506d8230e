"""Questions about plans not flown and the operator's own plan, in a real browser (headless Chromium) against the
console of a lockstep replay (:mod:`.replays`): the station asks which of two plans is better, the console shows
them side by side (maps and tables) marked "not flown", the key "2" answers it and the station records the
answer; the flying plan edited in the page flies."""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout
from playwright.sync_api import expect

from swarm_alloc.learning.estimators.bayes import BayesEstimator

from .replays import ConsoleReplay, an_edit, mission_with
from .stations import spy_on_corrections

pytestmark = pytest.mark.timeout(420)


def count_comparisons(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The list of comparisons the estimator learns (its own ``observe_comparison`` runs as ever)."""
    learned: list[str] = []
    original = BayesEstimator.observe_comparison

    def observe(self: BayesEstimator, supply: Any, demand: Any, preferred: Any, other: Any) -> None:
        learned.append("comparison")
        original(self, supply, demand, preferred, other)

    monkeypatch.setattr(BayesEstimator, "observe_comparison", observe)
    return learned


@contextmanager
def opened(browser_context: Any, replay: ConsoleReplay) -> Iterator[tuple[Any, list[str]]]:
    """A page on the replay's console, ready; the script errors it raised (the list stays readable after)."""
    page = browser_context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    try:
        page.goto(replay.url)
        page.wait_for_selector("body[data-ready='1']", timeout=60_000)
        yield page, errors
    finally:
        page.close()


def test_a_comparison_is_shown_side_by_side_and_the_2_key_answers_it(tmp_path: Path, browser_context: Any,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    learned = count_comparisons(monkeypatch)
    mission = mission_with(tmp_path, 'estimator = "bayes"\nmode = "normal"\nprior = "value-model"\n'
                                     'questions = ["comparison"]\nquestions_per_hour = 3600\n')
    replay = ConsoleReplay(mission, tmp_path / "out", seed=4, duration=300.0)
    with opened(browser_context, replay) as (page, errors):
        def comparison(state: dict[str, Any]) -> dict[str, Any] | None:
            if state["review"] is not None:  # the flown plans' ratings, by their own key
                page.keyboard.press("g")
            question = state["question"]
            return question if question is not None and question["kind"] == "comparison" else None

        asked = replay.until(comparison, "a comparison")
        panel = page.locator(f"#question[data-question='{asked['id']}']:not(.hidden)")
        expect(panel).to_be_visible(timeout=30_000)
        assert "question — not flown" in panel.locator("h2").inner_text().lower()
        # the two plans side by side, each with its map and its table (read at once: the panel is redrawn live)
        shown = page.eval_on_selector_all("#question .question-plan", """els => els.map(e => {
            const r = e.getBoundingClientRect();
            return {x: r.x, y: r.y, width: r.width, maps: e.querySelectorAll("svg.question-map").length,
                    flows: e.querySelectorAll("svg.question-map line.flow").length,
                    tables: e.querySelectorAll("table").length, text: e.innerText};
        })""")
        assert len(shown) == 2, shown
        assert shown[1]["x"] >= shown[0]["x"] + shown[0]["width"] - 1 and abs(shown[1]["y"] - shown[0]["y"]) < 5
        for box, flows in zip(shown, asked["plans"], strict=True):
            assert box["maps"] == 1 and box["tables"] == 1
            assert box["flows"] == sum(x > 0 for row in flows for x in row)
            assert f"{sum(map(sum, flows))} units" in box["text"]
        assert page.locator("#review:not(.hidden)").count() == 0  # not the rating of a flown plan
        page.keyboard.press("2")
        expect(page.locator(f"#question[data-question='{asked['id']}']")).to_be_hidden(timeout=30_000)
        # the station recorded it under its cycle, and the console lists it there
        page.wait_for_selector(f"#rating-list li[data-cycle='{asked['cycle']}'] "
                               ".question[data-kind='comparison'][data-answer='second']", state="attached",
                               timeout=60_000)
        report = replay.finish()
    assert errors == [], f"script errors on the page: {errors}"
    questions = [q for c in report["cycles"] if c["cycle"] == asked["cycle"] for q in c["questions"]]
    assert [q["kind"] for q in questions][:1] == ["comparison"]
    assert questions[0]["answer"] == "second" and questions[0]["plans"] == asked["plans"]
    assert learned, "the answer was learned as a comparison"
    with sqlite3.connect(tmp_path / "out" / "station.db") as db:
        stored = [json.loads(d) for (d,) in db.execute("SELECT detail_json FROM events WHERE kind = 'question'")]
    assert stored[0]["kind"] == "comparison" and stored[0]["answer"] == "second"
    assert stored[0]["cycle"] == asked["cycle"]


def type_plan(page: Any, flows: list[list[int]]) -> bool:
    """Put ``flows`` into the flying plan's table at once (typing cell by cell is the ended-cycle test's; here a
    cycle of the fast lockstep replay would often end under it); False if the table is not being edited."""
    typed: bool = page.evaluate("""flows => {
        const inputs = document.querySelectorAll("#plan-table input");
        if (!inputs.length) return false;
        for (const input of inputs) {
            if (input.disabled) continue;
            input.value = String(flows[Number(input.dataset.row)][Number(input.dataset.col)]);
            input.dispatchEvent(new Event("input", {bubbles: true}));
        }
        return true;
    }""", flows)
    return typed


def test_the_flying_plan_edited_in_the_page_is_learned_and_flies(tmp_path: Path, browser_context: Any,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    learned = spy_on_corrections(monkeypatch)
    # long cycles (a 10-minute period, no demand trigger), so that a person can edit a plan while it flies: at
    # lockstep speed a demo cycle lasts about a second of wall time
    mission = mission_with(tmp_path, 'estimator = "bayes"\nmode = "normal"\nprior = "value-model"\n',
                           decision_period_s="600.0", demand_threshold="1000.0")
    replay = ConsoleReplay(mission, tmp_path / "out", seed=5, duration=1200.0)
    with opened(browser_context, replay) as (page, errors):
        def flying(state: dict[str, Any]) -> dict[str, Any] | None:
            replay.answer_all(state)
            plan = state["plan"]
            if plan is None or not plan["units_planned"] or plan["corrected"]:
                return None
            return plan if page.locator(f"#plan[data-cycle='{plan['cycle']}']").count() else None

        for _ in range(8):  # a cycle may end while the operator types: the page says so, and they try again
            plan = replay.until(flying, "a plan flying")
            edit = an_edit(plan["flows"], plan["demand"])
            on_screen = f"#plan[data-cycle='{plan['cycle']}']"  # kept while its table is edited
            try:
                page.click("#edit-plan", timeout=2_000)
                page.wait_for_selector("#plan-table input", timeout=2_000)
            except PlaywrightTimeout:
                continue  # between cycles
            shown = page.locator(on_screen)
            if shown.count() == 0 or not type_plan(page, edit) or shown.count() == 0:
                page.keyboard.press("Escape")
                continue  # another cycle by now: the page dropped (or the operator cancels) the edit unsent
            typed = page.eval_on_selector_all("#plan-table input", "els => els.map(e => [e.dataset.row, "
                                              "e.dataset.col, e.value])")
            for _click in range(3):
                try:
                    page.click("#fly-plan", timeout=2_000)
                    break
                except PlaywrightTimeout:
                    # on a loaded machine a click whose wait timed out may still arrive: see what the page says
                    # before clicking again (a second send of the same edit is answered "unchanged", below)
                    try:
                        expect(page.locator("#plan-error")).not_to_have_text("", timeout=5_000)
                        break
                    except AssertionError:
                        continue
            expect(page.locator("#plan-error")).not_to_have_text("", timeout=30_000)
            said = page.locator("#plan-error").inner_text()
            if "flies" in said:
                break
            now = replay.get()
            flown = None if now is None else now["plan"]
            if ("unchanged" in said and flown is not None and flown["cycle"] == plan["cycle"] and flown["corrected"]
                    and flown["flows"] == edit):
                # the same edit sent twice: a click of an earlier try was delivered after its wait timed out, and
                # this edit flies already — the station rightly calls the second one unchanged
                break
            assert any(w in said for w in ("not the running cycle", "neither flying", "ended")), (
                said, plan, edit, typed)
        else:
            raise AssertionError("eight cycles in a row ended before the edit was sent")
        # once the cycle has ended, the console lists it as the operator's plan (it flew: no rating is asked)
        page.wait_for_selector(f"#rating-list li[data-cycle='{plan['cycle']}'].corrected", state="attached",
                               timeout=120_000)
        report = replay.finish()
    assert errors == [], f"script errors on the page: {errors}"
    [cycle] = [c for c in report["cycles"] if c["cycle"] == plan["cycle"]]
    assert cycle["corrected_from"] == plan["flows"] and cycle["flows"] == edit and cycle["rating"] == "skip"
    assert cycle["uploads"] and all(u["ok"] for u in cycle["uploads"])
    assert [([r[1:] for r in s[1:]], [r[1:] for r in c[1:]]) for _, _, s, c in learned] == [(plan["flows"], edit)]
