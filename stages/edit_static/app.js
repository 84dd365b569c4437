// dde-edit's page: the chart's parameter space in SVG (the border's control points to
// drag), the surface in a WebGL view, and the JSON API of stages/edit_server.py.  The
// server does every computation; this page only draws and sends polygons.
import { Viewer } from "./viewer.js";

const NS = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
const svg = $("uv");
// what the browser test reads: ready, updates (finished server round trips), busy, lastError, saved
const dde = (window.dde = { ready: false, updates: 0, busy: false, lastError: null, saved: null });
let chart = null, state = null, polygon = null, viewer = null, view = null;

async function api(path, body) {
  const opts = body === undefined ? {} :
    { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) };
  const r = await fetch(path, opts);
  const j = await r.json();
  if (!r.ok) { const e = new Error(j.error || r.statusText); e.state = j.state; throw e; }
  return j;
}

function status(text, error = false) {
  const s = $("status"); s.textContent = text; s.classList.toggle("error", error);
}

function decode(b64, Type) {
  const bin = atob(b64), bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Type(bytes.buffer);
}

function el(name, attrs, parent) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

const pathOf = (pts, closed) => pts.length ?
  "M" + pts.map((p) => `${p[0]},${-p[1]}`).join("L") + (closed ? "Z" : "") : "";

function edgesPath(uv, faces) {  // every edge of the faces once, as one path
  const seen = new Set(), n = uv.length; let d = "";
  for (const f of faces) for (let j = 0; j < 3; j++) {
    const a = f[j], b = f[(j + 1) % 3], key = Math.min(a, b) * (n + 1e6) + Math.max(a, b);
    if (seen.has(key)) continue; seen.add(key);
    d += `M${uv[a][0]},${-uv[a][1]}L${uv[b][0]},${-uv[b][1]}`;
  }
  return d;
}

function setupView() {  // the viewBox: the chart and some room around it (v up)
  const pts = chart.uv.concat(polygon);
  let lo = [Infinity, Infinity], hi = [-Infinity, -Infinity];
  for (const p of pts) for (let d = 0; d < 2; d++) { lo[d] = Math.min(lo[d], p[d]); hi[d] = Math.max(hi[d], p[d]); }
  const span = Math.max(hi[0] - lo[0], hi[1] - lo[1]), m = 0.25 * span;
  view = { x: lo[0] - m, y: -hi[1] - m, w: hi[0] - lo[0] + 2 * m, h: hi[1] - lo[1] + 2 * m, span };
  svg.setAttribute("viewBox", `${view.x} ${view.y} ${view.w} ${view.h}`);
}

function drawUV() {
  svg.replaceChildren();
  const sw = { "stroke-width": 1, "vector-effect": "non-scaling-stroke" };
  const removed = new Set(state.removed);
  const kept = chart.faces.filter((_, i) => !removed.has(i));
  const crop = el("g", { class: "crop" }, svg);
  for (const i of state.removed) el("path", { d: pathOf(chart.faces[i].map((v) => chart.uv[v]), true) }, crop);
  el("path", { class: "chart", d: edgesPath(chart.uv, kept), ...sw }, svg);
  if (state.band) {
    const uv = chart.uv.concat(state.band.uv);
    el("path", { class: "band", d: edgesPath(uv, state.band.faces), ...sw }, svg);
  }
  el("path", { class: "orig", d: pathOf(chart.original, true), ...sw, "stroke-width": 2 }, svg);
  el("path", { class: "cur", id: "cur", d: pathOf(polygon, true), ...sw, "stroke-width": 2 }, svg);
  const r = 0.006 * view.span;
  const g = el("g", { id: "points" }, svg);
  polygon.forEach((p, i) => el("circle", { class: "pt", cx: p[0], cy: -p[1], r, "data-i": i }, g));
}

function showState(s) {
  state = s; polygon = s.polygon.map((p) => p.slice());
  drawUV();
  $("undo").disabled = !s.can_undo; $("redo").disabled = !s.can_redo;
  if (viewer) {
    const m = s.mesh;
    viewer.setMesh(decode(m.vertices, Float32Array), decode(m.faces, Uint32Array), decode(m.kind, Uint8Array));
  }
}

function describe(s, verb = "updated") {
  if (!s.edited) return (verb === "updated" ? "" : verb + ": ") + "the scan as repaired, border not edited yet";
  const i = s.info, parts = [`${s.seconds.toFixed(2)} s`];
  if (i.new_vertices !== undefined) parts.push(`${i.new_vertices} new vertices`);
  if (i.removed_faces) parts.push(`${i.removed_faces} faces cropped`);
  if (i.border_moved) parts.push(`border moved ${(100 * i.border_moved.median_rel_diag).toFixed(2)} % of the diagonal (median)`);
  return verb + ": " + parts.join(", ");
}

async function run(path, body) {  // one server round trip, the progress indicator on
  if (dde.busy) return;
  dde.busy = true; $("busy").hidden = false; document.body.style.cursor = "progress";
  try {
    const s = await api(path, body);
    if (s.saved) {
      dde.saved = s.saved; showState(s.state);
      status(`saved: ${s.saved.mesh}, ${s.saved.polygon}, ${s.saved.report}` +
             (s.saved.matches_session ? "" : " (note: the replayed mesh differs from the session's)"));
    } else {
      showState(s);
      status(describe(s, path === "/api/undo" ? "undone" : path === "/api/redo" ? "redone" : "updated"));
    }
    dde.lastError = null;
  } catch (e) {
    dde.lastError = e.message;
    if (e.state) showState(e.state);  // the last good state
    status(e.message + " (the last good border is kept)", true);
  } finally {
    dde.busy = false; $("busy").hidden = true; document.body.style.cursor = ""; dde.updates += 1;
  }
}

