// kinespec dashboard: one WebSocket from the dashboard process (kinespec dashboard), a snapshot
// ten times a second (the messages: protocol.md); every trace is plotted with uPlot. No build step.
"use strict";

const COLORS = ["#4fc3f7", "#ffb74d", "#81c784", "#e57373", "#ba68c8", "#fff176", "#4db6ac",
                "#f06292", "#aed581", "#7986cb", "#ff8a65", "#90a4ae"];
const TRAIL_S = 10;
const TIMELINE_S = 300;  // the label timeline under each performer's label: the last 5 minutes
const GREY = "#4a545e";
let history_s = 60;
let categories = [];
const performers = new Map();  // id -> {card, plot, t, q1, qc, color, bands}
let plane = null, planeKey = "";
let colorNext = 0;
let socket = null;
// Teaching (dashboard --control): whether the page may teach, the examples open by stream.
const teach = { enabled: false, open: new Map() };  // stream -> {label, since (performance.now ms)}
const labelColors = new Map();

const $ = (sel, el = document) => el.querySelector(sel);

function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  return e;
}

function traceOpts(width) {
  return {
    width, height: 110,
    legend: { show: true, live: false },
    cursor: { show: false },
    scales: { x: { time: false } },
    axes: [
      { stroke: "#8a949e", grid: { stroke: "#2a323b" }, size: 28, values: (u, v) => v.map(x => x.toFixed(0) + "s") },
      { stroke: "#8a949e", grid: { stroke: "#2a323b" }, size: 36 },
    ],
    series: [{}, { label: "q1", stroke: "#4fc3f7", width: 1.5 }, { label: "qc", stroke: "#ffb74d", width: 1.5 }],
  };
}

function performer(id) {
  let p = performers.get(id);
  if (p) return p;
  const color = COLORS[colorNext++ % COLORS.length];
  const card = el("div", "card");
  card.dataset.performer = id;
  card.style.setProperty("--c", color);
  const top = el("div", "top");
  top.append(el("span", "name", id), el("span", "state", ""));
  const label = el("div", "label none", "…");
  const conf = el("div", "bar conf"); conf.append(el("div"));
  const meta = el("div", "meta");
  meta.append(el("span", "confidence", ""), el("span", "runner", ""));
  const fill = el("div", "bar fill"); fill.append(el("div"));
  const fillMeta = el("div", "meta"); fillMeta.append(el("span", "fillText", ""), el("span", "feat", ""));
  const chart = el("div", "chart");
  const timeline = el("canvas", "timeline");
  timeline.title = "labels over the last 5 minutes";
  const teachRow = el("div", "teachrow");
  const input = el("input", "teach-label");
  input.placeholder = "example of…";
  input.setAttribute("list", "teach-known");
  input.addEventListener("keydown", e => { if (e.key === "Enter") toggleExample(id); });
  const button = el("button", "example", "● example");
  button.type = "button";
  button.addEventListener("click", () => toggleExample(id));
  teachRow.append(input, button);
  teachRow.hidden = !teach.enabled;
  card.append(top, label, timeline, conf, meta, fill, fillMeta, teachRow, chart);
  insertSorted(card, id);
  p = { id, card, color, t: [], q1: [], qc: [], plot: null, bands: [] };
  p.plot = new uPlot(traceOpts(Math.max(280, card.clientWidth - 24)), [[], [], []], chart);
  performers.set(id, p);
  planeKey = "";  // the plane's series change
  return p;
}

function insertSorted(card, id) {
  const list = $("#performers");
  for (const c of list.children) if (c.dataset.performer > id) { list.insertBefore(card, c); return; }
  list.append(card);
}

function addSamples(p, samples) {
  for (const [t, q1, qc] of samples) { p.t.push(t); p.q1.push(q1); p.qc.push(qc); }
  const from = p.t.length ? p.t[p.t.length - 1] - history_s : 0;
  let k = 0;
  while (k < p.t.length && p.t[k] < from) k++;
  if (k) { p.t.splice(0, k); p.q1.splice(0, k); p.qc.splice(0, k); }
  p.card.dataset.samples = String(p.t.length);
}

function drawTrace(p, now) {
  const x = p.t.map(t => t - now);
  p.plot.setData([x, p.q1, p.qc]);
}

