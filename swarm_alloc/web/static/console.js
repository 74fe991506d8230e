// swarm-alloc operator console: live view over a websocket; ratings of flown plans, answers to questions about
// plans not flown, the operator's own plans (flown for the running cycle) and pause over JSON POSTs.
// No external assets: the map is drawn in SVG from the mission's local east/north metres.
"use strict";

const TOKEN = document.querySelector('meta[name="console-token"]').content;
const COLORS = ["#58a6ff", "#f0883e", "#a371f7", "#3fb950", "#db61a2", "#e3b341", "#39c5cf", "#ff7b72"];
const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);

let layout = null;        // the mission's static layout (/api/layout)
let state = null;         // the latest live snapshot
let editing = null;       // which plan table is being edited: "review" (an ended cycle's), "plan" (the flying one)
let editingCycle = null;  // the flying plan's cycle being edited
let sending = false;      // an edited plan is on its way to the station (its answer says what became of it)
let bounds = null;        // the map's bounds in metres (grow-only, so the map does not jump)
let shownReview = null;   // the cycle whose review is on screen
let shownQuestion = null; // the number of the question on screen

// drop the token from the address bar: the cookie keeps reloads working
if (location.search.includes("token=")) history.replaceState(null, "", location.pathname);

async function post(path, body) {
  const response = await fetch(path, {
    method: "POST",
    headers: { "Content-Type": "application/json", "X-Console-Token": TOKEN },
    body: JSON.stringify(body || {}),
    credentials: "same-origin",
  });
  let data = {};
  try { data = await response.json(); } catch (e) { data = { error: response.statusText }; }
  if (!response.ok) throw new Error(data.error || response.statusText);
  return data;
}

function el(tag, attrs, text) {
  const node = tag.startsWith("svg:") ? document.createElementNS(SVG, tag.slice(4)) : document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) if (v !== null && v !== undefined) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

const fmt = (v, d = 1) => (v === null || v === undefined ? "–" : Number(v).toFixed(d));
const droneName = (sysid) => {
  const d = layout && layout.drones.find((x) => x.sysid === sysid);
  return d ? `${d.sysid} ${d.name}` : `${sysid}`;
};

// ---------------------------------------------------------------------------------------------------- the map

function growBounds(points) {
  for (const [e, n] of points) {
    if (e === null || n === null || !isFinite(e) || !isFinite(n)) continue;
    if (!bounds) bounds = { e0: e, e1: e, n0: n, n1: n };
    bounds.e0 = Math.min(bounds.e0, e); bounds.e1 = Math.max(bounds.e1, e);
    bounds.n0 = Math.min(bounds.n0, n); bounds.n1 = Math.max(bounds.n1, n);
  }
}

function staticPoints() {
  const pts = [];
  for (const c of layout.classes) {
    pts.push([c.center[0] - c.radius_m, c.center[1] - c.radius_m], [c.center[0] + c.radius_m, c.center[1] + c.radius_m]);
  }
  for (const d of layout.drones) pts.push(d.home);
  return pts;
}

