"""``swarm-alloc replay … --operator web``: a person in the loop of a lockstep replay, answering in the console.

The fleet's virtual time waits while the console asks; here the "person" answers through the console's own
HTTP API (as the page does: token header, JSON body), alternately good and bad, and skips the questions about
plans not flown, until the replay ends.
"""

from __future__ import annotations

import json
import re
import sqlite3
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path


def test_replay_with_the_web_operator_learns_and_reports_its_answers(tmp_path: Path) -> None:
    out = tmp_path / "replay"
    replay = subprocess.Popen(
        [sys.executable, "-m", "swarm_alloc", "replay", "demo", "--duration", "240", "--out", str(out),
         "--operator", "web", "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        assert replay.stdout is not None
        found = None
        for line in replay.stdout:
            found = re.search(r"console: (http://127\.0\.0\.1:\d+)/\?token=([\w-]+)", line)
            if found:
                break
        assert found, "the replay printed no console URL"
        base, token = found.groups()
        answers: dict[int, str] = {}
        questions: list[int] = []
        deadline = time.monotonic() + 240
        while replay.poll() is None and time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(f"{base}/api/state?token={token}", timeout=10) as response:
                    state = json.loads(response.read())
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                time.sleep(0.2)  # the replay is ending: the console has closed (or closes under this request)
                continue
            review = state["review"]
            if review is not None and review["cycle"] not in answers:
                answer = "good" if len(answers) % 2 == 0 else "bad"
                body = json.dumps({"cycle": review["cycle"], "answer": answer}).encode()
                request = urllib.request.Request(
                    base + "/api/rate", method="POST", data=body,
                    headers={"Content-Type": "application/json", "X-Console-Token": token},
                )
                with urllib.request.urlopen(request, timeout=10) as response:
                    assert response.status == 200
                answers[review["cycle"]] = answer
            question = state["question"]
            if question is not None and question["id"] not in questions:  # a plan not flown: not a rating
                body = json.dumps({"question": question["id"], "answer": "skip"}).encode()
                request = urllib.request.Request(
                    base + "/api/answer", method="POST", data=body,
                    headers={"Content-Type": "application/json", "X-Console-Token": token},
                )
                with urllib.request.urlopen(request, timeout=10) as response:
                    assert response.status == 200
                questions.append(question["id"])
            time.sleep(0.05)
        tail = replay.stdout.read()
        assert replay.wait(60) == 0, tail
    finally:
        if replay.poll() is None:
            replay.kill()
            replay.wait(10)
    assert len(answers) >= 2
    summary = json.loads((out / "report.json").read_text())["summary"]
    assert summary["ratings_good"] == sum(a == "good" for a in answers.values())
    assert summary["ratings_bad"] == sum(a == "bad" for a in answers.values())
    with sqlite3.connect(out / "station.db") as db:
        stored = dict(db.execute("SELECT p.cycle, r.answer FROM ratings r JOIN plans p ON p.id = r.plan_id "
                                 "WHERE r.operator = 'web'").fetchall())
    assert stored == answers