// The (q1, qc) plane: uPlot's scatter mode, one series for the category centroids (named by a
// draw hook) and one trail per performer.
function buildPlane() {
  const ids = [...performers.keys()].sort();
  const key = ids.join(",") + "|" + categories.length;
  if (key === planeKey && plane) return;
  planeKey = key;
  if (plane) plane.destroy();
  const facets = [{ scale: "x", auto: true }, { scale: "y", auto: true }];
  const series = [{}, { label: "categories", stroke: "#cfd8dc", fill: "#cfd8dc", facets,
                       paths: uPlot.paths.points(), points: { show: true, size: 9 } }];
  for (const id of ids) {
    const c = performers.get(id).color;
    series.push({ label: id, stroke: c, fill: c, facets, paths: uPlot.paths.points(), points: { show: true, size: 5 } });
  }
  plane = new uPlot({
    mode: 2, width: 410, height: 330,
    legend: { show: true, live: false },
    cursor: { show: false },
    scales: { x: { time: false, auto: true }, y: { auto: true } },
    axes: [
      { label: "q1", stroke: "#8a949e", grid: { stroke: "#2a323b" } },
      { label: "qc", stroke: "#8a949e", grid: { stroke: "#2a323b" } },
    ],
    series,
    hooks: {
      draw: [u => {
        const ctx = u.ctx;
        ctx.save();
        ctx.fillStyle = "#cfd8dc";
        ctx.font = `${11 * devicePixelRatio}px system-ui`;
        // centroids close together (charleston, indian, modern, walk): each name moves down
        // until it overlaps none placed before it; a name that would run past the plot's right
        // edge (a centroid at the edge: run) goes on the left of its point
        const placed = [], lineH = 13 * devicePixelRatio, gap = 6 * devicePixelRatio;
        const left = u.bbox.left, right = u.bbox.left + u.bbox.width;
        for (const c of categories) {
          const x = u.valToPos(c.q1, "x", true);
          let y = u.valToPos(c.qc, "y", true);
          if (!isFinite(x) || !isFinite(y)) continue;
          const w = ctx.measureText(c.name).width;
          const box = { x0: x + gap + w <= right ? x + gap : Math.max(left, x - gap - w), w };
          y -= 4 * devicePixelRatio;
          const hits = yy => placed.some(p => box.x0 < p.x0 + p.w && p.x0 < box.x0 + box.w && Math.abs(p.y - yy) < lineH);
          for (let k = 0; k < categories.length && hits(y); k++) y += lineH;
          placed.push({ ...box, y, name: c.name, h: lineH });
          ctx.fillText(c.name, box.x0, y);
        }
        $("#plane").dataset.names = JSON.stringify(placed);  // (for the browser test)
        $("#plane").dataset.plot = JSON.stringify({ left, right });
        ctx.restore();
      }],
    },
  }, planeData(ids, 0), $("#plane"));
}

function planeData(ids, now) {
  const data = [null, [categories.map(c => c.q1), categories.map(c => c.qc)]];
  for (const id of ids) {
    const p = performers.get(id);
    const xs = [], ys = [];
    for (let k = 0; k < p.t.length; k++)
      if (p.t[k] >= now - TRAIL_S && p.q1[k] !== null && p.qc[k] !== null) { xs.push(p.q1[k]); ys.push(p.qc[k]); }
    data.push([xs, ys]);
  }
  return data;
}

function setText(node, text) { if (node.textContent !== text) node.textContent = text; }

// A label's colour in the timelines: one per label in order of appearance; still and unknown grey.
function labelColor(label) {
  if (label === "still" || label === "unknown" || !label) return GREY;
  if (!labelColors.has(label)) labelColors.set(label, COLORS[labelColors.size % COLORS.length]);
  return labelColors.get(label);
}

function addBand(p, t, label) {
  const b = p.bands[p.bands.length - 1];
  if (b && b[2] === label && t - b[1] < 1) b[1] = t; else p.bands.push([t, t, label]);
  while (p.bands.length && p.bands[0][1] < t - TIMELINE_S) p.bands.shift();
}