function drawMap() {
  const svg = $("map");
  growBounds(staticPoints());
  for (const d of state.drones) growBounds([[d.east, d.north], ...d.route]);
  for (const u of state.units) growBounds([[u.east, u.north]]);
  const pad = Math.max(20, 0.08 * Math.max(bounds.e1 - bounds.e0, bounds.n1 - bounds.n0));
  const w = bounds.e1 - bounds.e0 + 2 * pad, h = bounds.n1 - bounds.n0 + 2 * pad;
  svg.setAttribute("viewBox", `${bounds.e0 - pad} ${-bounds.n1 - pad} ${w} ${h}`);
  svg.setAttribute("preserveAspectRatio", "xMidYMid meet");
  const k = Math.max(w, h) / 800; // metres per "pixel" of symbols
  svg.replaceChildren();

  const smoothed = state.demand.smoothed;
  layout.classes.forEach((c, i) => {
    const color = COLORS[i % COLORS.length];
    svg.append(el("svg:circle", { class: "area", cx: c.center[0], cy: -c.center[1], r: c.radius_m, stroke: color }));
    const label = el("svg:text", { x: c.center[0], y: -c.center[1] - c.radius_m - 4 * k, "text-anchor": "middle",
                                   "font-size": 12 * k, fill: color, class: "site", "data-class": i },
                     `${c.name}: demand ${fmt(smoothed[i])}`);
    svg.append(label);
  });
  for (const u of state.units) {
    const color = COLORS[u.class % COLORS.length];
    svg.append(el("svg:circle", { class: "unit" + (u.done_by !== null ? " done" : ""), cx: u.east, cy: -u.north,
                                  r: 3 * k, fill: color, "data-uid": u.uid }));
  }
  for (const d of layout.drones) {
    svg.append(el("svg:rect", { class: "home", x: d.home[0] - 4 * k, y: -d.home[1] - 4 * k, width: 8 * k,
                                height: 8 * k }));
  }
  state.drones.forEach((d, j) => {
    const color = COLORS[(j + 3) % COLORS.length];
    if (d.trail.length > 1) {
      svg.append(el("svg:polyline", { class: "trail", stroke: color, "stroke-width": 1.2 * k,
                                      points: d.trail.map(([e, n]) => `${e},${-n}`).join(" ") }));
    }
    if (d.route.length > 1) {
      svg.append(el("svg:polyline", { class: "route", stroke: color, "stroke-width": 1.5 * k, "data-sysid": d.sysid,
                                      "stroke-dasharray": `${6 * k} ${4 * k}`,
                                      points: d.route.map(([e, n]) => `${e},${-n}`).join(" ") }));
    }
  });
  state.drones.forEach((d, j) => {
    if (d.east === null) return;
    const color = COLORS[(j + 3) % COLORS.length];
    const cls = ["drone", d.link === "lost" ? "lost" : "", d.low_battery ? "low" : ""].join(" ").trim();
    const g = el("svg:g", { class: cls, "data-sysid": d.sysid, "data-link": d.link,
                            transform: `translate(${d.east},${-d.north})` });
    const s = 9 * k;
    g.append(el("svg:polygon", { points: `0,${-s} ${0.6 * s},${0.7 * s} 0,${0.35 * s} ${-0.6 * s},${0.7 * s}`,
                                 fill: color, transform: `rotate(${d.heading || 0})` }));
    const battery = d.battery === null ? "–" : `${Math.round(d.battery)}%`;
    g.append(el("svg:text", { x: 1.2 * s, y: -0.3 * s, "font-size": 11 * k }, `${d.sysid} ${d.name}`));
    g.append(el("svg:text", { x: 1.2 * s, y: 0.9 * s, "font-size": 10 * k },
                `${battery} · ${d.link === "ok" ? (d.mode || "") : d.link}`));
    svg.append(g);
  });
  // a scale bar: the round length nearest a fifth of the width
  const target = w / 5, pow = Math.pow(10, Math.floor(Math.log10(target)));
  const len = [1, 2, 5, 10].map((m) => m * pow).reduce((a, b) => (Math.abs(b - target) < Math.abs(a - target) ? b : a));
  const x0 = bounds.e0 - pad + 0.04 * w, y0 = -bounds.n0 + pad - 0.04 * h;
  svg.append(el("svg:line", { class: "scale", x1: x0, y1: y0, x2: x0 + len, y2: y0, "stroke-width": 2 * k }));
  svg.append(el("svg:text", { x: x0, y: y0 - 5 * k, "font-size": 11 * k }, `${len} m`));
  svg.append(el("svg:text", { x: x0 + w * 0.9, y: -bounds.n1 - pad + 0.06 * h, "font-size": 14 * k,
                              "text-anchor": "middle" }, "N ↑"));
}

function drawLegend() {
  const legend = $("legend");
  legend.replaceChildren(...layout.classes.map((c, i) => el("span", { class: "legend-class" }, `● ${c.name}`)));
  [...legend.children].forEach((s, i) => { s.style.color = COLORS[i % COLORS.length]; });
  legend.append(el("span", {}, "▲ drone (heading)  □ home  – – route  ○ done"));
}

