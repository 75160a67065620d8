// stance-region viewer: vanilla JS, no build step, no network beyond this service.
"use strict";

const TYPE_COLOURS = { "1": "#1f77b4", "2": "#ff7f0e", "3": "#2ca02c", clip: "#7f7f7f", null: "#444444" };
const TYPE_LABELS = {
  "1": "type 1: tipping (one force zero)",
  "2": "type 2: slide at two, roll at one",
  "3": "type 3: slide at all three",
  clip: "clip box (unbounded region)",
  null: "untyped (corner / transition)",
};
const TYPE_ORDER = ["1", "2", "3", "clip", "null"];
const SVG_NS = "http://www.w3.org/2000/svg";
const W = 640, H = 520, PAD = 36;

// ------------------------------------------------------------------ built-in examples
const PAPER_CONTACTS = [
  { position: [0.0, 0.0, 0.0], normal: [0.0, 0.0, 1.0] },
  { position: [0.165, 0.0, 0.0], normal: [0.0, 0.0, 1.0] },
  { position: [0.0825, 0.14289419162443238, 0.0], normal: [-0.17101007166283433, -0.46984631039295416, 0.8660254037844387] },
];
const EXAMPLES = {
  "paper": { label: "paper experiment, \u03bc = 0.26 (bounded)", stance: { contacts: PAPER_CONTACTS, mu: 0.26, weight: 1.0 } },
  "paper-low": { label: "paper experiment, \u03bc = 0.26\u00b7(1\u22120.132) (bounded)", stance: { contacts: PAPER_CONTACTS, mu: 0.22568, weight: 1.0 } },
  "paper-high": { label: "paper experiment, \u03bc = 0.26\u00b7(1+0.132) (bounded)", stance: { contacts: PAPER_CONTACTS, mu: 0.29432, weight: 1.0 } },
  "flat": {
    label: "flat ground, 4 feet (bounded: the support polygon)",
    stance: {
      contacts: [
        { position: [0, 0, 0], normal: [0, 0, 1] }, { position: [0.4, 0, 0], normal: [0, 0, 1] },
        { position: [0.4, 0.3, 0], normal: [0, 0, 1] }, { position: [0, 0.3, 0], normal: [0, 0, 1] },
      ],
      mu: 0.5, weight: 1.0,
    },
  },
  "chimney": {
    label: "chimney: two vertical walls, \u03bc = 1 (unbounded)",
    stance: {
      contacts: [
        { position: [-0.5, -0.15, 0.0], normal: [1, 0, 0] }, { position: [-0.5, 0.15, 0.4], normal: [1, 0, 0] },
        { position: [0.5, -0.1, 0.2], normal: [-1, 0, 0] }, { position: [0.5, 0.2, 0.6], normal: [-1, 0, 0] },
      ],
      mu: 1.0, weight: 1.0,
    },
  },
  "empty": {
    label: "icy 55\u00b0 slope, \u03bc = 0.1 (empty)",
    stance: {
      contacts: [
        { position: [0, 0, 0], normal: [0.819152, 0, 0.573576] },
        { position: [0.3, 0, 0], normal: [0.819152, 0, 0.573576] },
        { position: [0.15, 0.25, 0], normal: [0.819152, 0, 0.573576] },
      ],
      mu: 0.1, weight: 1.0,
    },
  },
};

// ------------------------------------------------------------------ state
const state = {
  stance: null,        // the request body being edited (without "method")
  region: null,        // last POST /v1/regions response
  view: null,          // world -> pixel mapping
  seq: 0,              // request sequence (stale responses are dropped)
  com: null,           // last clicked COM and its answer
  timer: null,
  rays: null,          // last POST /v1/rays response (rays mode)
  rayOrigin: null,     // the rays' origin [x, y], or null for the service's default
  raySeq: 0,
};
const BAND_COLOUR = "#8c564b";
const $ = (id) => document.getElementById(id);
const clone = (o) => JSON.parse(JSON.stringify(o));
const fmt = (v, p = 4) => (typeof v === "number" && isFinite(v) ? Number(v.toPrecision(p)).toString() : String(v));

