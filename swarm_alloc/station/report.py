"""Replay reports: ``report.json`` and a self-contained ``report.html`` (plots embedded, no external assets).

``report.json`` (format ``swarm-alloc-report/1``) holds::

    format      "swarm-alloc-report/1"
    mission     name, sha256, seed, m, n, class_names, sysids, estimator, mode, duration_s (virtual)
    summary     cycles, ratings by answer, final coincidence / regret / angle, units done, uploads, retries,
                lost drones, demand RMSE raw and smoothed
    cycles      one record per decision cycle (see :mod:`swarm_alloc.station.shell`, ``CycleRecord``): t_start, t_end,
                trigger, mode, supply a, demand b, flows X, objective, unserved, rating, coincidence, regret,
                plan_regret, angle, uploads, retries, lost, units done, demand raw / smoothed / truth, RMSE
    demand      time series: t (s), raw (k × m; NaN = no reading, stored as null), smoothed (k × m), truth (k × m)
    map         homes {sysid: [lat, lon]}, sites [{class, lat, lon, done_by}], routes {sysid: [[lat, lon], …]}
    events      [{t, kind, sysid, detail}]
    timing      wall-clock figures only (seconds, speed): the one section that differs between equal-seed runs

Everything outside ``timing`` is a function of the mission and the seed, so two replays with the same seed
write the same report apart from that section.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path
from typing import Any

from swarm_alloc.station.jsonable import jsonable

REPORT_FORMAT = "swarm-alloc-report/1"


def without_timing(report: dict[str, Any]) -> dict[str, Any]:
    """The report minus its wall-clock ``timing`` section: what must be equal between equal-seed replays."""
    return {k: v for k, v in report.items() if k != "timing"}


def write_report(out_dir: Path, report: dict[str, Any]) -> tuple[Path, Path]:
    """Write ``report.json`` and ``report.html`` into ``out_dir``; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    data = jsonable({"format": REPORT_FORMAT, **report}, finite=True)
    json_path = out_dir / "report.json"
    json_path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    html_path = out_dir / "report.html"
    html_path.write_text(render_html(data))
    return json_path, html_path


