// lgpc dashboard: listens to /api/events (server-sent events) and draws the panels with Plotly.
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token");
const PLOT_CONFIG = { responsive: true, displaylogo: false, displayModeBar: false };
const MARGIN = { l: 50, r: 15, t: 10, b: 40 };
const LINE_NAMES = ["top", "bottom", "left", "right"];
const state = { evaluations: [], campaign: null, current: null, loops: [], control: false };
// For tests and bench/dashboard.py: points drawn and when each appeared (ms since the epoch).
window.lgpc = { points: 0, drawnAt: {}, events: 0, loopsSeen: 0, detailShown: null, drawMs: { j: [], campaign: [], current: [], loops: [] } };

function withToken(path) {
  return TOKEN ? `${path}${path.includes("?") ? "&" : "?"}token=${encodeURIComponent(TOKEN)}` : path;
}

function fmt(value, digits = 4) {
  return value === null || value === undefined ? "-" : Number(value).toFixed(digits);
}

function duration(seconds) {
  if (seconds === null || seconds === undefined) return "-";
  const s = Math.max(0, Math.round(seconds));
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  return h > 0 ? `${h} h ${String(m).padStart(2, "0")} min` : m > 0 ? `${m} min ${String(r).padStart(2, "0")} s` : `${r} s`;
}

function node(tag, text, className) {
  const element = document.createElement(tag);
  if (text !== undefined && text !== null) element.textContent = text;
  if (className) element.className = className;
  return element;
}

function layout(extra) {
  return Object.assign({ margin: MARGIN, paper_bgcolor: "#fff", plot_bgcolor: "#fff", font: { size: 11 } }, extra);
}

// ----- the campaign: J of every evaluation and the best of each generation ------------------

let jPlot = null;

function drawJ() {
  const laws = state.evaluations.filter((e) => e.kind === "law" && e.j !== null);
  const generations = ((state.campaign && state.campaign.generations) || []).filter((g) => g.ranked && g.best_cost !== null);
  jPlot.draw(
    laws.map((e) => ({ idx: e.idx, j: e.j, generation: e.generation, valid: e.valid,
      text: `evaluation ${e.idx}, generation ${e.generation}, ${e.purpose}` })),
    generations.map((g) => ({ x: g.n_evaluations - 1, y: g.best_cost })),
  );
  const now = Date.now();
  for (const e of laws) if (!(e.idx in window.lgpc.drawnAt)) window.lgpc.drawnAt[e.idx] = now;
  window.lgpc.points = laws.length;
  return Promise.resolve();
}

function drawCampaign() {
  const c = state.campaign;
  if (!c) return;
  const title = document.getElementById("campaign-title");
  title.textContent = `${c.store} · preset ${c.preset || "-"} · seed ${c.seed ?? "-"}`;
  const progress = document.getElementById("progress");
  progress.replaceChildren();
  const run = c.run;
  let status = "no run yet";
  if (c.stopped) status = `stopped after generation ${c.stopped.generation}: ${c.stopped.reason}`;
  else if (run) status = `run ${run.run} ${run.status} (${run.evaluator})`;
  for (const line of [
    status,
    `${c.evaluations} evaluations in ${duration(c.elapsed_s)}`,
    `${fmt(c.evals_per_min, 1)} evaluations per minute`,
    `estimated time left: ${c.stopped ? "none (stopped)" : duration(c.eta_s)}`,
  ]) progress.append(node("div", line));
  const stopping = document.getElementById("stopping");
  stopping.replaceChildren(node("h3", "Stopping criteria"));
  for (const item of c.stopping) {
    stopping.append(node("div", item.text));
    const bar = node("div", null, "bar");
    const fill = node("div");
    fill.style.width = `${Math.round(100 * (item.fraction || 0))}%`;
    bar.append(fill);
    stopping.append(bar);
  }
  const body = document.querySelector("#best-laws tbody");
  body.replaceChildren();
  document.getElementById("best-note").textContent = c.best_laws.length
    ? `generation ${c.best_laws[0].generation}; click a row for its traces and spectra` : "no generation ranked yet";
  for (const law of c.best_laws) {
    const row = node("tr");
    row.dataset.lawHash = law.law_hash;
    const spread = law.cost_std === null ? "" : ` ± ${fmt(law.cost_std)}`;
    row.append(node("td", law.rank), node("td", `${fmt(law.cost)}${spread}`), node("td", law.n_evaluations),
      node("td", law.expression, "expression"));
    row.addEventListener("click", () => showDetail(`/api/law/${law.law_hash}`));
    body.append(row);
  }
}