// ---------------------------------------------------------------------------------------------------- tables

function planTable(plan, { editable = false } = {}) {
  const table = el("table", { class: "plan-table" });
  const head = el("tr");
  head.append(el("th", {}, "class \\ drone"));
  plan.sysids.forEach((s) => head.append(el("th", { class: plan.lost.includes(s) ? "lost" : "" }, droneName(s))));
  head.append(el("th", {}, "a (open)"), el("th", {}, "unserved"));
  table.append(head);
  plan.class_names.forEach((name, i) => {
    const row = el("tr");
    row.append(el("td", {}, name));
    plan.sysids.forEach((s, j) => {
      const x = plan.flows[i][j], done = plan.done[i][j];
      const capable = layout.drones[j].capabilities.includes(i);
      const td = el("td", { class: (x || done ? "" : "zero") + (capable ? "" : " incapable") });
      if (editable) {
        const input = el("input", { type: "number", min: 0, step: 1, value: x, "data-row": i, "data-col": j,
                                    "aria-label": `${name} for drone ${s}` });
        if (!capable) input.disabled = true;
        td.append(input);
      } else {
        td.textContent = x || done ? `${x}${done ? ` (${done}✓)` : ""}` : "·";
      }
      row.append(td);
    });
    row.append(el("td", {}, `${plan.supply[i]}`), el("td", {}, `${plan.unserved[i]}`));
    table.append(row);
  });
  const last = el("tr", { class: "capacity" });
  last.append(el("td", {}, "b (can take)"));
  plan.demand.forEach((b) => last.append(el("td", {}, `${b}`)));
  last.append(el("td"), el("td"));
  table.append(last);
  return table;
}

function story(c) {
  // how a cycle's flown plan came about: an experiment, the operator's own plan
  const parts = [];
  if (c.experiment) parts.push(`experiment (expected regret ${c.expected_regret === null ? "–" : fmt(100 * c.expected_regret, 1) + "%"})`);
  if (c.corrected) parts.push("your plan (corrected)");
  return parts;
}

function drawPlan() {
  const plan = state.plan;
  $("plan-buttons").classList.toggle("hidden", !plan || editing === "plan");
  $("plan-edit-buttons").classList.toggle("hidden", editing !== "plan");
  if (editing === "plan" && !sending && (!plan || plan.cycle !== editingCycle)) {
    editing = null; // the cycle ended under the edit: nothing was sent
    $("plan-error").textContent = `cycle ${editingCycle} ended before your plan was sent; it was not flown`;
    drawPlan();
    return;
  }
  if (!plan) {
    $("plan-head").textContent = state.review
      ? `cycle ${state.review.cycle} is over and waits for your rating above; the next plan is made once you answer`
      : "no plan yet (taking in telemetry)";
    $("plan-table").replaceChildren(); $("plan-effect").textContent = ""; $("plan-story").textContent = "";
    return;
  }
  const view = { ...plan, class_names: layout.classes.map((c) => c.name), sysids: layout.drones.map((d) => d.sysid) };
  $("plan-head").textContent = `cycle ${plan.cycle} · since t = ${fmt(plan.t_start, 0)} s · trigger ${plan.trigger}`
    + ` · ${plan.mode} mode · a = [${plan.supply}] · b = [${plan.demand}]`;
  $("plan-story").textContent = story(plan).join(" · ");
  $("plan").dataset.cycle = plan.cycle;
  $("plan").dataset.corrected = plan.corrected ? "1" : "0";
  if (editing !== "plan") $("plan-table").replaceChildren(planTable(view));
  const failed = plan.uploads.filter((u) => !u.ok).map((u) => u.sysid);
  $("plan-effect").textContent = `predicted effect L(X) = ${fmt(plan.predicted_effect, 2)} · observed so far `
    + `${fmt(plan.observed_effect, 2)} (${plan.units_done}/${plan.units_planned} units done)`
    + (failed.length ? ` · uploads failed: ${failed.join(", ")}` : "");
}

