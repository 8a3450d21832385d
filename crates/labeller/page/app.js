// The r2grasp labelling page: one canvas, the dataset's images and their grasp rectangles.
//
// A rectangle is {x, y, w, h, angle_deg, positive} in the image's pixels, in r2grasp's angle
// convention (README, "The angle convention"): y points down, w is the opening edge p0 -> p1,
// h the jaw edge p1 -> p2, angle_deg the screen counter-clockwise direction of p0 -> p1. The
// corners below are grasp_geom::GraspRect::corners, written again in JavaScript.
"use strict";

const $ = (id) => document.getElementById(id);
const canvas = $("canvas");
const ctx = canvas.getContext("2d");

const state = {
  dataset: null,      // GET /api/dataset
  order: [],          // indices into dataset.images, in the list's order
  current: -1,        // index into dataset.images
  image: null,        // the loaded HTMLImageElement
  version: null,      // the labels' version on disk
  grasps: [],         // the rectangles being edited
  dirty: false,
  selected: -1,
  undo: [],
  redo: [],
  newPositive: true,
  drawing: null,      // {phase: "axis" | "jaw", p0, p1, h}
  drag: null,         // {index, start, orig, moved}
  suggestions: null,  // GET /api/suggest/NAME
  suggestion: 0,      // the highlighted suggestion
  handled: new Set(), // suggestions accepted or rejected on this image
  review: null,       // GET /api/review
  reviewByName: new Map(),
  leaveArmed: false,  // a second n/p discards unsaved edits
  view: { scale: 1, ox: 0, oy: 0 },
  loading: null,      // the name being loaded
};

// ---- geometry -------------------------------------------------------------------------------

function axes(g) {
  const t = (g.angle_deg * Math.PI) / 180;
  const s = Math.sin(t), c = Math.cos(t);
  return { u: [c, -s], v: [-s, -c] };
}

function corners(g) {
  const { u, v } = axes(g);
  const hu = [u[0] * g.w / 2, u[1] * g.w / 2];
  const hv = [v[0] * g.h / 2, v[1] * g.h / 2];
  return [
    [g.x - hu[0] - hv[0], g.y - hu[1] - hv[1]],
    [g.x + hu[0] - hv[0], g.y + hu[1] - hv[1]],
    [g.x + hu[0] + hv[0], g.y + hu[1] + hv[1]],
    [g.x - hu[0] + hv[0], g.y - hu[1] + hv[1]],
  ];
}

function contains(g, p) {
  const { u, v } = axes(g);
  const d = [p[0] - g.x, p[1] - g.y];
  const a = d[0] * u[0] + d[1] * u[1];
  const b = d[0] * v[0] + d[1] * v[1];
  return Math.abs(a) <= g.w / 2 && Math.abs(b) <= g.h / 2;
}

// The rectangle whose opening edge runs from p0 to p1, jaw size h, centred on that axis.
function fromAxis(p0, p1, h, positive) {
  const dx = p1[0] - p0[0], dy = p1[1] - p0[1];
  return {
    x: (p0[0] + p1[0]) / 2,
    y: (p0[1] + p1[1]) / 2,
    w: Math.hypot(dx, dy),
    h: Math.max(h, 1),
    angle_deg: normalAngle((Math.atan2(-dy, dx) * 180) / Math.PI),
    positive,
  };
}

// Degrees in [-90, 90): a rectangle turned by 180 degrees is the same rectangle.
function normalAngle(a) {
  let r = ((a + 90) % 180 + 180) % 180 - 90;
  return Math.abs(r) < 1e-12 ? 0 : r;
}

// Twice the distance of p from the line through p0 and p1: the jaw size the pointer sets.
function jawFrom(p0, p1, p) {
  const dx = p1[0] - p0[0], dy = p1[1] - p0[1];
  const len = Math.hypot(dx, dy) || 1;
  return (2 * Math.abs((p[0] - p0[0]) * dy - (p[1] - p0[1]) * dx)) / len;
}