// ----- the loops ------------------------------------------------------------------------------

const loopCards = [];

function loopCard(k, endpoint) {
  if (loopCards[k]) return loopCards[k];
  const card = node("div", null, "loop");
  const head = node("h3", endpoint);
  const badge = node("span", "?", "badge");
  head.append(" ", badge);
  const table = node("table");
  const fault = node("p", null, "fault-reason");
  const lateness = node("div", null, "plot lateness");
  lateness.id = `lateness-${k}`;
  const latenessNote = node("p", null, "note");
  const controls = node("div");
  const message = node("span", null, "note");
  if (state.control) {
    for (const action of ["abort", "reset"]) {
      const button = node("button", action);
      button.addEventListener("click", () => control(k, action, message));
      controls.append(button);
    }
    controls.append(message);
  }
  card.append(head, fault, table, lateness, latenessNote, controls);
  const holder = document.getElementById("loops");
  if (loopCards.length === 0) holder.replaceChildren();
  holder.append(card);
  loopCards[k] = { card, badge, table, fault, lateness, latenessNote };
  return loopCards[k];
}

async function drawLoops() {
  for (const [k, view] of state.loops.entries()) {
    const card = loopCard(k, view.endpoint);
    const s = view.status;
    if (!view.answering) {
      card.badge.textContent = view.answering === null ? "waiting" : "not answering";
      card.badge.className = "badge warn";
      card.fault.textContent = view.error || "";
      card.table.replaceChildren();
      card.lateness.replaceChildren();
      card.latenessIdx = null;
      card.latenessNote.textContent = "";
      continue;
    }
    card.badge.textContent = s.state;
    card.badge.className = `badge ${s.state === "FAULT" ? "fault" : s.state === "IDLE" ? "off" : "on"}`;
    card.fault.textContent = s.fault_reason ? `FAULT: ${s.fault_reason}` : "";
    const w = s.window_timing;
    const rows = [
      ["phase", s.phase || "-"], ["lease holder", s.lease_holder || "none"],
      ["running", s.running || "-"], ["queued", s.queued.length ? `${s.queued.length}: ${s.queued.join(", ")}` : "none"],
      ["unacknowledged", s.unacked.length], ["clock", s.clock],
      ["realtime", s.realtime_granted ? "granted (SCHED_FIFO)" : "not granted"],
      ["ticks", s.ticks], ["missed deadlines", `${s.missed_deadlines} (late samples ${s.late_samples})`],
      ["window lateness", w ? `p50 ${fmt(w.lateness_p50_us, 1)}, p99.9 ${fmt(w.lateness_p999_us, 1)}, max ${fmt(w.lateness_max_us, 1)} us; ${w.missed_deadlines} missed` : "-"],
      ["uptime", duration(s.uptime_s)],
    ];
    card.table.replaceChildren(...rows.map(([name, value]) => {
      const tr = node("tr");
      tr.append(node("td", name), node("td", value));
      return tr;
    }));
    const h = view.lateness;
    if (h && card.latenessIdx !== h.idx) {
      card.latenessIdx = h.idx;
      bars(card.lateness, h.labels_us, h.counts, h.counts.map(String), "#2563eb", true);
      card.latenessNote.textContent = `tick lateness (us, ticks per bin on a log scale) of the last traced window (evaluation ${h.idx}, ${h.ticks} ticks, ${h.clock} clock, max ${fmt(h.max_us, 1)} us), from the loop's trace file`;
    } else if (!h) {
      card.latenessIdx = null;
      card.lateness.replaceChildren();
      card.latenessNote.textContent = "no per-tick lateness: the last window's trace file is not on this machine; percentiles above";
    }
  }
  window.lgpc.loopsSeen = state.loops.filter((v) => v.answering).length;
}

async function control(k, action, message) {
  if (!TOKEN) {
    message.textContent = "open the URL with ?token=... printed at start";
    return;
  }
  message.textContent = `${action}...`;
  const response = await fetch(`/api/loop/${k}/${action}`, { method: "POST", headers: { "X-LGPC-Token": TOKEN } });
  const answer = await response.json();
  message.textContent = answer.message;
}

// ----- the current evaluation -----------------------------------------------------------------