function drawReview(force = false) {
  const review = state.review;
  const panel = $("review");
  if (!review) {
    panel.classList.add("hidden");
    shownReview = null; if (editing === "review") editing = null;
    return;
  }
  panel.classList.remove("hidden");
  if (shownReview !== review.cycle) {
    if (editing === "review") editing = null;
    force = true; $("review-error").textContent = "";
  }
  if (editing === "review" && !force) return; // keep the operator's edits
  shownReview = review.cycle;
  $("review-cycle").textContent = review.cycle;
  $("review-head").textContent = `t = ${fmt(review.t, 0)} s · trigger ${review.trigger} · ${review.mode} mode · `
    + `a = [${review.supply}] · b = [${review.demand}]`;
  $("review-table").replaceChildren(planTable(review, { editable: editing === "review" }));
  const planned = review.flows.flat().reduce((a, b) => a + b, 0), done = review.done.flat().reduce((a, b) => a + b, 0);
  $("review-effect").textContent = `predicted effect L(X) = ${fmt(review.effect, 2)} under the current estimate · `
    + `observed ${fmt(review.observed_effect, 2)} (${done} of ${planned} units done)`;
  $("review-notes").textContent = review.notes.join(" · ");
  $("rate-buttons").classList.toggle("hidden", editing === "review");
  $("edit-buttons").classList.toggle("hidden", editing !== "review");
}

// ------------------------------------------------------------------------------- questions about plans not flown

function sized(text, size) {
  // the stylesheet's font size is in px, i.e. in the map's metres: a small map's labels need their own
  text.style.fontSize = `${size}px`;
  return text;
}

function planMap(q, flows) {
  // a small map of one plan: the class areas, each drone where it is now, a line per (class, drone) it would fly
  const svg = el("svg:svg", { class: "question-map", role: "img", "aria-label": "map of the plan (not flown)" });
  growBounds(staticPoints());
  const pad = Math.max(20, 0.08 * Math.max(bounds.e1 - bounds.e0, bounds.n1 - bounds.n0));
  const w = bounds.e1 - bounds.e0 + 2 * pad, h = bounds.n1 - bounds.n0 + 2 * pad;
  svg.setAttribute("viewBox", `${bounds.e0 - pad} ${-bounds.n1 - pad} ${w} ${h}`);
  svg.setAttribute("preserveAspectRatio", "xMidYMid meet");
  const k = Math.max(w, h) / 260;
  const at = (j) => {
    const sysid = q.sysids[j];
    const live = state.drones.find((d) => d.sysid === sysid);
    if (live && live.east !== null) return [live.east, live.north];
    const d = layout.drones.find((x) => x.sysid === sysid);
    return d ? d.home : [0, 0];
  };
  layout.classes.forEach((c, i) => {
    svg.append(el("svg:circle", { class: "area", cx: c.center[0], cy: -c.center[1], r: c.radius_m,
                                  stroke: COLORS[i % COLORS.length] }));
  });
  const total = Math.max(1, ...flows.flat());
  flows.forEach((row, i) => row.forEach((x, j) => {
    if (!x) return;
    const [e, n] = at(j), c = layout.classes[i].center;
    svg.append(el("svg:line", { class: "flow", x1: e, y1: -n, x2: c[0], y2: -c[1], stroke: COLORS[i % COLORS.length],
                                "stroke-width": (1 + 4 * x / total) * k, "data-row": i, "data-col": j }));
    svg.append(sized(el("svg:text", { x: (e + c[0]) / 2, y: -(n + c[1]) / 2, class: "flow-units" }, `${x}`), 11 * k));
  }));
  q.sysids.forEach((sysid, j) => {
    const [e, n] = at(j);
    svg.append(el("svg:circle", { cx: e, cy: -n, r: 3.5 * k, fill: COLORS[(j + 3) % COLORS.length] }));
    svg.append(sized(el("svg:text", { x: e + 5 * k, y: -n - 3 * k }, `${sysid}`), 9 * k));
  });
  return svg;
}