// ---- view -----------------------------------------------------------------------------------

function fitView() {
  const r = canvas.getBoundingClientRect();
  canvas.width = Math.max(1, Math.round(r.width));
  canvas.height = Math.max(1, Math.round(r.height));
  if (!state.image) return;
  const iw = state.image.naturalWidth, ih = state.image.naturalHeight;
  const scale = Math.min(canvas.width / iw, canvas.height / ih);
  state.view = { scale, ox: (canvas.width - iw * scale) / 2, oy: (canvas.height - ih * scale) / 2 };
}

function toImage(ev) {
  const r = canvas.getBoundingClientRect();
  const v = state.view;
  return [(ev.clientX - r.left - v.ox) / v.scale, (ev.clientY - r.top - v.oy) / v.scale];
}

// Viewport coordinates of an image point (for tests driving the page with a pointer).
function imageToClient(x, y) {
  const r = canvas.getBoundingClientRect();
  const v = state.view;
  return [r.left + v.ox + x * v.scale, r.top + v.oy + y * v.scale];
}

// ---- drawing --------------------------------------------------------------------------------

function strokeRect(g, style) {
  const c = corners(g).map(([x, y]) => [state.view.ox + x * state.view.scale, state.view.oy + y * state.view.scale]);
  ctx.save();
  ctx.setLineDash(style.dash || []);
  // Opening edges p0 -> p1 and p3 -> p2, thin; jaw edges p1 -> p2 and p3 -> p0 (where the
  // fingers close), thick.
  ctx.strokeStyle = style.color;
  ctx.lineWidth = style.width || 1.5;
  ctx.beginPath();
  ctx.moveTo(...c[0]); ctx.lineTo(...c[1]);
  ctx.moveTo(...c[3]); ctx.lineTo(...c[2]);
  ctx.stroke();
  ctx.lineWidth = (style.width || 1.5) + 2;
  ctx.strokeStyle = style.jaw || style.color;
  ctx.beginPath();
  ctx.moveTo(...c[1]); ctx.lineTo(...c[2]);
  ctx.moveTo(...c[3]); ctx.lineTo(...c[0]);
  ctx.stroke();
  ctx.restore();
}

function render() {
  ctx.fillStyle = "#2d333b";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  if (!state.image) return;
  const v = state.view;
  ctx.drawImage(state.image, v.ox, v.oy, state.image.naturalWidth * v.scale, state.image.naturalHeight * v.scale);
  const name = currentName();
  const reviewed = state.reviewByName.get(name);
  if (reviewed) {
    reviewed.grasps.forEach((g, i) => strokeRect(g, { color: "#ff9800", dash: i === 0 ? [] : [4, 4], width: i === 0 ? 2 : 1 }));
  }
  if (state.suggestions) {
    state.suggestions.grasps.forEach((g, i) => {
      if (state.handled.has(i)) return;
      const current = i === state.suggestion;
      strokeRect(g, { color: current ? "#e040fb" : "#4dd0e1", dash: [6, 4], width: current ? 2.5 : 1 });
    });
  }
  state.grasps.forEach((g, i) => {
    const sel = i === state.selected;
    strokeRect(g, {
      color: sel ? "#ffeb3b" : g.positive ? "#4caf50" : "#f44336",
      jaw: sel ? "#ffeb3b" : g.positive ? "#1b5e20" : "#b71c1c",
      width: sel ? 2.5 : 1.5,
      dash: g.positive ? [] : [5, 3],
    });
  });
  const d = state.drawing;
  if (d && d.p1) {
    strokeRect(fromAxis(d.p0, d.p1, d.phase === "jaw" ? d.h : 2, state.newPositive), { color: "#ffffff", width: 2 });
  }
}

// ---- the panels -----------------------------------------------------------------------------

function currentName() {
  return state.current >= 0 ? state.dataset.images[state.current].name : null;
}