function toUV(evt) {
  const pt = svg.createSVGPoint(); pt.x = evt.clientX; pt.y = evt.clientY;
  const q = pt.matrixTransform(svg.getScreenCTM().inverse());
  return [q.x, -q.y];
}

function arcWeights(i, reach) {  // falloff along the border from point i: 1 at i, 0 at `reach` away
  const n = polygon.length, len = new Array(n);
  for (let k = 0; k < n; k++) {
    const a = polygon[k], b = polygon[(k + 1) % n]; len[k] = Math.hypot(b[0] - a[0], b[1] - a[1]);
  }
  const total = len.reduce((x, y) => x + y, 0), R = reach * total, w = new Array(n).fill(0);
  w[i] = 1;
  if (R <= 0) return w;
  for (const dir of [1, -1]) {
    let s = 0, k = i;
    for (let step = 1; step < n; step++) {
      s += dir > 0 ? len[k] : len[(k - 1 + n) % n];
      k = (k + dir + n) % n;
      if (s >= R) break;
      const t = s / R; w[k] = Math.max(w[k], 0.5 * (1 + Math.cos(Math.PI * t)));
    }
  }
  return w;
}

function setupEditing() {
  let drag = null;
  svg.addEventListener("pointerdown", (e) => {
    const i = e.target.getAttribute && e.target.getAttribute("data-i");
    if (i === null || e.button !== 0 || dde.busy) return;
    e.preventDefault();
    svg.setPointerCapture(e.pointerId);
    drag = { i: +i, start: toUV(e), P0: polygon.map((p) => p.slice()),
             w: arcWeights(+i, +$("reach").value), moved: false };
  });
  svg.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const q = toUV(e), du = q[0] - drag.start[0], dv = q[1] - drag.start[1];
    drag.moved = true;
    polygon = drag.P0.map((p, k) => [p[0] + drag.w[k] * du, p[1] + drag.w[k] * dv]);
    $("cur").setAttribute("d", pathOf(polygon, true));
    const pts = $("points").children;
    for (let k = 0; k < pts.length; k++) { pts[k].setAttribute("cx", polygon[k][0]); pts[k].setAttribute("cy", -polygon[k][1]); }
  });
  svg.addEventListener("pointerup", () => {
    if (!drag) return;
    const moved = drag.moved; drag = null;
    if (moved) run("/api/edit", { polygon });
  });
  svg.addEventListener("dblclick", (e) => {  // a point on the nearest edge of the border
    if (dde.busy) return;
    const q = toUV(e), n = polygon.length; let best = [Infinity, 0, null];
    for (let k = 0; k < n; k++) {
      const a = polygon[k], b = polygon[(k + 1) % n], ex = b[0] - a[0], ey = b[1] - a[1];
      const t = Math.max(0, Math.min(1, ((q[0] - a[0]) * ex + (q[1] - a[1]) * ey) / (ex * ex + ey * ey || 1)));
      const p = [a[0] + t * ex, a[1] + t * ey], d = Math.hypot(q[0] - p[0], q[1] - p[1]);
      if (d < best[0]) best = [d, k, p];
    }
    if (best[0] > 0.05 * view.span) return;
    polygon.splice(best[1] + 1, 0, best[2]);
    run("/api/edit", { polygon });
  });
  svg.addEventListener("contextmenu", (e) => {
    const i = e.target.getAttribute && e.target.getAttribute("data-i");
    if (i === null) return;
    e.preventDefault();
    if (dde.busy) return;
    if (polygon.length <= 3) { status("a border needs 3 points or more", true); return; }
    polygon.splice(+i, 1);
    run("/api/edit", { polygon });
  });
  $("undo").onclick = () => run("/api/undo", {});
  $("redo").onclick = () => run("/api/redo", {});
  $("offset").onclick = () => run("/api/offset", { distance_mean_edges: parseFloat($("offset-d").value) });
  $("save").onclick = () => run("/api/save", $("out-dir").value ? { output_dir: $("out-dir").value } : {});
  document.addEventListener("keydown", (e) => {
    if (!(e.ctrlKey || e.metaKey) || e.target.tagName === "INPUT") return;
    if (e.key === "z" && !e.shiftKey) { e.preventDefault(); run("/api/undo", {}); }
    if (e.key === "y" || (e.key === "z" && e.shiftKey)) { e.preventDefault(); run("/api/redo", {}); }
  });
}

async function main() {
  try {
    viewer = new Viewer($("gl"));
  } catch (e) {
    viewer = null; $("gl-pane").querySelector("h2").textContent = "Surface (3D): " + e.message;
  }
  chart = await api("/api/chart");
  $("border-id").textContent = chart.border;
  $("title").textContent = `${chart.input}: border ${chart.border} (${chart.original.length} edges, ` +
    `${chart.side === "outer" ? "a scan's edge: outward extends" : "a hole's rim: inward extends"})`;
  const s = await api("/api/state");
  polygon = s.polygon; setupView(); showState(s); setupEditing();
  status(describe(s)); dde.ready = true;
}

main().catch((e) => { status("cannot start: " + e.message, true); dde.lastError = e.message; });