def png_base64(figure: Any) -> str:
    """A matplotlib figure as a base64 PNG, for an ``<img src="data:image/png;base64,…">`` of a self-contained page."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _none_to_nan(values: list[Any]) -> list[float]:
    return [math.nan if v is None else float(v) for v in values]


def _convergence(plt: Any, report: dict[str, Any]) -> Any:
    cycles = report.get("cycles", [])
    figure, left = plt.subplots(figsize=(8, 3.2))
    x = [c["cycle"] for c in cycles]
    left.plot(x, _none_to_nan([c.get("coincidence") for c in cycles]), label="coincidence", color="tab:green")
    left.plot(x, _none_to_nan([c.get("regret") for c in cycles]), label="held-out regret", color="tab:red")
    left.plot(x, _none_to_nan([c.get("plan_regret") for c in cycles]), label="regret of the plan flown",
              color="tab:orange", ls=":", marker=".")
    left.set_xlabel("decision cycle")
    left.set_ylim(-0.02, 1.02)
    right = left.twinx()
    right.plot(x, _none_to_nan([c.get("angle_deg") for c in cycles]), label="angle (deg)", color="tab:blue", ls="--")
    right.set_ylabel("angle to the true reduced matrix (deg)")
    good = [c["cycle"] for c in cycles if c.get("rating") == "good"]
    bad = [c["cycle"] for c in cycles if c.get("rating") == "bad"]
    left.scatter(good, [0.0] * len(good), marker="|", color="tab:green", label="rated good")
    left.scatter(bad, [0.0] * len(bad), marker="x", color="tab:red", label="rated bad")
    lines = left.get_legend_handles_labels()
    more = right.get_legend_handles_labels()
    left.legend(lines[0] + more[0], lines[1] + more[1], loc="center right", fontsize=8)
    left.set_title("convergence: the estimate against the operator's true matrix")
    return figure


def _demand(plt: Any, report: dict[str, Any]) -> Any:
    demand = report.get("demand", {})
    names = report.get("mission", {}).get("class_names", [])
    t = demand.get("t", [])
    raw, smoothed, truth = demand.get("raw", []), demand.get("smoothed", []), demand.get("truth", [])
    figure, axis = plt.subplots(figsize=(8, 3.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, name in enumerate(names):
        color = colors[i % len(colors)]
        if raw:
            axis.scatter(t, _none_to_nan([row[i] for row in raw]), s=3, color=color, alpha=0.25, zorder=1)
        if smoothed:
            axis.plot(t, _none_to_nan([row[i] for row in smoothed]), color=color, lw=1.0, zorder=2,
                      label=f"{name} smoothed")
        if truth:
            axis.plot(t, _none_to_nan([row[i] for row in truth]), color="black", lw=1.1, ls="--", zorder=3,
                      drawstyle="steps-post", alpha=0.8)
            axis.plot([], [], color=color, lw=1.1, ls="--", label=f"{name} truth (black)")
    axis.set_xlabel("mission time (s)")
    axis.set_ylabel("open work units")
    axis.set_title("sensed demand: raw readings (dots), Kalman-smoothed (line), truth (black dashed)")
    axis.legend(fontsize=7, ncol=2)
    return figure


def _map(plt: Any, report: dict[str, Any]) -> Any:
    data = report.get("map", {})
    figure, axis = plt.subplots(figsize=(6, 6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for sysid, route in sorted(data.get("routes", {}).items()):
        if route:
            lat, lon = zip(*route, strict=True)
            axis.plot(lon, lat, lw=0.8, alpha=0.6, label=f"drone {sysid}")
    names = report.get("mission", {}).get("class_names", [])
    sites = data.get("sites", [])
    for i, name in enumerate(names):
        mine = [s for s in sites if s["class"] == i]
        if not mine:
            continue
        done = [s for s in mine if s.get("done_by") is not None]
        axis.scatter([s["lon"] for s in mine], [s["lat"] for s in mine], s=18, color=colors[i % len(colors)],
                     marker="o", facecolors="none", label=f"{name} site")
        axis.scatter([s["lon"] for s in done], [s["lat"] for s in done], s=18, color=colors[i % len(colors)])
    for sysid, home in sorted(data.get("homes", {}).items()):
        axis.scatter([home[1]], [home[0]], marker="^", color="black", s=40)
        axis.annotate(str(sysid), (home[1], home[0]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    axis.set_xlabel("longitude (deg)")
    axis.set_ylabel("latitude (deg)")
    axis.set_title("drones (▲ home), sites (filled = done), routes")
    axis.legend(fontsize=6, loc="best")
    axis.set_aspect("equal", adjustable="datalim")
    return figure


def _timeline(plt: Any, report: dict[str, Any]) -> Any:
    cycles = report.get("cycles", [])
    sysids = report.get("mission", {}).get("sysids", [])
    figure, axis = plt.subplots(figsize=(8, 0.5 + 0.35 * max(len(sysids), 1) + 0.6))
    rating_color = {"good": "tab:green", "bad": "tab:red", "skip": "tab:gray", "lost": "black"}
    for c in cycles:
        start, end = c["t_start"], c.get("t_end") or c["t_start"]
        axis.axvspan(start, end, ymin=0.0, ymax=0.08, color=rating_color.get(c.get("rating") or "", "white"),
                     alpha=0.8)
        if c.get("trigger") not in ("period", "start", "resume"):
            axis.axvline(start, color="tab:orange", lw=0.8, alpha=0.7)
    from matplotlib.colors import to_rgb

    blue = to_rgb("tab:blue")
    for row in range(len(sysids)):
        spans, shades = [], []
        for c in cycles:
            flows = c.get("flows") or []
            busy = sum(flows[i][row] for i in range(len(flows))) if flows else 0
            if busy:
                spans.append((c["t_start"], (c.get("t_end") or c["t_start"]) - c["t_start"]))
                shades.append((*blue, min(1.0, 0.25 + 0.15 * busy)))
        if spans:  # one collection per drone (a bar per cycle with work, shaded by the units planned)
            axis.broken_barh(spans, (row + 0.6, 0.7), facecolors=shades, edgecolors=shades)
    for event in report.get("events", []):
        if event.get("kind") == "vehicle_lost" and event.get("sysid") in sysids:
            axis.scatter([event["t"]], [sysids.index(event["sysid"]) + 0.95], marker="X", color="tab:red", s=50)
    axis.set_yticks([r + 0.95 for r in range(len(sysids))], [f"drone {s}" for s in sysids])
    axis.set_ylim(0, len(sysids) + 0.8)
    axis.set_xlabel("mission time (s)  —  bottom strip: rating per cycle (green good, red bad, grey skip,"
                    " black lost); orange line: re-plan trigger; ✕ drone lost")
    axis.set_title("timeline: work planned per drone and cycle")
    return figure


def render_html(report: dict[str, Any]) -> str:
    """The HTML report: summary table, the four plots as embedded PNGs, and the cycle table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = []
    for title, draw in (("Convergence", _convergence), ("Demand", _demand), ("Map", _map), ("Timeline", _timeline)):
        figure = draw(plt, report)
        figures.append((title, png_base64(figure)))
        plt.close(figure)
    mission = report.get("mission", {})
    summary = report.get("summary", {})
    esc = html.escape
    rows = "".join(f"<tr><th>{esc(str(k))}</th><td>{esc(_fmt(v))}</td></tr>" for k, v in summary.items())
    head_cols = ["cycle", "t_start", "trigger", "mode", "rating", "coincidence", "regret", "plan_regret", "experiment",
                 "angle_deg", "units_planned", "units_done", "retries", "lost"]
    cycle_rows = "".join(
        "<tr>" + "".join(f"<td>{esc(_fmt(c.get(k)))}</td>" for k in head_cols) + "</tr>"
        for c in report.get("cycles", [])
    )
    plots = "".join(
        f'<h2>{esc(title)}</h2><img alt="{esc(title)}" src="data:image/png;base64,{data}">' for title, data in figures
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>swarm-alloc replay: {esc(str(mission.get("name", "")))}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 60em; }}
table {{ border-collapse: collapse; font-size: 0.85em; }}
td, th {{ border: 1px solid #ccc; padding: 2px 6px; text-align: right; }}
img {{ max-width: 100%; }}
</style></head><body>
<h1>Replay of mission “{esc(str(mission.get("name", "")))}”, seed {esc(str(mission.get("seed", "")))}</h1>
<p>{esc(str(mission.get("m", "")))} task classes × {esc(str(mission.get("n", "")))} drones; estimator
{esc(str(mission.get("estimator", "")))} in {esc(str(mission.get("mode", "")))} mode.</p>
<h2>Summary</h2><table>{rows}</table>
{plots}
<h2>Cycles</h2><table><tr>{"".join(f"<th>{esc(k)}</th>" for k in head_cols)}</tr>{cycle_rows}</table>
</body></html>
"""


def _fmt(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, list):
        return ", ".join(_fmt(v) for v in value) or "–"
    return str(value)