function fmt(v, d = 1) {
  const t = Number(v).toFixed(d);
  return Number(t) === 0 ? (0).toFixed(d) : t; // no "-0.0"
}

function status(text, kind) {
  const el = $("status");
  el.textContent = text;
  el.className = kind || "";
}

function renderList() {
  const ol = $("images");
  ol.textContent = "";
  state.order.forEach((i) => {
    const img = state.dataset.images[i];
    const li = document.createElement("li");
    li.dataset.name = img.name;
    if (i === state.current) li.className = "current";
    const mark = document.createElement("span");
    mark.className = "mark";
    const r = state.reviewByName.get(img.name);
    if (r && r.missing) {
      mark.textContent = "·";
      mark.title = r.missing;
    } else if (r) {
      mark.textContent = r.correct ? "✓" : "✗";
      mark.classList.add(r.correct ? "good" : "bad");
    }
    li.append(mark, img.name);
    const count = document.createElement("span");
    count.className = "count";
    count.textContent = img.labelled ? "" : " (unlabelled)";
    if (r && r.best_jaccard != null) count.textContent += ` J ${fmt(r.best_jaccard, 2)}`;
    li.append(count);
    li.addEventListener("click", () => go(i));
    ol.append(li);
  });
}

function renderPanel() {
  const ol = $("grasps");
  ol.textContent = "";
  state.grasps.forEach((g, i) => {
    const li = document.createElement("li");
    li.className = (g.positive ? "positive" : "negative") + (i === state.selected ? " selected" : "");
    li.textContent = `${g.positive ? "+" : "−"} (${fmt(g.x)}, ${fmt(g.y)}) ${fmt(g.w)}×${fmt(g.h)} ${fmt(g.angle_deg)}°`;
    li.addEventListener("click", () => { state.selected = i; refresh(); });
    ol.append(li);
  });
  $("dirty").hidden = !state.dirty;
  $("image-name").textContent = currentName() || "";
  const box = $("suggestions-box");
  box.hidden = !state.dataset || !state.dataset.suggestions;
  const sl = $("suggestions");
  sl.textContent = "";
  if (state.suggestions) {
    const s = state.suggestions;
    $("verdict").textContent =
      s.top1_correct == null
        ? "The model's top-1: no positive label to judge it against."
        : `The model's top-1 is ${s.top1_correct ? "correct" : "incorrect"} under the rectangle metric (saved labels).`;
    s.grasps.forEach((g, i) => {
      const li = document.createElement("li");
      li.className = (i === state.suggestion ? "current" : "") + (state.handled.has(i) ? " done" : "");
      li.textContent = `${fmt(g.score, 3)} ${g.correct ? "✓" : "✗"} ${fmt(g.w)}×${fmt(g.h)} ${fmt(g.angle_deg)}°`;
      li.addEventListener("click", () => { state.suggestion = i; refresh(); });
      sl.append(li);
    });
  }
  const rb = $("review-box");
  rb.hidden = !state.review;
  const r = state.reviewByName.get(currentName());
  $("review-verdict").textContent = r
    ? r.missing
      ? `Not judged: ${r.missing}.`
      : `Top-1 ${r.correct ? "correct" : "incorrect"}` +
        (r.best_jaccard != null ? `, Jaccard ${fmt(r.best_jaccard, 2)}` : "") +
        (r.correct_rank ? `; first correct at rank ${r.correct_rank}` : "; none correct in the top 5")
    : "";
  const g = state.grasps[state.selected];
  $("selected-info").textContent = g ? `Selected: ${g.positive ? "positive" : "negative"}, centre (${fmt(g.x)}, ${fmt(g.y)})` : "";
}

function refresh() {
  render();
  renderPanel();
}

// ---- editing --------------------------------------------------------------------------------

function snapshot() {
  return JSON.stringify({ grasps: state.grasps, selected: state.selected });
}

function edit(change) {
  state.undo.push(snapshot());
  if (state.undo.length > 500) state.undo.shift();
  state.redo = [];
  change();
  state.dirty = true;
  state.leaveArmed = false;
  refresh();
}