function drawTimeline(p, now) {
  const c = $(".timeline", p.card);
  const w = c.clientWidth * devicePixelRatio, h = c.clientHeight * devicePixelRatio;
  if (c.width !== w) c.width = w;
  if (c.height !== h) c.height = h;
  const ctx = c.getContext("2d");
  ctx.clearRect(0, 0, w, h);
  const x = t => (t - (now - TIMELINE_S)) / TIMELINE_S * w;
  ctx.font = `${10 * devicePixelRatio}px system-ui`;
  ctx.textBaseline = "middle";
  for (const [t0, t1, label] of p.bands) {
    const x0 = Math.max(0, x(t0)), x1 = Math.max(x0 + 1, x(t1 + 0.1));
    ctx.fillStyle = labelColor(label);
    ctx.fillRect(x0, 0, x1 - x0, h);
    if (x1 - x0 > ctx.measureText(label).width + 6 * devicePixelRatio) {
      ctx.fillStyle = "#101418";
      ctx.fillText(label, x0 + 3 * devicePixelRatio, h / 2);
    }
  }
  p.card.dataset.bands = String(p.bands.length);
}

function onTick(m) {
  for (const [id, s] of Object.entries(m.samples)) addSamples(performer(id), s);
  const seen = new Set();
  for (const s of m.performers) {
    const p = performer(s.stream_id);
    seen.add(s.stream_id);
    const lab = $(".label", p.card);
    const name = s.label || "…";
    setText(lab, name);
    lab.className = "label " + (s.label === "still" || s.label === "unknown" ? s.label : s.label ? "" : "none");
    $(".conf > div", p.card).style.width = (100 * s.confidence).toFixed(0) + "%";
    // `unknown` is sure of nothing: its evidence is that no movement of the model fits
    setText($(".confidence", p.card), !s.label ? "warming up"
      : s.label === "unknown" ? "like none of the model's movements"
      : `confidence ${(100 * s.confidence).toFixed(0)}%`);
    setText($(".runner", p.card), s.runner_up ? `then ${s.runner_up}` : "");
    $(".fill > div", p.card).style.width = (100 * s.window_fill).toFixed(0) + "%";
    setText($(".fillText", p.card), `window ${(100 * s.window_fill).toFixed(0)}%`);
    setText($(".feat", p.card), s.q1 === null ? "no motion" : `q1 ${s.q1.toFixed(2)} · qc ${s.qc.toFixed(2)}`);
    setText($(".state", p.card), s.ended ? `ended (${s.end_reason})` : `${s.updates} updates`);
    p.card.classList.toggle("ended", s.ended);
    p.card.dataset.label = s.label;
    if (s.label && !s.ended) addBand(p, m.t, s.label);
    drawTimeline(p, m.t);
    showExample(p);
    drawTrace(p, m.t);
  }
  for (const [id, p] of performers)
    if (!seen.has(id)) { p.plot.destroy(); p.card.remove(); performers.delete(id); planeKey = ""; }
  buildPlane();
  plane.setData(planeData([...performers.keys()].sort(), m.t));
  if (m.status) showStatus(m.status, m.node_silent_s);
  const conn = $("#conn");
  if (m.node_silent_s > 2) { conn.className = "conn bad"; conn.textContent = `node silent ${m.node_silent_s.toFixed(0)} s`; conn.dataset.state = "silent"; }
  else { conn.className = "conn ok"; conn.textContent = "live"; conn.dataset.state = "live"; }
}

function showStatus(s, silent) {
  const rows = [
    ["streams", s.active_streams],
    ["frames / s", s.frames_per_s.toFixed(0)],
    ["latency p50 / p99", `${(s.latency_p50_us / 1000).toFixed(2)} / ${(s.latency_p99_us / 1000).toFixed(2)} ms`],
    ["frames in", s.frames_in], ["updates out", s.updates_out],
    ["streams closed / refused", `${s.streams_closed} / ${s.streams_refused}`],
  ];
  for (const [r, n] of Object.entries(s.drops)) if (n) rows.push([`dropped: ${r}`, n]);
  if (s.model) rows.push(["model", s.previous_model ? `${s.model} (before: ${s.previous_model})` : s.model]);
  const rec = s.recording;  // the node's --record
  if (rec) rows.push([rec.failing ? "recording FAILING" : "recording",
                      `${rec.records} records, ${(rec.bytes / 1e6).toFixed(1)} MB` +
                      (rec.lost_records ? `; not recorded: ${rec.lost_records}` : "") +
                      (rec.failing ? ` (${rec.error})` : "")]);
  const body = $("#status tbody");
  body.replaceChildren(...rows.map(([k, v]) => { const tr = el("tr"); tr.append(el("td", "", k), el("td", "", String(v))); return tr; }));
}

