"""``summary.html``: one self-contained page (plots embedded as PNG) over a study's finished replays.

Per mission: coincidence against decision cycle for each configuration — the mean over seeds with a band of
± one standard deviation, and small multiples with every seed's curve — then a table per configuration: replays
finished / failed, cycles to 95 % (the first cycle from which the seed-mean coincidence stays ≥ 0.95, DESIGN §5
on the cycle axis), final coincidence and regret (mean ± sd over seeds), upload retries and failed uploads per
replay, lost ratings, wall time; a plot of upload retries and failed uploads per configuration; last, every
failed task with its error.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm_alloc.study.spec import Study


def seed_curves(
    study: Study, records: Mapping[str, Mapping[str, Any]], mission: str, config: str, metric: str = "coincidence"
) -> list[list[float]]:
    """Per finished seed of (mission, configuration), ``metric`` per cycle (NaN where missing)."""
    curves = []
    for task in study.tasks:
        if task.mission == mission and task.config == config and task.key in records:
            cycles = records[task.key]["report"].get("cycles", [])
            curves.append([math.nan if c.get(metric) is None else float(c[metric]) for c in cycles])
    return curves


def mean_curve(curves: Sequence[Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation per cycle over the curves that reach that cycle, up to the last cycle that at
    least half of the curves reach (replays have different numbers of cycles: re-plan triggers add some, and a
    tail that one seed alone reaches says little)."""
    if not curves:
        return np.zeros(0), np.zeros(0)
    lengths = sorted((len(c) for c in curves), reverse=True)
    length = lengths[(len(lengths) - 1) // 2]
    grid = np.full((len(curves), length), np.nan)
    for k, curve in enumerate(curves):
        grid[k, : min(len(curve), length)] = curve[:length]
    with np.errstate(invalid="ignore"):
        counts = np.sum(~np.isnan(grid), axis=0)
        mean = np.where(counts > 0, np.nansum(grid, axis=0) / np.maximum(counts, 1), np.nan)
        spread = np.sqrt(np.where(counts > 0, np.nansum((grid - mean) ** 2, axis=0) / np.maximum(counts, 1), np.nan))
    return mean, spread


def config_rows(
    study: Study, records: Mapping[str, Mapping[str, Any]], failures: Mapping[str, Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """One summary row per (mission, configuration) — what the HTML table shows (and what tests check)."""
    from swarm_alloc.study.table import cycles_to

    rows = []
    for mission in study.missions:
        for config in study.configurations:
            tasks = [t for t in study.tasks if t.mission == mission.name and t.config == config.label]
            done = [records[t.key] for t in tasks if t.key in records]
            summaries = [r["report"].get("summary", {}) for r in done]
            curves = seed_curves(study, records, mission.name, config.label)
            mean, _spread = mean_curve(curves)
            drift = drift_cycle(tasks[0].mission_text) if tasks else None
            recovered = None
            if drift is not None and curves and mean.size > drift:
                from swarm_alloc.learning.scores import rounds_to

                reached = rounds_to(np.where(np.isnan(mean), -np.inf, mean), 0.95, start=drift)
                recovered = None if reached is None else reached - drift
            rows.append({
                "mission": mission.name,
                "config": config.label,
                "seeds": len(tasks),
                "finished": len(done),
                "failed": sum(t.key in failures for t in tasks if t.key not in records),
                "cycles_to_95": cycles_to([None if math.isnan(v) else float(v) for v in mean]) if curves else None,
                "drift_at": drift,
                "cycles_to_recover": recovered,
                "final_coincidence": _stats([s.get("final_coincidence") for s in summaries]),
                "final_regret": _stats([s.get("final_regret") for s in summaries]),
                "cycles": _stats([s.get("cycles") for s in summaries]),
                "upload_retries": _stats([s.get("upload_retries") for s in summaries]),
                "failed_uploads": _stats([s.get("failed_uploads") for s in summaries]),
                "ratings_lost": _stats([s.get("ratings_lost") for s in summaries]),
                "wall_s": _stats([r.get("wall_s") for r in done]),
            })
    return rows


def code_versions(records: Mapping[str, Mapping[str, Any]]) -> dict[str, int]:
    """How many finished replays each code digest computed (most first; "unknown" for results without one)."""
    counts: dict[str, int] = {}
    for record in records.values():
        code = str(record.get("code") or "unknown")
        counts[code] = counts.get(code, 0) + 1
    return dict(sorted(counts.items(), key=lambda item: -item[1]))


def drift_cycle(mission_text: str) -> int | None:
    """The cycle of the mission's first operator drift (``[[operator.drift]] at_cycle``), or None."""
    import tomllib

    drifts = tomllib.loads(mission_text).get("operator", {}).get("drift", [])
    return int(drifts[0]["at_cycle"]) if drifts else None


def _stats(values: Sequence[Any]) -> tuple[float, float] | None:
    numbers = [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]
    if not numbers:
        return None
    return float(np.mean(numbers)), float(np.std(numbers))


def write_summary(
    study: Study, out_dir: Path, records: Mapping[str, Mapping[str, Any]], failures: Mapping[str, Mapping[str, Any]]
) -> Path:
    """Write ``summary.html`` into ``out_dir``; returns its path."""
    path = out_dir / "summary.html"
    partial = out_dir / "summary.html.partial"
    partial.write_text(render_summary(study, records, failures), encoding="utf-8")
    partial.replace(path)
    return path


def render_summary(
    study: Study, records: Mapping[str, Mapping[str, Any]], failures: Mapping[str, Mapping[str, Any]]
) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarm_alloc.station.report import png_base64

    rows = config_rows(study, records, failures)
    failed = [t for t in study.tasks if t.key in failures and t.key not in records]
    esc = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>study {esc(study.name)}</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:1200px}table{border-collapse:collapse;"
        "margin:1em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}td:first-child,"
        "th:first-child{text-align:left}.bad{color:#b00}pre{white-space:pre-wrap;font-size:80%}</style>",
        "</head><body>",
        f"<h1>Study “{esc(study.name)}”</h1>",
        f"<p>{esc(study.description)}</p>" if study.description else "",
        f"<p>{len(study.missions)} mission(s) × {len(study.configurations)} configuration(s) × "
        f"{len(study.seeds)} seed(s) = {len(study.tasks)} replays; finished {len(records)}, "
        f"<span class='{'bad' if failed else ''}'>failed {len(failed)}</span>"
        f"{'' if study.duration_s is None else f'; each replay the first {study.duration_s:g} s of its mission'}."
        f" Seeds: {esc(_seed_text(study.seeds))}.</p>",
    ]
    codes = code_versions(records)
    if len(codes) > 1:
        listing = ", ".join(f"{code} ({count})" for code, count in codes.items())
        parts.append(f"<p class='bad'>The finished replays were computed by {len(codes)} versions of the code "
                     f"({esc(listing)}; see timing.csv): delete the folders of the stale ones to recompute them.</p>")
    for mission in study.missions:
        parts.append(f"<h2>Mission {esc(mission.name)}</h2>")
        many = len(study.configurations) > 6
        figure = _coincidence_overlay(plt, study, records, mission.name)
        if figure is not None:
            image = f"<img alt='coincidence against cycle' src='data:image/png;base64,{png_base64(figure)}'>"
            parts.append(f"<details><summary>all configurations in one plot</summary>{image}</details>" if many
                         else image)
            plt.close(figure)
        figure = _coincidence_facets(plt, study, records, mission.name)
        if figure is not None:
            image = f"<img alt='coincidence per seed' src='data:image/png;base64,{png_base64(figure)}'>"
            parts.append(f"<p>Coincidence (held-out) against decision cycle: each seed (blue), their mean (black)."
                         f"</p>{image}" if many else
                         f"<details><summary>every seed, per configuration</summary>{image}</details>")
            plt.close(figure)
        parts.append(_config_table([r for r in rows if r["mission"] == mission.name]))
        figure = _uploads_plot(plt, [r for r in rows if r["mission"] == mission.name])
        if figure is not None:
            parts.append(f"<img alt='upload retries' src='data:image/png;base64,{png_base64(figure)}'>")
            plt.close(figure)
    parts.append("<h2>Failures</h2>")
    if failed:
        parts.append("<table><tr><th>task</th><th>attempts</th><th>error</th></tr>")
        for task in failed:
            failure = failures[task.key]
            parts.append(f"<tr><td>{esc(task.task_id)}</td><td>{failure.get('attempts')}</td>"
                         f"<td class='bad' style='text-align:left'>{esc(str(failure.get('error')))}</td></tr>")
        parts.append("</table>")
        for task in failed:
            trace = failures[task.key].get("traceback")
            if trace:
                parts.append(f"<details><summary>{esc(task.task_id)}</summary><pre>{esc(str(trace))}</pre></details>")
    else:
        parts.append("<p>none</p>")
    parts.append("<p>Tables: <a href='cycles.csv'>cycles.csv</a> (one row per replay and cycle), "
                 "<a href='replays.csv'>replays.csv</a> (one row per replay), <a href='timing.csv'>timing.csv</a>"
                 " (wall clock). Each replay's own report: <code>replays/&lt;task&gt;/report.html</code>.</p>")
    parts.append("</body></html>")
    return "\n".join(p for p in parts if p)


def _seed_text(seeds: Sequence[int]) -> str:
    if len(seeds) > 2 and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _coincidence_overlay(plt: Any, study: Study, records: Mapping[str, Mapping[str, Any]], mission: str) -> Any:
    configs = [c.label for c in study.configurations]
    curves = {c: seed_curves(study, records, mission, c) for c in configs}
    if not any(curves.values()):
        return None
    figure, axes = plt.subplots(figsize=(10, 4.2))
    colors = plt.get_cmap("tab20" if len(configs) > 10 else "tab10")
    for k, config in enumerate(configs):
        if not curves[config]:
            continue
        mean, spread = mean_curve(curves[config])
        x = np.arange(1, mean.size + 1)
        color = colors(k % colors.N)
        axes.plot(x, mean, color=color, label=f"{config} ({len(curves[config])})", lw=1.6)
        axes.fill_between(x, mean - spread, mean + spread, color=color, alpha=0.12, lw=0)
    axes.axhline(0.95, color="grey", ls=":", lw=1)
    axes.xaxis.set_major_locator(matplotlib_ticker().MaxNLocator(integer=True))
    axes.set_xlabel("decision cycle (1 = the first)")
    axes.set_ylabel("coincidence (held-out)")
    axes.set_ylim(-0.02, 1.02)
    axes.set_title(f"{mission}: coincidence, mean over seeds ± sd")
    axes.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return figure


def matplotlib_ticker() -> Any:
    import matplotlib.ticker

    return matplotlib.ticker


def _coincidence_facets(plt: Any, study: Study, records: Mapping[str, Mapping[str, Any]], mission: str) -> Any:
    configs = [c.label for c in study.configurations]
    curves = {c: seed_curves(study, records, mission, c) for c in configs}
    if not any(curves.values()):
        return None
    cols = min(4, len(configs))
    rows = math.ceil(len(configs) / cols)
    figure, grid = plt.subplots(rows, cols, figsize=(3 * cols, 2.5 * rows), sharex=True, sharey=True, squeeze=False)
    for k, config in enumerate(configs):
        axes = grid[k // cols][k % cols]
        for curve in curves[config]:
            axes.plot(np.arange(1, len(curve) + 1), curve, color="tab:blue", alpha=0.35, lw=0.8)
        if curves[config]:
            mean, _ = mean_curve(curves[config])
            axes.plot(np.arange(1, mean.size + 1), mean, color="black", lw=1.4)
        words = config.split(" ")
        half = (len(words) + 1) // 2
        axes.set_title(" ".join(words[:half]) + ("\n" + " ".join(words[half:]) if words[half:] else ""), fontsize=7)
        axes.set_ylim(-0.02, 1.02)
        axes.axhline(0.95, color="grey", ls=":", lw=0.8)
        axes.xaxis.set_major_locator(matplotlib_ticker().MaxNLocator(integer=True))
    for k in range(len(configs), rows * cols):
        grid[k // cols][k % cols].axis("off")
    figure.tight_layout()
    return figure


def _uploads_plot(plt: Any, rows: list[dict[str, Any]]) -> Any:
    shown = [r for r in rows if r["upload_retries"] is not None]
    if not shown:
        return None
    figure, axes = plt.subplots(figsize=(10, 2.8))
    x = np.arange(len(shown))
    retries = [r["upload_retries"] for r in shown]
    failed = [r["failed_uploads"] or (0.0, 0.0) for r in shown]
    axes.bar(x - 0.2, [m for m, _ in retries], 0.4, yerr=[s for _, s in retries], label="upload retries / replay",
             color="tab:orange", capsize=2)
    axes.bar(x + 0.2, [m for m, _ in failed], 0.4, yerr=[s for _, s in failed], label="failed uploads / replay",
             color="tab:red", capsize=2)
    axes.set_xticks(x, [r["config"] for r in shown], rotation=30, ha="right", fontsize=7)
    axes.legend(fontsize=8)
    axes.set_title("uploads: mean over seeds ± sd")
    return figure


def _config_table(rows: list[dict[str, Any]]) -> str:
    def ms(value: tuple[float, float] | None, spec: str = ".3f") -> str:
        return "–" if value is None else f"{value[0]:{spec}} ± {value[1]:{spec}}"

    drift = any(r["drift_at"] is not None for r in rows)
    head = ("configuration", "finished / seeds", "failed", "cycles to 95 %",
            *(("cycles to recover after the drift",) if drift else ()), "final coincidence", "final regret",
            "cycles", "upload retries", "failed uploads", "lost ratings", "wall s")
    out = ["<table><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for r in rows:
        reached = "not reached" if r["cycles_to_95"] is None else str(r["cycles_to_95"])
        recovery = [] if not drift else [
            "–" if r["drift_at"] is None else
            f"not reached (drift at {r['drift_at']})" if r["cycles_to_recover"] is None else
            f"{r['cycles_to_recover']} (drift at {r['drift_at']})"
        ]
        cells = [
            html.escape(r["config"]), f"{r['finished']} / {r['seeds']}",
            f"<span class='bad'>{r['failed']}</span>" if r["failed"] else "0", reached, *recovery,
            ms(r["final_coincidence"]), ms(r["final_regret"]), ms(r["cycles"], ".1f"), ms(r["upload_retries"], ".1f"),
            ms(r["failed_uploads"], ".1f"), ms(r["ratings_lost"], ".1f"), ms(r["wall_s"], ".1f"),
        ]
        out.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


__all__ = ["config_rows", "mean_curve", "render_summary", "seed_curves", "write_summary"]