function restore(from, to) {
  if (!from.length) return;
  to.push(snapshot());
  const s = JSON.parse(from.pop());
  state.grasps = s.grasps;
  state.selected = s.selected;
  state.dirty = true;
  refresh();
}

function withSelected(change) {
  const g = state.grasps[state.selected];
  if (g) edit(() => change(g));
}

// ---- the server -----------------------------------------------------------------------------

async function api(path, options) {
  const r = await fetch(path, options);
  let body = null;
  try { body = await r.json(); } catch (_) { body = null; }
  if (!r.ok) {
    const e = new Error((body && body.error) || `${r.status} ${r.statusText}`);
    e.status = r.status;
    e.body = body;
    throw e;
  }
  return body;
}

function fileUrl(file) {
  return "/files/" + file.split("/").map(encodeURIComponent).join("/");
}

async function go(index) {
  if (index < 0 || index >= state.dataset.images.length) return;
  const img = state.dataset.images[index];
  state.loading = img.name;
  state.current = index;
  state.selected = -1;
  state.drawing = null;
  state.suggestions = null;
  state.handled = new Set();
  state.suggestion = 0;
  renderList();
  status(`Loading ${img.name}…`);
  const picture = new Image();
  const loaded = new Promise((ok, fail) => { picture.onload = ok; picture.onerror = () => fail(new Error(`cannot load ${img.file}`)); });
  picture.src = fileUrl(img.file);
  try {
    const [labels] = await Promise.all([api(`/api/labels/${encodeURIComponent(img.name)}`), loaded]);
    if (state.loading !== img.name) return;
    state.image = picture;
    state.version = labels.version;
    state.grasps = labels.grasps;
    state.undo = [];
    state.redo = [];
    state.dirty = false;
    state.leaveArmed = false;
    fitView();
    refresh();
    status(`${img.name}: ${labels.grasps.length} rectangles (version ${labels.version})`);
    if (state.dataset.suggestions) loadSuggestions(img.name);
  } catch (e) {
    status(`${img.name}: ${e.message}`, "error");
  }
}

async function loadSuggestions(name) {
  try {
    const s = await api(`/api/suggest/${encodeURIComponent(name)}`);
    if (currentName() !== name) return;
    state.suggestions = s;
    state.suggestion = 0;
    refresh();
  } catch (e) {
    if (currentName() === name) status(`suggestions for ${name}: ${e.message}`, "error");
  }
}

async function loadReview() {
  if (!state.dataset.review) return;
  try {
    state.review = await api("/api/review");
    state.reviewByName = new Map(state.review.images.map((r) => [r.name, r]));
    $("review-summary").textContent = `${state.review.correct}/${state.review.total} correct`;
    if ($("order").value === "review") applyOrder();
  } catch (e) {
    status(`review: ${e.message}`, "error");
  }
}

function applyOrder() {
  const byName = new Map(state.dataset.images.map((img, i) => [img.name, i]));
  if ($("order").value === "review" && state.review) {
    state.order = state.review.images.map((r) => byName.get(r.name)).filter((i) => i !== undefined);
  } else {
    state.order = state.dataset.images.map((_, i) => i);
  }
  renderList();
}

async function save() {
  const name = currentName();
  if (!name) return;
  status(`Saving ${name}…`);
  try {
    const r = await api(`/api/labels/${encodeURIComponent(name)}`, {
      method: "PUT",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ version: state.version, grasps: state.grasps }),
    });
    state.version = r.version;
    state.dirty = false;
    state.dataset.images[state.current].labelled = true;
    refresh();
    renderList();
    status(`Saved ${name} (version ${r.version})`, "ok");
    if (state.dataset.suggestions) loadSuggestions(name);
    loadReview();
  } catch (e) {
    if (e.status === 409) {
      status(`Not saved: ${e.message}. Reload the image (n then p) to see the file on disk; your edits stay on the page until then.`, "error");
    } else {
      status(`Not saved: ${e.message}`, "error");
    }
  }
}