// The heat map, duty bars and lateness histogram are plain SVG/HTML: they change with every
// evaluation, and a Plotly redraw of each would cost the J plot its time on a loaded machine.
const SVG = "http://www.w3.org/2000/svg";
let commandsShown = null;

function svg(tag, attrs, text) {
  const element = document.createElementNS(SVG, tag);
  for (const [key, value] of Object.entries(attrs)) element.setAttribute(key, value);
  if (text !== undefined) element.textContent = text;
  return element;
}

function diverging(t) {
  // 0 -> red (low Cp, strong suction), 0.5 -> light grey, 1 -> blue.
  const low = [178, 24, 43], mid = [240, 240, 240], high = [33, 102, 172];
  const [a, b, u] = t < 0.5 ? [low, mid, t / 0.5] : [mid, high, (t - 0.5) / 0.5];
  return `rgb(${a.map((v, i) => Math.round(v + (b[i] - v) * u)).join(",")})`;
}

function drawTaps(taps, values) {
  const finite = values.filter((v) => v !== null && v !== undefined);
  const lo = Math.min(...finite), hi = Math.max(...finite);
  const W = 300, H = 220, pad = 30, sx = (W - 2 * pad - 60), sy = H - 2 * pad;
  const x = (y) => pad + (0.5 - y) * sx;  // seen from behind the body: +y (left) drawn on the left
  const z = (v) => H - pad - v * sy;
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, width: "100%", height: "100%", id: "taps-svg" });
  root.append(svg("rect", { x: x(0.5), y: z(1), width: sx, height: sy, fill: "none", stroke: "#6b7280" }));
  taps.forEach((tap, i) => {
    const v = values[i] ?? null;
    const t = v === null || hi === lo ? 0.5 : (v - lo) / (hi - lo);
    const cell = svg("rect", { x: x(tap.y) - 13, y: z(tap.z) - 11, width: 26, height: 22, rx: 3,
      fill: v === null ? "#9ca3af" : diverging(t), "data-tap": tap.name });
    cell.append(svg("title", {}, `${tap.name}: mean Cp ${v === null ? "NaN" : v.toFixed(4)}`));
    root.append(cell, svg("text", { x: x(tap.y), y: z(tap.z) + 4, "text-anchor": "middle", "font-size": 9 }, tap.name));
  });
  root.append(svg("text", { x: pad + sx / 2, y: H - 8, "text-anchor": "middle", "font-size": 10 }, "the base from behind: y/W +0.5 (left) .. -0.5"));
  const lx = W - 45;
  for (let k = 0; k < 20; k++) {
    root.append(svg("rect", { x: lx, y: z(1) + (k * sy) / 20, width: 12, height: sy / 20 + 0.5, fill: diverging(1 - k / 19) }));
  }
  root.append(svg("text", { x: lx + 15, y: z(1) + 8, "font-size": 9 }, finite.length ? hi.toFixed(3) : "-"));
  root.append(svg("text", { x: lx + 15, y: z(0), "font-size": 9 }, finite.length ? lo.toFixed(3) : "-"));
  root.append(svg("text", { x: lx - 4, y: z(1) - 6, "font-size": 9 }, "mean Cp"));
  document.getElementById("taps-plot").replaceChildren(root);
}

function bars(holder, labels, values, texts, color, log, titles) {
  const max = Math.max(1e-12, ...values.map((v) => (log ? Math.log10(1 + v) : v)));
  holder.replaceChildren(...labels.map((label, i) => {
    const value = values[i];
    const height = log ? Math.log10(1 + value) / max : value;
    const column = node("div", null, "column");
    const bar = node("div", null, "fill");
    bar.style.height = `${Math.round(100 * Math.min(1, Math.max(0, height)))}%`;
    bar.style.background = color;
    const box = node("div", null, "box");
    box.append(bar);
    column.append(node("div", texts[i], "value"), box, node("div", label, "label"));
    if (titles) column.title = titles[i];
    return column;
  }));
}

function drawDuty(lines, duty, switches) {
  bars(document.getElementById("duty-plot"), lines, duty, duty.map((d) => fmt(d, 3)), "#16a34a", false,
    duty.map((d, e) => `${lines[e]}: duty ${fmt(d, 3)}, ${switches[e]} switches in the window`));
}

const LINE_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728"];