function questionTable(q, flows, other) {
  // other: the plan it is compared with (its differing cells are marked), or null
  const table = el("table", { class: "plan-table" });
  const head = el("tr");
  head.append(el("th", {}, "class \\ drone"), ...q.sysids.map((s) => el("th", {}, `${s}`)), el("th", {}, "a"));
  table.append(head);
  q.class_names.forEach((name, i) => {
    const row = el("tr");
    row.append(el("td", {}, name));
    flows[i].forEach((x, j) => {
      const differs = other && other[i][j] !== x;
      row.append(el("td", { class: (x ? "" : "zero") + (differs ? " differs" : "") }, x ? `${x}` : "·"));
    });
    row.append(el("td", {}, `${q.supply[i]}`));
    table.append(row);
  });
  const last = el("tr", { class: "capacity" });
  last.append(el("td", {}, "b"), ...q.demand.map((b) => el("td", {}, `${b}`)), el("td"));
  table.append(last);
  return table;
}

function drawQuestion() {
  const q = state.question;
  const panel = $("question");
  if (!q) { panel.classList.add("hidden"); shownQuestion = null; return; }
  panel.classList.remove("hidden");
  if (shownQuestion !== q.id) { $("question-error").textContent = ""; shownQuestion = q.id; }
  const comparison = q.kind === "comparison";
  panel.dataset.kind = q.kind; panel.dataset.question = q.id;
  $("question-title").textContent = comparison ? "which of these two plans is better here?"
    : "would this plan be good here?";
  $("question-head").textContent = `question ${q.id}, asked in cycle ${q.cycle} at t = ${fmt(q.t, 0)} s · `
    + `a = [${q.supply}] · b = [${q.demand}] · nothing of this flies: your answer teaches the estimator only`;
  $("question-plans").replaceChildren(...q.plans.map((flows, k) => {
    const box = el("div", { class: "question-plan", "data-plan": k + 1 });
    box.append(el("h3", {}, comparison ? `plan ${k + 1} (key ${k + 1})` : "the plan (not flown)"),
               planMap(q, flows), questionTable(q, flows, comparison ? q.plans[1 - k] : null),
               el("p", { class: "dim" }, `${flows.flat().reduce((a, b) => a + b, 0)} units · effect L(X) = `
                 + `${q.effects ? fmt(q.effects[k], 2) : "–"} under the current estimate`));
    return box;
  }));
  $("question-notes").textContent = q.expected_regret === null ? ""
    : `not flown: its expected regret under the current estimate is ${fmt(100 * q.expected_regret, 1)}%`;
  $("question-rate-buttons").classList.toggle("hidden", comparison);
  $("question-compare-buttons").classList.toggle("hidden", !comparison);
}

function drawFleet() {
  const body = $("drones").querySelector("tbody");
  body.replaceChildren(...state.drones.map((d) => {
    const row = el("tr", { "data-sysid": d.sysid, class: d.link === "lost" ? "lost" : (d.low_battery ? "low" : "") });
    const link = d.link === "ok" ? `ok (${fmt(d.heartbeat_age_s)} s)` : d.link;
    row.append(el("td", {}, `${d.sysid} ${d.name}`), el("td", {}, link),
               el("td", {}, d.battery === null ? "–" : `${Math.round(d.battery)}%`), el("td", {}, d.mode || "–"),
               el("td", {}, d.heading === null ? "–" : `${Math.round(d.heading)}°`), el("td", {}, fmt(d.alt)));
    return row;
  }));
}

function drawDemand() {
  const body = $("demand-table").querySelector("tbody");
  const open = layout.classes.map((_, i) => state.units.filter((u) => u.class === i && u.done_by === null).length);
  body.replaceChildren(...layout.classes.map((c, i) => {
    const row = el("tr");
    row.append(el("td", {}, c.name), el("td", {}, fmt(state.demand.smoothed[i])), el("td", {}, fmt(state.demand.raw[i])),
               el("td", {}, `${open[i]}`));
    return row;
  }));
}