function step(delta) {
  if (state.dirty && !state.leaveArmed) {
    state.leaveArmed = true;
    status("Unsaved changes: press s to save, or the same key again to leave them.", "error");
    return;
  }
  const pos = state.order.indexOf(state.current);
  const next = state.order[Math.min(state.order.length - 1, Math.max(0, pos + delta))];
  if (next !== undefined) go(next);
}

function acceptSuggestion() {
  const s = state.suggestions;
  if (!s || !s.grasps.length) return;
  const i = state.suggestion;
  if (state.handled.has(i)) return;
  const g = s.grasps[i];
  edit(() => {
    state.grasps.push({ x: g.x, y: g.y, w: g.w, h: g.h, angle_deg: normalAngle(g.angle_deg), positive: true });
    state.selected = state.grasps.length - 1;
  });
  state.handled.add(i);
  nextSuggestion();
}

function rejectSuggestion() {
  const s = state.suggestions;
  if (!s || !s.grasps.length) return;
  state.handled.add(state.suggestion);
  nextSuggestion();
}

function nextSuggestion() {
  const n = state.suggestions.grasps.length;
  for (let k = 1; k <= n; k++) {
    const j = (state.suggestion + k) % n;
    if (!state.handled.has(j)) { state.suggestion = j; break; }
  }
  refresh();
}

// ---- input ----------------------------------------------------------------------------------

canvas.addEventListener("mousedown", (ev) => {
  if (ev.button !== 0 || !state.image) return;
  canvas.focus();
  const p = toImage(ev);
  const d = state.drawing;
  if (d && d.phase === "jaw") {
    const g = fromAxis(d.p0, d.p1, d.h, state.newPositive);
    state.drawing = null;
    edit(() => { state.grasps.push(g); state.selected = state.grasps.length - 1; });
    return;
  }
  for (let i = state.grasps.length - 1; i >= 0; i--) {
    if (contains(state.grasps[i], p)) {
      state.selected = i;
      state.drag = { index: i, start: p, orig: { ...state.grasps[i] }, before: snapshot(), moved: false };
      refresh();
      return;
    }
  }
  state.selected = -1;
  state.drawing = { phase: "axis", p0: p, p1: null, h: 0 };
  refresh();
});

canvas.addEventListener("mousemove", (ev) => {
  const p = toImage(ev);
  const d = state.drawing;
  if (d) {
    if (d.phase === "axis") d.p1 = p;
    else d.h = jawFrom(d.p0, d.p1, p);
    render();
  } else if (state.drag) {
    const dr = state.drag;
    const g = state.grasps[dr.index];
    g.x = dr.orig.x + p[0] - dr.start[0];
    g.y = dr.orig.y + p[1] - dr.start[1];
    dr.moved = true;
    render();
  }
});

window.addEventListener("mouseup", (ev) => {
  const d = state.drawing;
  if (d && d.phase === "axis") {
    const p = toImage(ev);
    d.p1 = p;
    if (Math.hypot(p[0] - d.p0[0], p[1] - d.p0[1]) * state.view.scale < 4) {
      state.drawing = null; // a click, not a drag
    } else {
      d.phase = "jaw";
      d.h = Math.max(4, Math.hypot(p[0] - d.p0[0], p[1] - d.p0[1]) / 3);
      status("Move to set the jaw size, click to finish (Esc cancels).");
    }
    refresh();
  } else if (state.drag) {
    const dr = state.drag;
    state.drag = null;
    if (dr.moved) {
      state.undo.push(dr.before);
      state.redo = [];
      state.dirty = true;
    }
    refresh();
  }
});