function drawCommands(cmd, lines) {
  const W = 600, H = 130, left = 50, right = 10, top = 6, row = 24;
  const t0 = cmd.t_ms[0], t1 = cmd.t_ms[cmd.t_ms.length - 1];
  const x = (t) => left + ((t - t0) / Math.max(1e-9, t1 - t0)) * (W - left - right);
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, width: "100%", height: "100%", preserveAspectRatio: "none" });
  cmd.lines.forEach((values, e) => {
    const base = top + e * row + row - 6, high = base - row + 10;
    let points = "";
    values.forEach((v, i) => {
      const y = v ? high : base;
      if (i > 0) points += `${x(cmd.t_ms[i]).toFixed(1)},${(values[i - 1] ? high : base).toFixed(1)} `;
      points += `${x(cmd.t_ms[i]).toFixed(1)},${y.toFixed(1)} `;
    });
    root.append(svg("polyline", { points, fill: "none", stroke: LINE_COLORS[e], "stroke-width": 1.5 }));
    root.append(svg("text", { x: 4, y: base - 2, "font-size": 11 }, lines[e]));
  });
  root.append(svg("text", { x: left, y: H - 4, "font-size": 10 },
    `${fmt(t0, 1)} .. ${fmt(t1, 1)} ms into the stored trace of ${cmd.source}`));
  document.getElementById("commands-plot").replaceChildren(root);
}

function drawCurrent() {
  const c = state.current;
  if (!c) return Promise.resolve();
  document.getElementById("current-note").textContent =
    `evaluation ${c.idx} (generation ${c.generation}, ${c.purpose}), J ${fmt(c.j)}${c.valid ? "" : " (invalid)"}: ` +
    "the latest finished one; the loop reports no live per-tap Cp of a running evaluation";
  drawTaps(c.taps, c.mean_cp_per_tap);
  drawDuty(c.lines, c.duty_cycle, c.switch_count);
  const cmd = c.commands;
  document.getElementById("commands-note").textContent = cmd ? "" : "no valve commands stored (traces.short_s = 0)";
  if (cmd && cmd.idx !== commandsShown) {
    commandsShown = cmd.idx;
    drawCommands(cmd, c.lines);
  } else if (!cmd) {
    commandsShown = null;
    document.getElementById("commands-plot").replaceChildren();
  }
  const energetics = [];
  if (c.c_mu !== null && c.c_mu !== undefined) energetics.push(`C_mu ${c.c_mu.toExponential(3)}`);
  if (c.p0_bar !== null && c.p0_bar !== undefined) energetics.push(`reservoir pressure ${fmt(c.p0_bar, 3)} bar`);
  document.getElementById("energetics").textContent = energetics.length ? energetics.join(" · ") : "C_mu not reported by this rig";
  return Promise.resolve();
}

// ----- one law's traces and spectra ----------------------------------------------------------