function drawEstimator() {
  const e = state.estimator;
  const lines = [];
  lines.push(`estimator ${e.name}`);
  if (e.observations !== undefined) lines.push(`${e.observations} ratings learned from`);
  if (e.effective_sample_size !== undefined) {
    const share = e.particles ? ` of ${e.particles} particles (${Math.round(100 * e.effective_sample_size / e.particles)}%)` : "";
    lines.push(`effective sample size ${fmt(e.effective_sample_size, 0)}${share}`);
  }
  if (e.type_one !== undefined) lines.push(`operator's error rates: type I ${fmt(100 * e.type_one)}%, type II ${fmt(100 * e.type_two)}%`);
  if (e.tolerance !== undefined) lines.push(`indifference tolerance ${fmt(100 * e.tolerance)}%`);
  if (e.changes_detected !== undefined) lines.push(`preference changes detected: ${e.changes_detected}`);
  if (e.moves && e.moves.length) {
    const last = e.moves[e.moves.length - 1];
    lines.push(`last rating moved the estimate by ${fmt(last.moved_deg, 2)}°`);
  }
  const nodes = lines.map((l) => el("div", {}, l));
  if (e.matrix) { // the current estimate Ĉ (its direction is what the ratings teach)
    const table = el("table", { class: "estimate" });
    const head = el("tr");
    head.append(el("th", {}, "Ĉ"), ...layout.drones.map((d) => el("th", {}, `${d.sysid}`)));
    table.append(head);
    e.matrix.forEach((row, i) => {
      const tr = el("tr");
      tr.append(el("td", {}, layout.classes[i].name), ...row.map((v) => el("td", {}, fmt(v, 2))));
      table.append(tr);
    });
    nodes.push(table);
  }
  $("estimator-body").replaceChildren(...nodes);
}

function drawRatings() {
  const rated = state.ratings.filter((r) => r.answer === "good" || r.answer === "bad");
  const list = $("rating-list");
  list.replaceChildren(...state.ratings.slice().reverse().map((r) => {
    const li = el("li", { class: [r.answer, r.experiment ? "experiment" : "", r.corrected ? "corrected" : ""].join(" ").trim(),
                          "data-cycle": r.cycle },
      `cycle ${r.cycle}: ${r.corrected && r.answer === "skip" ? "corrected" : r.answer} · t = ${fmt(r.t, 0)} s · `
      + `effect ${fmt(r.effect, 2)} · `
      + (r.earlier_session ? `${r.units_planned} planned (session ${r.earlier_session})` : `${r.units_done}/${r.units_planned} done`));
    const parts = story(r);
    if (parts.length) li.append(el("span", { class: "story" }, ` · ${parts.join(" · ")}`));
    for (const q of r.questions || []) {
      li.append(el("span", { class: "question", "data-kind": q.kind, "data-answer": q.answer === null ? "" : q.answer },
                   ` · question (not flown, ${q.kind}): ${q.answer === null ? "asked" : q.answer}`));
    }
    return li;
  }));
  // agreement: the share of good among the last (up to) 10 good/bad ratings, after each rating
  const svg = $("agreement");
  svg.replaceChildren(el("svg:line", { class: "axis", x1: 0, y1: 40, x2: 300, y2: 40 }));
  svg.append(el("svg:text", { x: 298, y: 10, "text-anchor": "end" }, "100%"),
             el("svg:text", { x: 298, y: 78, "text-anchor": "end" }, "0%"));
  if (!rated.length) { $("agreement-caption").textContent = "no ratings yet"; return; }
  const points = rated.map((_, k) => {
    const window = rated.slice(Math.max(0, k - 9), k + 1);
    return window.filter((r) => r.answer === "good").length / window.length;
  });
  const step = points.length > 1 ? 280 / (points.length - 1) : 0;
  svg.append(el("svg:polyline", { class: "line",
    points: points.map((p, k) => `${10 + k * step * 0.9},${74 - 68 * p}`).join(" ") }));
  const good = rated.filter((r) => r.answer === "good").length;
  $("agreement-caption").textContent = `agreement (share rated good, last 10): ${Math.round(100 * points[points.length - 1])}%`
    + ` · ${good} good / ${rated.length - good} bad in all`;
}