document.addEventListener("keydown", (ev) => {
  if (ev.target instanceof HTMLSelectElement || ev.target instanceof HTMLInputElement) return;
  const key = ev.key;
  const ctrl = ev.ctrlKey || ev.metaKey;
  const big = ev.shiftKey ? 10 : 1;
  const turn = ev.altKey ? 1 : 5;
  let handled = true;
  if (ctrl && (key === "s" || key === "S")) save();
  else if (ctrl && (key === "z" || key === "Z")) (ev.shiftKey ? restore(state.redo, state.undo) : restore(state.undo, state.redo));
  else if (ctrl) handled = false;
  else if (key === "s") save();
  else if (key === "z") restore(state.undo, state.redo);
  else if (key === "Z") restore(state.redo, state.undo);
  else if (key === "n" || key === "PageDown") step(1);
  else if (key === "p" || key === "PageUp") step(-1);
  else if (key === "Delete" || key === "Backspace") {
    if (state.selected >= 0) edit(() => { state.grasps.splice(state.selected, 1); state.selected = -1; });
  } else if (key === "r") withSelected((g) => { g.angle_deg = normalAngle(g.angle_deg + turn); });
  else if (key === "R") withSelected((g) => { g.angle_deg = normalAngle(g.angle_deg - turn); });
  else if (key === "[") withSelected((g) => { g.h = Math.max(1, g.h - 2); });
  else if (key === "]") withSelected((g) => { g.h += 2; });
  else if (key === ",") withSelected((g) => { g.w = Math.max(1, g.w - 2); });
  else if (key === ".") withSelected((g) => { g.w += 2; });
  else if (key === "ArrowLeft") withSelected((g) => { g.x -= big; });
  else if (key === "ArrowRight") withSelected((g) => { g.x += big; });
  else if (key === "ArrowUp") withSelected((g) => { g.y -= big; });
  else if (key === "ArrowDown") withSelected((g) => { g.y += big; });
  else if (key === "1" || key === "2") {
    const positive = key === "1";
    state.newPositive = positive;
    $("new-kind").value = positive ? "positive" : "negative";
    if (state.selected >= 0) withSelected((g) => { g.positive = positive; });
    else refresh();
  } else if (key === "Tab") {
    if (state.grasps.length) {
      state.selected = (state.selected + (ev.shiftKey ? state.grasps.length - 1 : 1)) % state.grasps.length;
      if (state.selected < 0) state.selected = 0;
      refresh();
    }
  } else if (key === "a") acceptSuggestion();
  else if (key === "x") rejectSuggestion();
  else if (key === "?") $("help").hidden = !$("help").hidden;
  else if (key === "Escape") {
    state.drawing = null;
    state.selected = -1;
    $("help").hidden = true;
    refresh();
  } else handled = false;
  if (handled) ev.preventDefault();
});

$("save").addEventListener("click", save);
$("undo").addEventListener("click", () => restore(state.undo, state.redo));
$("help-button").addEventListener("click", () => { $("help").hidden = !$("help").hidden; });
$("new-kind").addEventListener("change", (ev) => { state.newPositive = ev.target.value === "positive"; canvas.focus(); });
$("order").addEventListener("change", () => { applyOrder(); canvas.focus(); });
window.addEventListener("resize", () => { fitView(); render(); });
window.addEventListener("beforeunload", (ev) => { if (state.dirty) { ev.preventDefault(); ev.returnValue = ""; } });

// ---- start ----------------------------------------------------------------------------------

async function start() {
  try {
    state.dataset = await api("/api/dataset");
  } catch (e) {
    status(`Cannot read the dataset: ${e.message}`, "error");
    return;
  }
  $("dataset-name").textContent = `${state.dataset.dataset} (${state.dataset.format}, ${state.dataset.images.length} images)`;
  $("order").querySelector('option[value="review"]').disabled = !state.dataset.review;
  if (state.dataset.review) $("order").value = "review";
  await loadReview();
  applyOrder();
  const first = state.order.length ? state.order[0] : -1;
  if (first >= 0) await go(first);
  else status("The dataset has no images.", "error");
}

// What tests read and drive (the browser test in crates/labeller/tests/browser.rs).
window.labeller = { state, imageToClient, corners, contains, save, go };

start();