async function showDetail(path) {
  const note = document.getElementById("detail-note");
  note.textContent = "loading...";
  const response = await fetch(withToken(path));
  const d = await response.json();
  if (!response.ok) {
    note.textContent = d.error;
    return;
  }
  note.textContent = `evaluation ${d.idx}: ${d.kind}, generation ${d.generation}, ${d.purpose}, J ${fmt(d.j)}` +
    (d.valid ? "" : ` (invalid: ${d.invalid_reasons.join("; ")})`) +
    (d.trace ? ` · ${d.trace.source}, first ${d.trace.t_ms.length} of ${d.trace.n_samples} samples shown` : " · no trace stored");
  document.getElementById("detail-expression").textContent = d.expression || "";
  if (d.trace) {
    const names = Object.keys(d.trace.cp);
    Plotly.react("trace-plot", names.map((name, i) => ({
      x: d.trace.t_ms, y: d.trace.cp[name], name, mode: "lines", type: "scatter", line: { width: 1 },
      visible: i < 4 ? true : "legendonly",
    })), layout({ xaxis: { title: { text: "time in the window (ms)" } }, yaxis: { title: { text: "Cp" } } }), PLOT_CONFIG);
    if (d.trace.commands) {
      Plotly.react("detail-commands-plot", LINE_NAMES.map((name, e) => ({
        x: d.trace.t_ms, y: d.trace.commands[name].map((v) => 3 - e + 0.8 * v), name, mode: "lines", type: "scatter",
        line: { shape: "hv", width: 1 },
      })), layout({ yaxis: { tickvals: [3.4, 2.4, 1.4, 0.4], ticktext: LINE_NAMES, range: [-0.2, 4] }, showlegend: false,
        xaxis: { title: { text: "valve commands (ms; first 100 ms shown, drag to pan)" }, range: [0, 100] } }), PLOT_CONFIG);
    } else {
      Plotly.purge("detail-commands-plot");
    }
  } else {
    Plotly.purge("trace-plot");
    Plotly.purge("detail-commands-plot");
  }
  if (d.spectra) {
    const traces = Object.entries(d.spectra.cp).map(([name, s]) => ({
      x: d.spectra.f_hz, y: s, name: `Cp ${name}`, mode: "lines", type: "scatter", line: { width: 1 },
    }));
    if (d.spectra.command) {
      traces.push({ x: d.spectra.f_hz, y: d.spectra.command, name: "command (mean of lines)", yaxis: "y2",
        mode: "lines", type: "scatter", line: { width: 1, color: "#111", dash: "dot" } });
    }
    Plotly.react("spectra-plot", traces, layout({
      xaxis: { title: { text: "frequency (Hz)" }, type: "log" }, yaxis: { title: { text: "PSD of Cp (1/Hz)" }, type: "log" },
      yaxis2: { overlaying: "y", side: "right", type: "log", showgrid: false, showticklabels: false },
      legend: { x: 1.02, y: 1 }, margin: { l: 55, r: 45, t: 10, b: 40 },
    }), PLOT_CONFIG);
  } else {
    Plotly.purge("spectra-plot");
  }
  window.lgpc.detailShown = d.idx;
}

// ----- drawing: events only mark panels dirty; one pass at a time redraws them -----------------

// The J plot is redrawn as soon as possible (its points must appear within a second); the other
// panels at most every PERIOD_MS, so a fast campaign cannot keep the page busy redrawing them.
const DRAW = { j: drawJ, campaign: drawCampaign, current: drawCurrent, loops: drawLoops };
const PERIOD_MS = { j: 0, campaign: 500, current: 1000, loops: 500 };
const lastDrawn = {};
const dirty = new Set();
let timer = null;
let drawing = false;

function due(name, now) {
  return (lastDrawn[name] || 0) + PERIOD_MS[name] <= now;
}

function schedule() {
  if (timer !== null || drawing || dirty.size === 0) return;
  const now = Date.now();
  const wait = Math.min(...[...dirty].map((name) => Math.max(0, (lastDrawn[name] || 0) + PERIOD_MS[name] - now)));
  timer = setTimeout(redraw, Math.max(20, wait));
}

function mark(...names) {
  for (const name of names) dirty.add(name);
  schedule();
}

async function redraw() {
  timer = null;
  drawing = true;
  try {
    for (const name of Object.keys(DRAW)) {
      if (!dirty.has(name) || !due(name, Date.now())) continue;
      dirty.delete(name);
      lastDrawn[name] = Date.now();
      const started = performance.now();
      await DRAW[name]();
      const spent = window.lgpc.drawMs[name];
      spent.push(performance.now() - started);
      if (spent.length > 200) spent.shift();
    }
  } finally {
    drawing = false;
    schedule();
  }
}

// ----- the event stream -----------------------------------------------------------------------

function connect() {
  const badge = document.getElementById("connection");
  const events = new EventSource(withToken("/api/events"));
  events.addEventListener("hello", (e) => {
    state.control = JSON.parse(e.data).control;
    state.evaluations = [];
    badge.textContent = "live";
    badge.className = "badge on";
  });
  events.addEventListener("evaluations", (e) => {
    state.evaluations.push(...JSON.parse(e.data));
    window.lgpc.events += 1;
    mark("j");
  });
  events.addEventListener("campaign", (e) => {
    state.campaign = JSON.parse(e.data);
    mark("campaign", "j");
  });
  events.addEventListener("current", (e) => {
    state.current = JSON.parse(e.data);
    mark("current");
  });
  events.addEventListener("loops", (e) => {
    state.loops = JSON.parse(e.data);
    mark("loops");
  });
  events.onerror = () => {
    badge.textContent = "reconnecting";
    badge.className = "badge warn";
  };
}

jPlot = new JPlot(document.getElementById("j-plot"), (idx) => showDetail(`/api/evaluation/${idx}`));
window.lgpc.pointAt = (k) => jPlot.pointAt(k);
connect();