function describe(e) {
  const who = e.sysid === null || e.sysid === undefined ? "" : ` drone ${droneName(e.sysid)}`;
  const d = e.detail || {};
  const text = {
    vehicle_lost: "lost", vehicle_found: "back", battery_low: `battery low (${fmt(d.pct, 0)}%)`,
    upload_failed: `upload failed: ${d.error}`, upload_retried: `upload retried (${d.attempts} attempts, ${d.resent} packets re-sent)`,
    signing_rejects: `${d.new} packets with a bad signature rejected (${d.total} in all)`,
    malformed_packets: `${d.new} malformed packets dropped (${d.total} in all)`,
    paused: "fleet paused", resumed: "fleet resumed",
    correction: d.flown === false ? `your plan for cycle ${d.cycle} learned as a correction (the cycle had ended: not flown)`
      : `your plan for cycle ${d.cycle} learned as a correction and flown`,
    demonstration: `your plan for cycle ${d.cycle} stored, not learned (${d.why}); the shown plan rated bad`,
    question: `question (not flown, ${d.kind}) of cycle ${d.cycle}: ${d.answer}`,
    question_timed_out: `question ${d.question} of cycle ${d.cycle} timed out`,
    rating_timed_out: `rating of cycle ${d.cycle} timed out`, rtl_failed: `return to launch failed: ${d.error}`,
  }[e.kind] || `${e.kind} ${JSON.stringify(d)}`;
  return `t = ${fmt(e.t, 0)} s ·${who} ${text}`;
}

function drawEvents() {
  $("event-list").replaceChildren(...state.events.slice().reverse().map((e) =>
    el("li", { class: `event-${e.kind}`, "data-kind": e.kind }, describe(e))));
}

function render() {
  if (!layout || !state) return;
  const asking = state.review ? `● rate cycle ${state.review.cycle} · ` : state.question ? "● question · " : "";
  document.title = asking + `swarm-alloc · ${layout.name}`;
  $("t").textContent = fmt(state.t, 0);
  $("cycle").textContent = state.cycle;
  const pause = $("pause");
  pause.textContent = state.paused ? "Resume fleet" : "Pause fleet";
  pause.classList.toggle("paused", state.paused);
  drawMap(); drawReview(); drawQuestion(); drawPlan(); drawFleet(); drawDemand(); drawEstimator(); drawRatings(); drawEvents();
}

// ---------------------------------------------------------------------------------------------------- actions

async function rate(answer) {
  if (!state || !state.review || editing === "review") return; // (editing the flying plan: its buttons still work)
  try {
    await post("/api/rate", { cycle: state.review.cycle, answer });
    $("review-error").textContent = "";
    $("review").classList.add("hidden");
  } catch (error) { $("review-error").textContent = error.message; }
}

async function answerQuestion(answer) {
  const q = state && state.question;
  if (!q) return;
  if (!q.answers.includes(answer)) return; // e.g. "1" for a rating question
  try {
    await post("/api/answer", { question: q.id, answer });
    $("question-error").textContent = "";
    $("question").classList.add("hidden");
  } catch (error) { $("question-error").textContent = error.message; }
}

function tableOf(which) { return $(which === "review" ? "review-table" : "plan-table"); }

function startEdit(which) {
  if (!state) return;
  if (which === "review" && !state.review) return;
  if (which === "plan") {
    if (!state.plan) return;
    editingCycle = state.plan.cycle;
    editing = "plan";
    $("plan-error").textContent = "";
    const view = { ...state.plan, class_names: layout.classes.map((c) => c.name), sysids: layout.drones.map((d) => d.sysid) };
    $("plan-table").replaceChildren(planTable(view, { editable: true }));
    drawPlan();
  } else {
    editing = "review";
    drawReview(true);
  }
  const first = tableOf(which).querySelector("input:not([disabled])");
  if (first) first.focus();
}

function cancelEdit() {
  const which = editing;
  editing = null;
  $("review-error").textContent = ""; $("plan-error").textContent = "";
  if (which === "review") drawReview(true); else drawPlan();
}

function editedFlows(which, shape) {
  const flows = shape.map((row) => row.map(() => 0));
  for (const input of tableOf(which).querySelectorAll("input")) {
    flows[Number(input.dataset.row)][Number(input.dataset.col)] = Number(input.value);
  }
  return flows;
}

