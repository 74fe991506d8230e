// swarm-alloc operator console: live view over a websocket, ratings, plan overrides and pause over JSON POSTs.
// No external assets: the map is drawn in SVG from the mission's local east/north metres.
"use strict";

const TOKEN = document.querySelector('meta[name="console-token"]').content;
const COLORS = ["#58a6ff", "#f0883e", "#a371f7", "#3fb950", "#db61a2", "#e3b341", "#39c5cf", "#ff7b72"];
const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);

let layout = null;        // the mission's static layout (/api/layout)
let state = null;         // the latest live snapshot
let editing = false;      // the review's plan table is being edited
let bounds = null;        // the map's bounds in metres (grow-only, so the map does not jump)
let shownReview = null;   // the cycle whose review is on screen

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

function drawPlan() {
  const plan = state.plan;
  if (!plan) {
    $("plan-head").textContent = state.review
      ? `cycle ${state.review.cycle} is over and waits for your rating above; the next plan is made once you answer`
      : "no plan yet (taking in telemetry)";
    $("plan-table").replaceChildren(); $("plan-effect").textContent = "";
    return;
  }
  const view = { ...plan, class_names: layout.classes.map((c) => c.name), sysids: layout.drones.map((d) => d.sysid) };
  $("plan-head").textContent = `cycle ${plan.cycle} · since t = ${fmt(plan.t_start, 0)} s · trigger ${plan.trigger}`
    + ` · ${plan.mode} mode · a = [${plan.supply}] · b = [${plan.demand}]`;
  $("plan-table").replaceChildren(planTable(view));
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
    shownReview = null; editing = false;
    return;
  }
  panel.classList.remove("hidden");
  if (shownReview !== review.cycle) { editing = false; force = true; $("review-error").textContent = ""; }
  if (editing && !force) return; // keep the operator's edits
  shownReview = review.cycle;
  $("review-cycle").textContent = review.cycle;
  $("review-head").textContent = `t = ${fmt(review.t, 0)} s · trigger ${review.trigger} · ${review.mode} mode · `
    + `a = [${review.supply}] · b = [${review.demand}]`;
  $("review-table").replaceChildren(planTable(review, { editable: editing }));
  const planned = review.flows.flat().reduce((a, b) => a + b, 0), done = review.done.flat().reduce((a, b) => a + b, 0);
  $("review-effect").textContent = `predicted effect L(X) = ${fmt(review.effect, 2)} under the current estimate · `
    + `observed ${fmt(review.observed_effect, 2)} (${done} of ${planned} units done)`;
  $("review-notes").textContent = review.notes.join(" · ");
  $("rate-buttons").classList.toggle("hidden", editing);
  $("edit-buttons").classList.toggle("hidden", !editing);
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
  list.replaceChildren(...state.ratings.slice().reverse().map((r) => el("li", { class: r.answer, "data-cycle": r.cycle },
    `cycle ${r.cycle}: ${r.answer} · t = ${fmt(r.t, 0)} s · effect ${fmt(r.effect, 2)} · `
    + (r.earlier_session ? `${r.units_planned} planned (session ${r.earlier_session})` : `${r.units_done}/${r.units_planned} done`))));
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
    paused: "fleet paused", resumed: "fleet resumed", override: `plan of cycle ${d.cycle} overridden (demonstration)`,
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
  document.title = (state.review ? `● rate cycle ${state.review.cycle} · ` : "") + `swarm-alloc · ${layout.name}`;
  $("t").textContent = fmt(state.t, 0);
  $("cycle").textContent = state.cycle;
  const pause = $("pause");
  pause.textContent = state.paused ? "Resume fleet" : "Pause fleet";
  pause.classList.toggle("paused", state.paused);
  drawMap(); drawReview(); drawPlan(); drawFleet(); drawDemand(); drawEstimator(); drawRatings(); drawEvents();
}

// ---------------------------------------------------------------------------------------------------- actions

async function rate(answer) {
  if (!state || !state.review || editing) return;
  try {
    await post("/api/rate", { cycle: state.review.cycle, answer });
    $("review-error").textContent = "";
    $("review").classList.add("hidden");
  } catch (error) { $("review-error").textContent = error.message; }
}

function startEdit() {
  if (!state || !state.review) return;
  editing = true;
  drawReview(true);
  const first = $("review-table").querySelector("input:not([disabled])");
  if (first) first.focus();
}

function cancelEdit() { editing = false; $("review-error").textContent = ""; drawReview(true); }

async function submitOverride() {
  if (!state || !state.review) return;
  const review = state.review;
  const flows = review.flows.map((row) => row.map(() => 0));
  for (const input of $("review-table").querySelectorAll("input")) {
    flows[Number(input.dataset.row)][Number(input.dataset.col)] = Number(input.value);
  }
  try {
    await post("/api/override", { cycle: review.cycle, flows });
    editing = false; $("review-error").textContent = ""; $("review").classList.add("hidden");
  } catch (error) { $("review-error").textContent = error.message; }
}

async function togglePause() {
  try { await post(state && state.paused ? "/api/resume" : "/api/pause"); } catch (error) { alert(error.message); }
}

$("rate-good").addEventListener("click", () => rate("good"));
$("rate-bad").addEventListener("click", () => rate("bad"));
$("rate-skip").addEventListener("click", () => rate("skip"));
$("edit").addEventListener("click", startEdit);
$("override").addEventListener("click", submitOverride);
$("cancel-edit").addEventListener("click", cancelEdit);
$("pause").addEventListener("click", togglePause);
document.addEventListener("keydown", (event) => {
  if (event.ctrlKey || event.metaKey || event.altKey) return;
  if (editing) {
    if (event.key === "Enter") { event.preventDefault(); submitOverride(); }
    if (event.key === "Escape") { event.preventDefault(); cancelEdit(); }
    return;
  }
  const key = event.key.toLowerCase();
  if (key === "g") rate("good");
  else if (key === "b") rate("bad");
  else if (key === "s") rate("skip");
  else if (key === "e") { event.preventDefault(); startEdit(); }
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
