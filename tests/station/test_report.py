"""Reports: report.json is clean JSON (no NaN), the HTML is self-contained with its four plots embedded."""

from __future__ import annotations

import json
import math
from pathlib import Path

from swarm_alloc.station.report import REPORT_FORMAT, without_timing, write_report


def _report() -> dict[str, object]:
    cycles = [
        {"cycle": k, "t_start": 60.0 * k, "t_end": 60.0 * (k + 1), "trigger": "period" if k else "start",
         "mode": "normal", "rating": ["good", "bad", None][k % 3], "coincidence": 0.5 + 0.1 * k,
         "regret": 0.1 / (k + 1), "angle_deg": 30.0 - k, "flows": [[1, 0], [0, 2]], "units_planned": 3,
         "units_done": 2, "retries": 0, "lost": []}
        for k in range(4)
    ]
    return {
        "mission": {"name": "t", "seed": 1, "m": 2, "n": 2, "class_names": ["a", "b"], "sysids": [1, 2],
                    "estimator": "bayes", "mode": "normal"},
        "summary": {"cycles": 4, "final_coincidence": 0.8},
        "cycles": cycles,
        "demand": {"t": [0.0, 1.0, 2.0], "raw": [[1.0, math.nan], [2.0, 3.0], [2.5, 3.5]],
                   "smoothed": [[1.0, 2.0], [1.5, 2.5], [2.0, 3.0]], "truth": [[2, 3], [2, 3], [2, 3]]},
        "map": {"homes": {1: [47.0, 8.0], 2: [47.0, 8.001]}, "routes": {1: [[47.0, 8.0], [47.001, 8.0]]},
                "sites": [{"class": 0, "lat": 47.001, "lon": 8.0, "done_by": 1},
                          {"class": 1, "lat": 47.002, "lon": 8.001, "done_by": None}]},
        "events": [{"t": 100.0, "kind": "vehicle_lost", "sysid": 2, "detail": {}}],
        "timing": {"wall_s": 1.25},
    }


def test_report_json_is_strict_json_and_the_html_embeds_every_plot(tmp_path: Path) -> None:
    json_path, html_path = write_report(tmp_path / "out", _report())
    data = json.loads(json_path.read_text(), parse_constant=lambda name: (_ for _ in ()).throw(ValueError(name)))
    assert data["format"] == REPORT_FORMAT
    assert data["demand"]["raw"][0] == [1.0, None]
    assert len(data["cycles"]) == 4
    page = html_path.read_text()
    assert page.count('src="data:image/png;base64,') == 4
    assert "http://" not in page and "https://" not in page  # no external assets
    for title in ("Convergence", "Demand", "Map", "Timeline"):
        assert f"<h2>{title}</h2>" in page


def test_without_timing_drops_only_the_wall_clock_section() -> None:
    report = _report()
    stripped = without_timing(report)
    assert "timing" not in stripped and set(stripped) == set(report) - {"timing"}