async function submitOverride() {
  if (!state || !editing || sending) return;
  const which = editing;
  const cycle = which === "review" ? state.review && state.review.cycle : editingCycle;
  const shape = which === "review" ? state.review && state.review.flows : state.plan && state.plan.flows;
  if (cycle === null || cycle === undefined || !shape) return;
  const error = $(which === "review" ? "review-error" : "plan-error");
  const flows = editedFlows(which, shape);
  sending = true;
  try {
    const result = await post("/api/override", { cycle, flows });
    editing = null; error.textContent = "";
    if (which === "review") $("review").classList.add("hidden");
    else {
      error.textContent = result.flown ? `your plan for cycle ${cycle} flies (uploaded again)` : "unchanged: nothing to fly";
      drawPlan();
    }
  } catch (e) { error.textContent = e.message; } finally { sending = false; }
}

async function togglePause() {
  try { await post(state && state.paused ? "/api/resume" : "/api/pause"); } catch (error) { alert(error.message); }
}

$("rate-good").addEventListener("click", () => rate("good"));
$("rate-bad").addEventListener("click", () => rate("bad"));
$("rate-skip").addEventListener("click", () => rate("skip"));
$("edit").addEventListener("click", () => startEdit("review"));
$("override").addEventListener("click", submitOverride);
$("cancel-edit").addEventListener("click", cancelEdit);
$("question-good").addEventListener("click", () => answerQuestion("good"));
$("question-bad").addEventListener("click", () => answerQuestion("bad"));
$("question-skip").addEventListener("click", () => answerQuestion("skip"));
$("question-first").addEventListener("click", () => answerQuestion("first"));
$("question-second").addEventListener("click", () => answerQuestion("second"));
$("question-compare-skip").addEventListener("click", () => answerQuestion("skip"));
$("edit-plan").addEventListener("click", () => startEdit("plan"));
$("fly-plan").addEventListener("click", submitOverride);
$("cancel-plan-edit").addEventListener("click", cancelEdit);
$("pause").addEventListener("click", togglePause);
document.addEventListener("keydown", (event) => {
  if (event.ctrlKey || event.metaKey || event.altKey) return;
  if (editing) { // the keys type into the table: digits must not answer a comparison
    if (event.key === "Enter") { event.preventDefault(); submitOverride(); }
    if (event.key === "Escape") { event.preventDefault(); cancelEdit(); }
    return;
  }
  const key = event.key.toLowerCase();
  const review = state && state.review, question = state && state.question;
  // G / B / S answer the flown plan's rating first; a question about plans not flown once no rating is asked
  const target = review ? rate : question ? answerQuestion : null;
  if (key === "g" && target) target("good");
  else if (key === "b" && target) target("bad");
  else if (key === "s" && target) target("skip");
  else if (key === "1" && question) answerQuestion("first");
  else if (key === "2" && question) answerQuestion("second");
  else if (key === "e") { event.preventDefault(); startEdit(review ? "review" : "plan"); }
  else if (key === "p") togglePause();
});

// ---------------------------------------------------------------------------------------------------- live feed

function connect() {
  const ws = new WebSocket(`ws://${location.host}/ws?token=${encodeURIComponent(TOKEN)}`);
  ws.onopen = () => { $("connection").textContent = "live"; $("connection").className = "ok"; };
  ws.onmessage = (message) => {
    const data = JSON.parse(message.data);
    if (data.type === "state") { state = data; render(); document.body.dataset.ready = "1"; }
  };
  ws.onclose = () => {
    $("connection").textContent = "disconnected – retrying"; $("connection").className = "bad";
    setTimeout(connect, 1000);
  };
}

fetch("/api/layout", { headers: { "X-Console-Token": TOKEN }, credentials: "same-origin" })
  .then((r) => r.json())
  .then((data) => {
    layout = data;
    $("mission-name").textContent = `· ${data.name}`;
    document.title = `swarm-alloc · ${data.name}`;
    drawLegend();
    connect();
  });