function onHello(m) {
  history_s = m.history_s;
  categories = m.categories;
  teach.enabled = m.teach;
  $("#teach").hidden = !m.teach;
  for (const p of performers.values()) { p.plot.destroy(); p.card.remove(); }
  performers.clear();
  planeKey = "";
  for (const p of m.performers) {
    const q = performer(p.stream_id);
    addSamples(q, p.samples);
    q.bands = p.bands || [];
  }
  if (m.teaching) showTeaching(m.teaching);
}

// ---- teaching: the page asks, the dashboard passes it to the node's control socket, and every
// page gets the node's answer with the session's state

function send(command, extra = {}) {
  if (socket && socket.readyState === WebSocket.OPEN)
    socket.send(JSON.stringify({ type: "teach", command, ...extra }));
}

function toggleExample(id) {
  if (!teach.enabled) return;
  if (teach.open.has(id)) return send("stop", { stream: id });
  const p = performers.get(id);
  const label = $(".teach-label", p.card).value.trim();
  if (!label) { showMessage(`name the movement ${id} shows first`, false); $(".teach-label", p.card).focus(); return; }
  send("example", { stream: id, label });
}

function showExample(p) {
  const b = $(".example", p.card), o = teach.open.get(p.id);
  const key = [...$("#performers").children].indexOf(p.card) + 1;
  const k = key <= 9 ? ` [${key}]` : "";
  setText(b, o ? `■ stop ${o.label} · ${((performance.now() - o.since) / 1000).toFixed(1)} s${k}` : `● example${k}`);
  b.classList.toggle("recording", !!o);
}

function showMessage(text, ok) {
  const m = $("#teach-msg");
  m.textContent = text;
  m.classList.toggle("bad", !ok);
}

function showTeaching(t) {
  teach.open.clear();
  for (const o of t.open) teach.open.set(o.stream, { label: o.label, since: performance.now() - 1000 * o.seconds });
  const rows = Object.entries(t.labels).map(([label, l]) => {
    const tr = el("tr");
    const name = el("td", "", label);
    name.style.color = labelColor(label);
    tr.append(name, el("td", "", typeof l === "object" ? `${l.examples} example${l.examples === 1 ? "" : "s"}, ${l.seconds.toFixed(1)} s` : String(l)));
    return tr;
  });
  $("#teach-labels tbody").replaceChildren(...rows);
  $("#teach-known").replaceChildren(...Object.keys(t.labels).map(l => { const o = el("option"); o.value = l; return o; }));
  for (const p of performers.values()) showExample(p);
}

function onTeach(m) {
  if (m.message || !m.ok) showMessage(m.message || `${m.command} failed`, m.ok);
  if (m.teaching) showTeaching(m.teaching);
}

function onCategories(m) {
  categories = m.categories;
  planeKey = "";
}

$("#teach-train").addEventListener("click", () => { showMessage("training…", true); send("train"); });
$("#teach-undo").addEventListener("click", () => send("undo"));
$("#teach-rollback").addEventListener("click", () => send("rollback"));
document.addEventListener("keydown", e => {
  if (!teach.enabled || e.target.tagName === "INPUT" || e.ctrlKey || e.metaKey || e.altKey) return;
  const n = Number(e.key);
  if (!(n >= 1 && n <= 9)) return;
  const card = $("#performers").children[n - 1];
  if (card) { e.preventDefault(); toggleExample(card.dataset.performer); }
});

// The teaching token of the address the dashboard printed (http://HOST:PORT/#teach=TOKEN): the
// page offers it when the WebSocket opens, and only then may it teach; without it it watches.
// (In the fragment: a browser never sends that part of the address to any server.)
const teachToken = new URLSearchParams(location.hash.slice(1)).get("teach") || "";

let backoff = 250;
function connect() {
  const ws = new WebSocket(`ws://${location.host}/ws` + (teachToken ? `?teach=${encodeURIComponent(teachToken)}` : ""));
  socket = ws;
  ws.onopen = () => { backoff = 250; };
  ws.onmessage = ev => {
    const m = JSON.parse(ev.data);
    if (m.type === "hello") onHello(m);
    else if (m.type === "tick") onTick(m);
    else if (m.type === "teach") onTeach(m);
    else if (m.type === "categories") onCategories(m);
  };
  ws.onclose = () => {
    const conn = $("#conn");
    conn.className = "conn bad"; conn.textContent = "dashboard unreachable, reconnecting…"; conn.dataset.state = "reconnecting";
    setTimeout(connect, backoff);
    backoff = Math.min(2000, backoff * 2);
  };
}
connect();