// ------------------------------------------------------------------ editor
function formatStance(st) {
  // JSON with each contact on one line: readable and easy to edit.
  const lines = ["{", '  "contacts": ['];
  (st.contacts || []).forEach((c, i, arr) => {
    lines.push("    " + JSON.stringify(c).replace(/,/g, ", ").replace(/":/g, '": ') + (i < arr.length - 1 ? "," : ""));
  });
  lines.push("  ]");
  for (const [k, v] of Object.entries(st)) {
    if (k === "contacts") continue;
    lines[lines.length - 1] += ",";
    lines.push("  " + JSON.stringify(k) + ": " + JSON.stringify(v));
  }
  lines.push("}");
  return lines.join("\n");
}

function parseVector(text) {
  const parts = String(text).trim().replace(/^\[|\]$/g, "").split(/[\s,;]+/).filter((s) => s.length);
  if (parts.length !== 3) return null;
  const v = parts.map(Number);
  return v.every((x) => Number.isFinite(x)) ? v : null;
}

function cell(row, i, key, value, cls) {
  const td = document.createElement("td");
  td.dataset.pointer = `/contacts/${i}/${key}`;
  if (cls) td.className = cls;
  const input = document.createElement("input");
  input.type = "text";
  input.name = `contacts-${i}-${key}`;
  input.value = value;
  input.dataset.index = i;
  input.dataset.key = key;
  input.addEventListener("change", onCellChange);
  td.appendChild(input);
  const err = document.createElement("span");
  err.className = "field-error";
  err.hidden = true;
  td.appendChild(err);
  row.appendChild(td);
  return td;
}

function renderTable() {
  const tbody = $("contacts-table").querySelector("tbody");
  tbody.textContent = "";
  const st = state.stance;
  (Array.isArray(st.contacts) ? st.contacts : []).forEach((c, i) => {
    const tr = document.createElement("tr");
    tr.dataset.index = i;
    const th = document.createElement("th");
    th.textContent = `x${i + 1}`;
    tr.appendChild(th);
    const vec = (v) => (Array.isArray(v) ? v.map((x) => fmt(x, 12)).join(", ") : String(v ?? ""));
    cell(tr, i, "position", vec(c.position));
    cell(tr, i, "normal", vec(c.normal));
    const mu = c.mu !== undefined && c.mu !== null ? c.mu : st.mu;
    cell(tr, i, "mu", mu === undefined ? "" : fmt(mu, 12), "mu");
    const td = document.createElement("td");
    const del = document.createElement("button");
    del.type = "button";
    del.textContent = "\u00d7";
    del.title = "remove this contact";
    del.addEventListener("click", () => {
      state.stance.contacts.splice(i, 1);
      stanceChanged({ table: true });
    });
    td.appendChild(del);
    tr.appendChild(td);
    tbody.appendChild(tr);
  });
}

function onCellChange(ev) {
  const input = ev.target;
  const i = Number(input.dataset.index), key = input.dataset.key;
  const td = input.parentElement;
  const err = td.querySelector(".field-error");
  const c = state.stance.contacts[i];
  if (key === "mu") {
    const t = input.value.trim();
    if (t === "") { delete c.mu; } else {
      const v = Number(t);
      if (!Number.isFinite(v)) { showCellError(td, "mu must be a number"); return; }
      c.mu = v;
    }
  } else {
    const v = parseVector(input.value);
    if (!v) { showCellError(td, `${key} must be three numbers, e.g. 0, 0, 1`); return; }
    c[key] = v;
  }
  td.classList.remove("invalid");
  err.hidden = true;
  stanceChanged({ table: false });
}

function showCellError(td, text) {
  td.classList.add("invalid");
  const err = td.querySelector(".field-error");
  err.textContent = text;
  err.hidden = false;
}

function syncSlider() {
  const st = state.stance;
  const mus = (st.contacts || []).map((c) => (c.mu !== undefined && c.mu !== null ? c.mu : st.mu));
  const v = typeof st.mu === "number" ? st.mu : mus.find((m) => typeof m === "number");
  if (typeof v === "number") {
    $("mu-slider").value = String(v);
    $("mu-value").textContent = fmt(v, 4);
  }
}

// The single place where an edited stance propagates: table, JSON, slider, then a recompute.
function stanceChanged({ table = true, json = true, delay = 0 } = {}) {
  if (table) renderTable();
  if (json) { $("stance-json").value = formatStance(state.stance); $("json-error").hidden = true; }
  syncSlider();
  schedule(delay);
}

function schedule(delay) {
  clearTimeout(state.timer);
  document.body.dataset.state = "pending";
  state.timer = setTimeout(computeRegion, delay);
}

// ------------------------------------------------------------------ API
async function postJSON(url, body) {
  const r = await fetch(url, {
    method: "POST",
    headers: { "Content-Type": "application/json", Accept: "application/json" },
    body: JSON.stringify(body),
  });
  let data = null;
  try { data = await r.json(); } catch (e) { data = null; }
  return { ok: r.ok, status: r.status, data };
}

function clearErrors() {
  document.querySelectorAll("#contacts-table td.invalid").forEach((td) => td.classList.remove("invalid"));
  document.querySelectorAll("#contacts-table .field-error").forEach((e) => { e.hidden = true; e.textContent = ""; });
  $("mu-error").hidden = true;
  $("band-error").hidden = true;
  $("form-error").hidden = true;
  $("form-error").textContent = "";
}

// Put each RFC 9457 error next to the field its JSON pointer names (longest matching prefix).
function showProblem(status, problem) {
  const general = [];
  const p = problem || {};
  const errors = Array.isArray(p.errors) ? p.errors : [];
  const targets = Array.from(document.querySelectorAll("#contacts-table td[data-pointer]"));
  for (const e of errors) {
    const ptr = String(e.pointer ?? "");
    let best = null;
    for (const td of targets) {
      const tp = td.dataset.pointer;
      if ((ptr === tp || ptr.startsWith(tp + "/")) && (!best || tp.length > best.dataset.pointer.length)) best = td;
    }
    if (best) { showCellError(best, e.detail || "invalid"); continue; }
    if (ptr === "/mu") { $("mu-error").textContent = e.detail || "invalid"; $("mu-error").hidden = false; continue; }
    if (ptr === "/mu_band" || ptr === "/step") { $("band-error").textContent = `${ptr.slice(1)}: ${e.detail || "invalid"}`; $("band-error").hidden = false; continue; }
    general.push(`${ptr || "(body)"}: ${e.detail || ""}`);
  }
  const head = `${status} ${p.title || "error"}${p.detail ? ": " + p.detail : ""}`;
  $("form-error").textContent = [head, ...general].join("\n");
  $("form-error").hidden = false;
}

async function computeRegion() {
  clearTimeout(state.timer);
  const seq = ++state.seq;
  clearErrors();
  $("busy").hidden = false;
  let res;
  try {
    res = await postJSON("/v1/regions", Object.assign({}, state.stance, { method: "both" }, bandOption()));
  } catch (e) {
    if (seq !== state.seq) return;
    $("busy").hidden = true;
    showProblem("network", { title: "request failed", detail: String(e) });
    return;
  }
  if (seq !== state.seq) return;  // a newer request is on its way
  $("busy").hidden = true;
  if (!res.ok) {
    state.region = null;
    showProblem(res.status, res.data);
    for (const id of ["area", "bound", "solves", "verdict"]) $(id).textContent = "\u2013";
    delete $("verdict").dataset.agree;
    $("status").textContent = "error";
    document.body.dataset.state = "error";
    draw();
    return;
  }
  state.region = res.data;
  state.com = null;
  $("eq-result").textContent = "";
  delete $("eq-result").dataset.holds;
  document.body.dataset.state = "ready";
  draw();
  summarise();
  if ($("mode").value === "rays") queryRays(state.rayOrigin);
}

async function queryEquilibrium(x, y) {
  const seq = state.seq;
  $("eq-result").dataset.holds = "pending";
  $("eq-result").textContent = `testing COM (${fmt(x, 4)}, ${fmt(y, 4)})\u2026`;
  const res = await postJSON("/v1/equilibrium", Object.assign({}, state.stance, { com: [x, y] }));
  if (seq !== state.seq) return;
  const out = $("eq-result");
  if (!res.ok) {
    showProblem(res.status, res.data);
    out.textContent = "equilibrium query failed";
    out.dataset.holds = "error";
    return;
  }
  const d = res.data;
  state.com = { x, y, answer: d };
  const margin = typeof d.margin === "number" ? ` \u00b7 margin ${fmt(d.margin, 4)} m` : "";
  const bound = typeof d.margin_bound === "number" ? ` (\u00b1 ${fmt(d.margin_bound, 2)})` : "";
  const states = Array.isArray(d.contact_states) && d.contact_states.length ? ` \u00b7 contacts: ${d.contact_states.join(", ")}` : "";
  out.textContent = `COM (${fmt(x, 4)}, ${fmt(y, 4)}) m: ${d.holds ? "holds \u2014 a balancing set of forces exists" : "does not hold \u2014 no forces balance it"}${margin}${bound}${states}`;
  out.dataset.holds = d.holds ? "true" : "false";
  drawCom();
}

// ------------------------------------------------------------------ drawing
function el(name, attrs, parent) {
  const e = document.createElementNS(SVG_NS, name);
  for (const [k, v] of Object.entries(attrs || {})) if (v !== undefined && v !== null) e.setAttribute(k, String(v));
  if (parent) parent.appendChild(e);
  return e;
}

function mainBlock(region) {
  if (!region) return null;
  if (region.socp && Array.isArray(region.socp.polygon)) return region.socp;
  if (region.analytic && Array.isArray(region.analytic.polygon)) return region.analytic;
  return null;
}

function makeView(points, unbounded, diameter) {
  let xs = points.map((p) => p[0]), ys = points.map((p) => p[1]);
  if (!xs.length) { xs = [-1, 1]; ys = [-1, 1]; }
  let x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  if (unbounded) { x0 -= diameter; x1 += diameter; y0 -= diameter; y1 += diameter; }
  const span = Math.max(x1 - x0, y1 - y0, 0.5 * diameter, 1e-6);
  const pad = 0.12 * span;
  x0 -= pad; x1 += pad; y0 -= pad; y1 += pad;
  const k = Math.min((W - 2 * PAD) / (x1 - x0), (H - 2 * PAD) / (y1 - y0));
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  return {
    k,
    sx: (x) => W / 2 + k * (x - cx),
    sy: (y) => H / 2 - k * (y - cy),
    wx: (px) => cx + (px - W / 2) / k,
    wy: (py) => cy - (py - H / 2) / k,
    x0: cx - (W / 2) / k, x1: cx + (W / 2) / k, y0: cy - (H / 2) / k, y1: cy + (H / 2) / k,
  };
}

function pathD(points, closed) {
  const v = state.view;
  return points.map((p, i) => `${i ? "L" : "M"}${v.sx(p[0]).toFixed(2)},${v.sy(p[1]).toFixed(2)}`).join("") + (closed ? "Z" : "");
}

function niceStep(span) {
  const raw = span / 6, p = Math.pow(10, Math.floor(Math.log10(raw))), m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

// Horizontal projection of the friction cone {f : |f_t| <= mu f.n}: null for the whole plane,
// else [centre, half-angle] with sin(half) = sin(atan mu) / sin(angle of n from the vertical).
function projectedCone(n, mu) {
  const len = Math.hypot(n[0], n[1], n[2]);
  if (!(len > 0)) return undefined;
  const nz = n[2] / len, h = Math.hypot(n[0], n[1]) / len;
  const alpha = Math.atan(mu), gamma = Math.acos(Math.max(-1, Math.min(1, nz)));
  if (alpha >= gamma - 1e-12 || alpha >= Math.PI - gamma - 1e-12 || h <= 1e-12) return null;
  return [Math.atan2(n[1], n[0]), Math.asin(Math.min(1, Math.sin(alpha) / Math.sin(gamma)))];
}

function contactMu(i) {
  const c = state.stance.contacts[i];
  const m = c && c.mu !== undefined && c.mu !== null ? c.mu : state.stance.mu;
  return typeof m === "number" ? m : 0.5;
}

function draw() {
  const svg = $("plot");
  svg.textContent = "";
  hideTooltip();
  const region = state.region;
  const block = mainBlock(region);
  const contacts = (state.stance && Array.isArray(state.stance.contacts) ? state.stance.contacts : [])
    .filter((c) => Array.isArray(c.position) && c.position.length === 3 && c.position.every(Number.isFinite));
  const proj = contacts.map((c) => [c.position[0], c.position[1]]);
  const support = region && region.stance && Array.isArray(region.stance.support_polygon) ? region.stance.support_polygon : [];
  const unbounded = region && region.status === "unbounded";
  let diameter = region && region.stance && region.stance.diameter;
  if (!(diameter > 0)) {
    const xs = proj.map((p) => p[0]), ys = proj.map((p) => p[1]);
    diameter = xs.length ? Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys), 1e-3) : 1;
  }
  const pts = proj.concat(support);
  if (block && !unbounded) pts.push(...block.polygon);
  const band = region && region.band;
  if (band && band.upper && Array.isArray(band.upper.polygon) && !unbounded) pts.push(...band.upper.polygon);
  state.view = makeView(pts, unbounded, diameter);
  const v = state.view;

  // grid and axes in metres
  const grid = el("g", { id: "grid" }, svg);
  const step = niceStep(Math.max(v.x1 - v.x0, v.y1 - v.y0));
  for (let x = Math.ceil(v.x0 / step) * step; x <= v.x1; x += step) {
    el("line", { x1: v.sx(x), x2: v.sx(x), y1: 0, y2: H, stroke: "#eee" }, grid);
    el("text", { x: v.sx(x) + 2, y: H - 4, fill: "#888" }, grid).textContent = fmt(Math.abs(x) < step / 1e6 ? 0 : x, 3);
  }
  for (let y = Math.ceil(v.y0 / step) * step; y <= v.y1; y += step) {
    el("line", { x1: 0, x2: W, y1: v.sy(y), y2: v.sy(y), stroke: "#eee" }, grid);
    el("text", { x: 2, y: v.sy(y) - 2, fill: "#888" }, grid).textContent = fmt(Math.abs(y) < step / 1e6 ? 0 : y, 3);
  }
  el("text", { x: W - 60, y: H - 16, fill: "#888" }, grid).textContent = "x, y in m";

  // projected friction cones (under everything else)
  const cones = el("g", { id: "cones" }, svg);
  const r = 0.3 * diameter;
  contacts.forEach((c, i) => {
    if (!Array.isArray(c.normal) || c.normal.length !== 3) return;
    const cone = projectedCone(c.normal, contactMu(i));
    const [x, y] = proj[i];
    if (cone === undefined) return;
    if (cone === null) {
      el("circle", { cx: v.sx(x), cy: v.sy(y), r: r * v.k, fill: "none", stroke: "#9467bd", "stroke-dasharray": "2 3",
        "stroke-width": 0.8, class: "cone whole-plane", "data-contact": i + 1 }, cones);
    } else {
      const [cen, half] = cone;
      const a0 = cen - half, a1 = cen + half;
      const p0 = [x + r * Math.cos(a0), y + r * Math.sin(a0)], p1 = [x + r * Math.cos(a1), y + r * Math.sin(a1)];
      const d = `M${v.sx(x)},${v.sy(y)}L${v.sx(p0[0])},${v.sy(p0[1])}A${r * v.k},${r * v.k} 0 0 0 ${v.sx(p1[0])},${v.sy(p1[1])}Z`;
      el("path", { d, fill: "#9467bd", "fill-opacity": 0.18, stroke: "#9467bd", "stroke-width": 0.6, class: "cone sector", "data-contact": i + 1 }, cones);
    }
  });

  if (block && block.outer_polygon && block.outer_polygon.length >= 3) {
    el("path", { id: "outer-path", d: pathD(block.outer_polygon, true), fill: "none", stroke: "#bbb", "stroke-width": 0.8 }, svg);
  }
  if (block && block.polygon.length >= 3) {
    el("path", { id: "region-path", d: pathD(block.polygon, true), fill: "#9ecae1", "fill-opacity": 0.8, stroke: "none",
      "data-method": block === region.socp ? "socp" : "analytic", "data-area": block.area }, svg);
  } else if (block && block.polygon.length) {
    el("path", { id: "region-path", d: pathD(block.polygon.concat([block.polygon[0]]), false), fill: "none", stroke: "#9ecae1",
      "stroke-width": 6, "stroke-linecap": "round", "data-method": "socp", "data-area": 0 }, svg);
  }
  if (support.length) {
    el("path", { id: "support-polygon", d: pathD(support, support.length > 2), fill: "none", stroke: "#000", "stroke-dasharray": "6 4", "stroke-width": 1 }, svg);
  }

  // boundary pieces coloured by type, with wide invisible strokes for hovering
  const typesSeen = new Set();
  if (block && Array.isArray(block.boundary)) {
    const g = el("g", { id: "boundary" }, svg);
    const hits = el("g", { id: "boundary-hits" }, svg);
    block.boundary.forEach((piece, i) => {
      if (!Array.isArray(piece.points) || piece.points.length < 2) return;
      const t = String(piece.type);
      typesSeen.add(t);
      const thin = t === "clip" || t === "null";
      el("path", { d: pathD(piece.points, false), fill: "none", stroke: TYPE_COLOURS[t] || TYPE_COLOURS.null,
        "stroke-width": thin ? 1.5 : 4, "stroke-linecap": "butt", class: "boundary", "data-type": t, "data-index": i,
        "data-exact": piece.exact ? "true" : "false" }, g);
      const hit = el("path", { d: pathD(piece.points, false), fill: "none", stroke: "transparent", "stroke-width": 14,
        class: "boundary-hit", "data-type": t, "data-index": i, "pointer-events": "stroke" }, hits);
      hit.addEventListener("mousemove", (ev) => showPieceTooltip(ev, piece));
      hit.addEventListener("mouseleave", hideTooltip);
    });
  }
  // the analytic boundary, overlaid
  const ana = region && region.analytic;
  if (ana && block === region.socp && Array.isArray(ana.polygon) && ana.polygon.length >= 2) {
    el("path", { id: "analytic-path", d: pathD(ana.polygon, true), fill: "none", stroke: "#d62728", "stroke-width": 1.2,
      "stroke-dasharray": "5 3", "pointer-events": "none" }, svg);
  }
  drawBand(svg, band);

  // contacts and projected normals
  const cg = el("g", { id: "contacts" }, svg);
  contacts.forEach((c, i) => {
    const [x, y] = proj[i];
    if (Array.isArray(c.normal) && c.normal.length === 3) {
      const len = Math.hypot(...c.normal);
      if (len > 0 && Math.hypot(c.normal[0], c.normal[1]) / len > 1e-9) {
        const ex = x + r * c.normal[0] / len, ey = y + r * c.normal[1] / len;
        el("line", { x1: v.sx(x), y1: v.sy(y), x2: v.sx(ex), y2: v.sy(ey), stroke: "#9467bd", "stroke-width": 1.5, class: "normal" }, cg);
        const ang = Math.atan2(v.sy(ey) - v.sy(y), v.sx(ex) - v.sx(x));
        const hx = v.sx(ex), hy = v.sy(ey), s = 7;
        el("path", { d: `M${hx},${hy}L${hx - s * Math.cos(ang - 0.4)},${hy - s * Math.sin(ang - 0.4)}L${hx - s * Math.cos(ang + 0.4)},${hy - s * Math.sin(ang + 0.4)}Z`, fill: "#9467bd" }, cg);
      }
    }
    el("circle", { cx: v.sx(x), cy: v.sy(y), r: 4, fill: "#000", class: "contact", "data-contact": i + 1 }, cg);
    el("text", { x: v.sx(x) + 6, y: v.sy(y) - 6 }, cg).textContent = `x${i + 1}`;
  });

  if (region && region.status === "empty") {
    el("text", { id: "empty-note", x: W / 2, y: 28, "text-anchor": "middle", fill: "#a00", style: "font-size:16px" }, svg).textContent = "empty: no COM balances";
  } else if (unbounded) {
    el("text", { x: W / 2, y: 20, "text-anchor": "middle", fill: "#555" }, svg).textContent = "unbounded: drawn clipped to the view";
  }
  el("g", { id: "rays-layer" }, svg);
  el("g", { id: "com-layer" }, svg);
  renderLegend(typesSeen, block, ana);
  drawCom();
  drawRays();
}

function drawCom() {
  const layer = $("com-layer");
  if (!layer) return;
  layer.textContent = "";
  if (!state.com || !state.view) return;
  const v = state.view, { x, y, answer } = state.com;
  const holds = !!answer.holds;
  if (typeof answer.margin === "number" && answer.margin !== 0 && isFinite(answer.margin)) {
    el("circle", { id: "com-margin", cx: v.sx(x), cy: v.sy(y), r: Math.abs(answer.margin) * v.k, fill: "none",
      stroke: "#e377c2", "stroke-dasharray": "4 3" }, layer);
  }
  el("circle", { id: "com-marker", cx: v.sx(x), cy: v.sy(y), r: 6, fill: holds ? "#e377c2" : "#fff", stroke: holds ? "#8a2468" : "#b00",
    "stroke-width": 2, "data-holds": holds ? "true" : "false", "pointer-events": "none" }, layer);
}

function legendItem(ul, html, swatchStyle, cls, type) {
  const li = document.createElement("li");
  if (type !== undefined) li.dataset.type = type;
  const sw = document.createElement("span");
  sw.className = "swatch" + (cls ? " " + cls : "");
  sw.setAttribute("style", swatchStyle);
  li.appendChild(sw);
  li.appendChild(document.createTextNode(html));
  ul.appendChild(li);
}

function renderLegend(typesSeen, block, ana) {
  const ul = $("legend");
  ul.textContent = "";
  if (block && block.polygon && block.polygon.length) legendItem(ul, "R\u0303 (SOCP)", "background:#9ecae1", "fill");
  if (state.region && state.region.stance) legendItem(ul, "support polygon", "border-top-color:#000", "dashed");
  for (const t of TYPE_ORDER) if (typesSeen.has(t)) legendItem(ul, TYPE_LABELS[t], `border-top-color:${TYPE_COLOURS[t]}`, "", t);
  if (ana && Array.isArray(ana.polygon)) legendItem(ul, "analytic boundary", "border-top-color:#d62728", "dashed");
  const band = state.region && state.region.band;
  if (band) {
    const [lo, hi] = band.mu_scale;
    legendItem(ul, `R\u0303 for \u03bc \u00d7 ${fmt(lo, 4)} (\u03bc \u2212 \u03c3)`, `border-top-color:${BAND_COLOUR}`, "dashed", "band-lower");
    legendItem(ul, `R\u0303 for \u03bc \u00d7 ${fmt(hi, 4)} (\u03bc + \u03c3)`, `border-top-color:${BAND_COLOUR}`, "", "band-upper");
  }
  if (state.stance && state.stance.contacts && state.stance.contacts.length) legendItem(ul, "projected friction cone (dotted circle: whole plane)", "background:rgba(148,103,189,.25)", "fill");
}

function summarise() {
  const region = state.region;
  const block = mainBlock(region);
  $("status").textContent = region.status + (region.dimension !== null && region.dimension !== undefined ? ` (dimension ${region.dimension})` : "");
  const area = $("area");
  if (region.status === "empty") area.textContent = "0";
  else if (block && typeof block.area === "number") area.textContent = region.status === "unbounded" ? "unbounded" : fmt(block.area, 6);
  else area.textContent = "\u2013";
  area.dataset.value = block && typeof block.area === "number" ? block.area : 0;
  $("bound").textContent = block && typeof block.hausdorff_bound === "number" ? fmt(block.hausdorff_bound, 3) : "\u2013";
  $("solves").textContent = region.socp && typeof region.socp.solves === "number" ? String(region.socp.solves) : "\u2013";
  const verdict = $("verdict");
  const cc = region.crosscheck, ana = region.analytic;
  delete verdict.dataset.agree;
  if (cc && typeof cc.agree === "boolean") {
    verdict.dataset.agree = String(cc.agree);
    verdict.textContent = `${cc.agree ? "agree" : "DISAGREE"} \u00b7 Hausdorff ${fmt(cc.hausdorff, 3)} m \u00b7 area difference ${cc.area_relative_difference == null ? "undefined" : `${fmt(100 * cc.area_relative_difference, 3)} %`} \u00b7 labels ${cc.labels_agree ? "agree" : "differ"}`;
  } else if (ana && ana.status === "not_applicable") {
    verdict.textContent = `no cross-check: analytic method not applicable (${ana.reason || "no reason given"})`;
  } else if (ana && ana.status) {
    verdict.textContent = `no cross-check (analytic: ${ana.status})`;
  } else {
    verdict.textContent = "no cross-check";
  }
}

// ------------------------------------------------------------------ hover
function nearestVertex(x, y) {
  const block = mainBlock(state.region);
  if (!block || !Array.isArray(block.vertices)) return null;
  let best = null, bd = Infinity;
  for (const vtx of block.vertices) {
    const d = Math.hypot(vtx.point[0] - x, vtx.point[1] - y);
    if (d < bd) { bd = d; best = vtx; }
  }
  return best;
}

function showPieceTooltip(ev, piece) {
  const tip = $("tooltip");
  const svg = $("plot");
  const rect = svg.getBoundingClientRect();
  const px = (ev.clientX - rect.left) * (W / rect.width), py = (ev.clientY - rect.top) * (H / rect.height);
  const x = state.view.wx(px), y = state.view.wy(py);
  const t = String(piece.type);
  const lines = [`${TYPE_LABELS[t] || "type " + t}${piece.exact ? " (exact edge)" : " (sampled)"}`];
  lines.push(`contact states: ${Array.isArray(piece.contact_states) ? piece.contact_states.map((s, i) => `x${i + 1} ${s}`).join(", ") : "\u2013 (mixed)"}`);
  const vtx = nearestVertex(x, y);
  if (vtx) {
    lines.push(`nearest vertex (${fmt(vtx.point[0], 4)}, ${fmt(vtx.point[1], 4)}) m, type ${vtx.type === null ? "\u2013" : vtx.type}`);
    (vtx.forces || []).forEach((f, i) => {
      lines.push(`  f${i + 1} = (${f.map((c) => fmt(c, 3)).join(", ")}) ${vtx.contact_states ? vtx.contact_states[i] : ""}`);
    });
  }
  tip.textContent = lines.join("\n");
  tip.dataset.type = t;
  tip.hidden = false;
  const wrap = $("plot-wrap").getBoundingClientRect();
  tip.style.left = `${Math.min(ev.clientX - wrap.left + 14, wrap.width - 200)}px`;
  tip.style.top = `${ev.clientY - wrap.top + 14}px`;
}

function hideTooltip() {
  const tip = $("tooltip");
  tip.hidden = true;
  delete tip.dataset.type;
}

// ------------------------------------------------------------------ wiring
function loadExample(key) {
  const ex = EXAMPLES[key];
  state.stance = clone(ex.stance);
  state.region = null;
  state.com = null;
  stanceChanged({ table: true });
}

function init() {
  const sel = $("examples");
  for (const [key, ex] of Object.entries(EXAMPLES)) {
    const o = document.createElement("option");
    o.value = key;
    o.textContent = ex.label;
    sel.appendChild(o);
  }
  sel.addEventListener("change", () => loadExample(sel.value));
  $("mu-slider").addEventListener("input", (ev) => {
    const mu = Number(ev.target.value);
    state.stance.mu = mu;
    (state.stance.contacts || []).forEach((c) => delete c.mu);
    $("mu-value").textContent = fmt(mu, 4);
    stanceChanged({ table: true, delay: 120 });  // debounced: recompute once the slider rests
  });
  $("stance-json").addEventListener("input", (ev) => {
    let parsed;
    try { parsed = JSON.parse(ev.target.value); } catch (e) {
      $("json-error").textContent = `JSON: ${e.message}`;
      $("json-error").hidden = false;
      return;
    }
    if (!parsed || typeof parsed !== "object" || Array.isArray(parsed)) {
      $("json-error").textContent = "JSON: the stance must be an object with \"contacts\"";
      $("json-error").hidden = false;
      return;
    }
    delete parsed.method;
    state.stance = parsed;
    stanceChanged({ table: true, json: false, delay: 300 });
  });
  $("add-contact").addEventListener("click", () => {
    const cs = state.stance.contacts || (state.stance.contacts = []);
    const last = cs.length ? cs[cs.length - 1].position : [0, 0, 0];
    cs.push({ position: [last[0] + 0.1, last[1], last[2]], normal: [0, 0, 1] });
    stanceChanged({ table: true });
  });
  $("compute").addEventListener("click", () => computeRegion());
  $("plot").addEventListener("click", (ev) => {
    if (!state.view || !state.region) return;
    const rect = ev.currentTarget.getBoundingClientRect();
    const px = (ev.clientX - rect.left) * (W / rect.width), py = (ev.clientY - rect.top) * (H / rect.height);
    const x = state.view.wx(px), y = state.view.wy(py);
    if ($("mode").value === "rays") queryRays([x, y]); else queryEquilibrium(x, y);
  });
  $("band-enable").addEventListener("change", () => schedule(0));
  $("band-sigma").addEventListener("change", () => { if ($("band-enable").checked) schedule(0); });
  $("mode").addEventListener("change", () => {
    const rays = $("mode").value === "rays";
    document.body.dataset.mode = rays ? "rays" : "equilibrium";
    if (rays) queryRays(state.rayOrigin); else { state.rays = null; renderRays(); drawRays(); }
  });
  $("ray-step").addEventListener("change", () => { if ($("mode").value === "rays") queryRays(state.rayOrigin); });
  sel.value = "paper";
  loadExample("paper");
}

// ------------------------------------------------------------------ the mu band and rays (section V, Fig. 3(c))
function bandOption() {
  if (!$("band-enable").checked) return {};
  return { mu_band: Number($("band-sigma").value) };
}

// The boundaries for mu (1 - sigma) dashed and mu (1 + sigma) solid, as in Fig. 3(c) of the paper.
function drawBand(svg, band) {
  if (!band) return;
  for (const [name, dash] of [["lower", "6 4"], ["upper", null]]) {
    const poly = band[name] && band[name].polygon;
    if (!Array.isArray(poly) || poly.length < 2) continue;
    el("path", { id: `band-${name}`, d: pathD(poly, poly.length > 2), fill: "none", stroke: BAND_COLOUR, "stroke-width": 1.5,
      "stroke-dasharray": dash, "pointer-events": "none", "data-mu-scale": band.mu_scale[name === "lower" ? 0 : 1] }, svg);
  }
}

async function queryRays(origin) {
  const seq = ++state.raySeq;
  state.rayOrigin = origin;
  const out = $("rays-result");
  out.dataset.state = "pending";
  out.textContent = "computing rays\u2026";
  const st = state.stance || {};
  const body = Object.assign({ stance: { contacts: st.contacts, mu: st.mu, weight: st.weight } }, bandOption(),
    { step: Number($("ray-step").value) }, origin ? { origin } : {});
  if (body.stance.mu === undefined) delete body.stance.mu;
  if (body.stance.weight === undefined) delete body.stance.weight;
  const res = await postJSON("/v1/rays", body);
  if (seq !== state.raySeq) return;
  if (!res.ok) {
    state.rays = null;
    showProblem(res.status, res.data);
    out.textContent = "ray query failed";
    out.dataset.state = "error";
  } else {
    state.rays = res.data;
    const d = res.data, [ox, oy] = d.origin;
    out.textContent = d.origin_holds
      ? `${d.rays.length} rays from (${fmt(ox, 4)}, ${fmt(oy, 4)}) m, one conic solve each (${d.solves} solves)`
      : `the origin (${fmt(ox, 4)}, ${fmt(oy, 4)}) m does not balance: no rays`;
    out.dataset.state = "ready";
    out.dataset.holds = String(d.origin_holds);
  }
  renderRays();
  drawRays();
}

// Each ray from the origin to its critical point, marked by boundary type (dotted to the edge if unbounded).
function drawRays() {
  const layer = $("rays-layer");
  if (!layer) return;
  layer.textContent = "";
  const d = state.rays;
  if (!d || !state.view) return;
  const v = state.view, [ox, oy] = d.origin;
  const far = 4 * Math.max(v.x1 - v.x0, v.y1 - v.y0);
  d.rays.forEach((r, i) => {
    const end = r.point || [ox + far * r.direction[0], oy + far * r.direction[1]];
    el("line", { x1: v.sx(ox), y1: v.sy(oy), x2: v.sx(end[0]), y2: v.sy(end[1]), stroke: "#999", "stroke-width": 0.8,
      "stroke-dasharray": r.point ? null : "2 3", class: "ray", "data-index": i, "pointer-events": "none" }, layer);
    if (!r.point) return;
    const t = String(r.type), x = v.sx(end[0]), y = v.sy(end[1]), s = 4;
    const mark = el("path", { d: `M${x - s},${y - s}L${x + s},${y + s}M${x - s},${y + s}L${x + s},${y - s}`,
      stroke: TYPE_COLOURS[t] || TYPE_COLOURS.null, "stroke-width": 2.2, class: "critical", "data-type": t,
      "data-angle": r.angle, "data-distance": r.distance, "data-x": end[0], "data-y": end[1] }, layer);
    const states = (r.contact_states || []).map((c, j) => `x${j + 1} ${c}`).join(", ");
    el("title", {}, mark).textContent = `${fmt(r.angle, 6)}\u00b0: ${fmt(r.distance, 5)} m, type ${r.type === null ? "\u2013" : r.type} (${states})`;
  });
  el("path", { id: "ray-origin", d: `M${v.sx(ox) - 6},${v.sy(oy)}h12M${v.sx(ox)},${v.sy(oy) - 6}v12`, stroke: "#000",
    "stroke-width": 1.5, "data-holds": String(d.origin_holds), "pointer-events": "none" }, layer);
}

function renderRays() {
  const table = $("rays-table"), tbody = table.querySelector("tbody");
  tbody.textContent = "";
  const d = state.rays;
  table.hidden = !d || !d.rays.length;
  if (!d) return;
  const band = !!d.band;
  table.querySelectorAll(".band-col").forEach((th) => { th.hidden = !band; });
  const m = (x) => (typeof x === "number" ? x.toFixed(6) : "\u2013");
  for (const r of d.rays) {
    const tr = document.createElement("tr");
    tr.dataset.type = String(r.type);
    const cells = [fmt(r.angle, 6), r.status === "bounded" ? m(r.distance) : "unbounded", r.type === null ? "\u2013" : String(r.type)];
    if (band) cells.push(m(r.distance_lower), m(r.distance_upper));
    for (const c of cells) { const td = document.createElement("td"); td.textContent = c; tr.appendChild(td); }
    tbody.appendChild(tr);
  }
}

// For tests and the console: world <-> page coordinates of the drawing.
window.stanceRegion = {
  state,
  toPage(x, y) {
    const rect = $("plot").getBoundingClientRect();
    return [rect.left + state.view.sx(x) * rect.width / W, rect.top + state.view.sy(y) * rect.height / H];
  },
};

document.addEventListener("DOMContentLoaded", init);
