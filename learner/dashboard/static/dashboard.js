// lgpc dashboard: listens to /api/events (server-sent events) and draws the panels with Plotly.
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token");
const PLOT_CONFIG = { responsive: true, displaylogo: false, displayModeBar: false };
const MARGIN = { l: 50, r: 15, t: 10, b: 40 };
const LINE_NAMES = ["top", "bottom", "left", "right"];
const state = { evaluations: [], campaign: null, current: null, loops: [], control: false };
// For tests and bench/dashboard.py: points drawn and when each appeared (ms since the epoch).
window.lgpc = { points: 0, drawnAt: {}, events: 0, loopsSeen: 0, detailShown: null };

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

function drawJ() {
  const laws = state.evaluations.filter((e) => e.kind === "law" && e.j !== null);
  const valid = laws.filter((e) => e.valid);
  const invalid = laws.filter((e) => !e.valid);
  const generations = ((state.campaign && state.campaign.generations) || []).filter((g) => g.ranked && g.best_cost !== null);
  const traces = [
    {
      x: valid.map((e) => e.idx), y: valid.map((e) => e.j), customdata: valid.map((e) => e.idx),
      text: valid.map((e) => `evaluation ${e.idx}, generation ${e.generation}, ${e.purpose}`),
      mode: "markers", type: "scatter", name: "J of an evaluation",
      marker: { size: 5, color: valid.map((e) => e.generation), colorscale: "Viridis", opacity: 0.8 },
      hovertemplate: "%{text}<br>J = %{y:.4f}<extra></extra>",
    },
    {
      x: invalid.map((e) => e.idx), y: invalid.map((e) => e.j), customdata: invalid.map((e) => e.idx),
      mode: "markers", type: "scatter", name: "invalid (re-run)", marker: { symbol: "x", size: 6, color: "#9ca3af" },
    },
    {
      x: generations.map((g) => g.n_evaluations - 1), y: generations.map((g) => g.best_cost),
      text: generations.map((g) => `best of generation ${g.generation}`),
      mode: "lines+markers", type: "scatter", name: "best of each generation",
      line: { shape: "hv", color: "#dc2626", width: 2 }, marker: { size: 7, color: "#dc2626" },
      hovertemplate: "%{text}<br>J = %{y:.4f}<extra></extra>",
    },
  ];
  const drawn = Plotly.react("j-plot", traces, layout({
    xaxis: { title: { text: "evaluation" } }, yaxis: { title: { text: "J" } },
    legend: { orientation: "h", y: 1.12 }, margin: { l: 55, r: 15, t: 30, b: 40 },
  }), PLOT_CONFIG);
  return drawn.then(() => {
    const now = Date.now();
    for (const e of laws) if (!(e.idx in window.lgpc.drawnAt)) window.lgpc.drawnAt[e.idx] = now;
    window.lgpc.points = laws.length;
  });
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
    `${c.evals_per_min === null ? "-" : c.evals_per_min.toFixed(1)} evaluations per minute`,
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
      await Plotly.react(card.lateness, [{ x: h.labels_us, y: h.counts, type: "bar", marker: { color: "#2563eb" } }],
        layout({ xaxis: { title: { text: "tick lateness (us)" }, type: "category" }, yaxis: { title: { text: "ticks" }, type: "log" } }),
        PLOT_CONFIG);
      card.latenessNote.textContent = `lateness histogram of the last traced window (evaluation ${h.idx}, ${h.ticks} ticks, ${h.clock} clock, max ${fmt(h.max_us, 1)} us), from the loop's trace file`;
    } else if (!h) {
      card.latenessIdx = null;
      Plotly.purge(card.lateness);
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

function drawCurrent() {
  const c = state.current;
  if (!c) return Promise.resolve();
  const drawn = [];
  document.getElementById("current-note").textContent =
    `evaluation ${c.idx} (generation ${c.generation}, ${c.purpose}), J ${fmt(c.j)}${c.valid ? "" : " (invalid)"}: ` +
    "the latest finished one; the loop reports no live per-tap Cp of a running evaluation";
  const taps = c.taps;
  drawn.push(Plotly.react("taps-plot", [{
    x: taps.map((t) => t.y), y: taps.map((t) => t.z), text: taps.map((t) => t.name),
    mode: "markers+text", type: "scatter", textposition: "middle center", textfont: { size: 9, color: "#fff" },
    marker: { symbol: "square", size: 26, color: c.mean_cp_per_tap, colorscale: "RdBu", reversescale: true,
      colorbar: { title: { text: "mean Cp" }, thickness: 10 } },
    hovertemplate: "%{text}: Cp %{marker.color:.4f}<extra></extra>",
  }], layout({
    xaxis: { title: { text: "y/W (+ left)" }, range: [0.6, -0.6], zeroline: false },
    yaxis: { title: { text: "z/H" }, range: [-0.05, 1.05], zeroline: false },
    shapes: [{ type: "rect", x0: -0.5, x1: 0.5, y0: 0, y1: 1, line: { color: "#6b7280" } }],
  }), PLOT_CONFIG));
  drawn.push(Plotly.react("duty-plot", [{ x: c.lines, y: c.duty_cycle, type: "bar", marker: { color: "#16a34a" },
    text: c.switch_count.map((n) => `${n} switches`), hovertemplate: "%{x}: duty %{y:.3f}, %{text}<extra></extra>" }],
  layout({ yaxis: { title: { text: "duty cycle" }, range: [0, 1] } }), PLOT_CONFIG));
  const cmd = c.commands;
  document.getElementById("commands-note").textContent = cmd ? "" : "no valve commands stored (traces.short_s = 0)";
  if (cmd) {
    drawn.push(Plotly.react("commands-plot", cmd.lines.map((values, e) => ({
      x: cmd.t_ms, y: values.map((v) => 3 - e + 0.8 * v), name: c.lines[e], mode: "lines", type: "scatter",
      line: { shape: "hv", width: 1.5 },
    })), layout({
      xaxis: { title: { text: `valve commands (ms into the stored trace of ${cmd.source})` } },
      yaxis: { tickvals: [3.4, 2.4, 1.4, 0.4], ticktext: c.lines, range: [-0.2, 4] }, showlegend: false,
    }), PLOT_CONFIG));
  } else {
    Plotly.purge("commands-plot");
  }
  const energetics = [];
  if (c.c_mu !== null && c.c_mu !== undefined) energetics.push(`C_mu ${c.c_mu.toExponential(3)}`);
  if (c.p0_bar !== null && c.p0_bar !== undefined) energetics.push(`reservoir pressure ${fmt(c.p0_bar, 3)} bar`);
  document.getElementById("energetics").textContent = energetics.length ? energetics.join(" · ") : "C_mu not reported by this rig";
  return Promise.all(drawn);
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
        xaxis: { title: { text: "valve commands (ms)" } } }), PLOT_CONFIG);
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

const DRAW = { j: drawJ, campaign: drawCampaign, current: drawCurrent, loops: drawLoops };
const MIN_GAP_MS = 150;
const dirty = new Set();
let timer = null;
let drawing = false;

function mark(...names) {
  for (const name of names) dirty.add(name);
  if (timer === null && !drawing) timer = setTimeout(redraw, MIN_GAP_MS);
}

async function redraw() {
  timer = null;
  drawing = true;
  const names = Object.keys(DRAW).filter((name) => dirty.has(name));
  dirty.clear();
  try {
    for (const name of names) await DRAW[name]();
  } finally {
    drawing = false;
    if (dirty.size) timer = setTimeout(redraw, MIN_GAP_MS);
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

Plotly.newPlot("j-plot", [], layout({ xaxis: { title: { text: "evaluation" } }, yaxis: { title: { text: "J" } } }), PLOT_CONFIG)
  .then(() => {
    document.getElementById("j-plot").on("plotly_click", (event) => {
      const idx = event.points[0].customdata;
      if (idx !== undefined) showDetail(`/api/evaluation/${idx}`);
    });
    connect();
  });
