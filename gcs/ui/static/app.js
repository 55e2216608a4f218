// The operator's page: a WebSocket of snapshots drawn as SVG.  No library, nothing from the network.
"use strict";
const SVGNS = "http://www.w3.org/2000/svg";
const COLORS = ["#1e88e5", "#43a047", "#fb8c00", "#8e24aa", "#e53935", "#00897b", "#6d4c41", "#3949ab"];
const TRAIL = 150;
const token = new URLSearchParams(location.search).get("token");
const withToken = (path) => token ? `${path}${path.includes("?") ? "&" : "?"}token=${encodeURIComponent(token)}` : path;
let scene = null, state = null, view = null, fitted = false;
const trails = new Map();

function el(name, attrs, parent) {
  const e = document.createElementNS(SVGNS, name);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}
const color = (i) => COLORS[i % COLORS.length];
const fmt = (x, d) => (x === null || x === undefined) ? "–" : Number(x).toFixed(d);

function fit() {
  const svg = document.getElementById("top");
  const pts = scene.leader_path.slice();
  for (const o of scene.obstacles) { pts.push([o.center[0] - o.barrier, o.center[1] - o.barrier]);
                                     pts.push([o.center[0] + o.barrier, o.center[1] + o.barrier]); }
  if (state) for (const v of state.vehicles) if (v.pos[0] !== null) pts.push(v.pos);
  const xs = pts.map(p => p[0]), ys = pts.map(p => p[1]);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const w = svg.clientWidth || 600, h = svg.clientHeight || 480;
  view = { cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, s: 0.9 * Math.min(w / Math.max(x1 - x0, 1), h / Math.max(y1 - y0, 1)) };
}

function toScreen(p) {
  const svg = document.getElementById("top");
  const w = svg.clientWidth || 600, h = svg.clientHeight || 480;
  return [w / 2 + (p[0] - view.cx) * view.s, h / 2 - (p[1] - view.cy) * view.s];
}

function drawTop() {
  const svg = document.getElementById("top");
  svg.replaceChildren();
  if (!scene || !view) return;
  const path = scene.leader_path.map(toScreen).map(p => p.join(",")).join(" ");
  el("polyline", { points: path, class: "path" }, svg);
  for (const o of scene.obstacles) {
    const [x, y] = toScreen(o.center);
    el("circle", { cx: x, cy: y, r: o.radius * view.s, class: "obstacle" }, svg);
    el("circle", { cx: x, cy: y, r: o.barrier * view.s, class: "barrier" }, svg);
    el("text", { x: x + 3, y: y + 3, class: "label" }, svg).textContent = o.name;
  }
  if (!state) return;
  if (state.leader) {
    const [lx, ly] = toScreen(state.leader);
    el("rect", { x: lx - 4, y: ly - 4, width: 8, height: 8, class: "leader" }, svg)
      .appendChild(el("title", {})).textContent = "leader's reference";
  }
  state.vehicles.forEach((v, i) => {
    const trail = trails.get(v.id) || [];
    if (trail.length > 1)
      el("polyline", { points: trail.map(toScreen).map(p => p.join(",")).join(" "), class: "trail", stroke: color(i) }, svg);
    if (v.slot[0] !== null) {
      const [sx, sy] = toScreen(v.slot);
      el("circle", { cx: sx, cy: sy, r: 5, class: "slot", stroke: color(i) }, svg);
    }
    if (v.pos[0] === null) return;
    const [x, y] = toScreen(v.pos);
    const g = el("g", { class: "vehicle", "data-id": v.id, "data-x": v.pos[0], "data-y": v.pos[1],
                        transform: `translate(${x},${y}) rotate(${(v.heading || 0) * 180 / Math.PI})` }, svg);
    // a stale link's vehicle is drawn hollow, outlined in its colour: where it was last heard of
    el("path", Object.assign({ d: "M0,-10 L6,7 L0,3 L-6,7 Z", class: v.stale ? "marker stale" : "marker" },
      v.stale ? { fill: "#fff", stroke: color(i), "stroke-width": 1.6, "stroke-dasharray": "2 1.5" }
              : { fill: color(i), stroke: "#000", "stroke-width": 0.7 }), g);
    el("text", { x: x + 9, y: y - 6, class: "label" }, svg).textContent = v.name;
  });
}

function drawSide() {
  const svg = document.getElementById("side");
  svg.replaceChildren();
  if (!scene || !state) return;
  const p0 = scene.leader_path[0], p1 = scene.leader_path[scene.leader_path.length - 1];
  let dx = p1[0] - p0[0], dy = p1[1] - p0[1];
  const len = Math.hypot(dx, dy) || 1; dx /= len; dy /= len;
  const along = (p) => (p[0] - p0[0]) * dx + (p[1] - p0[1]) * dy;
  const pts = scene.leader_path.map(p => [along(p), p[2]]);
  for (const v of state.vehicles) if (v.pos[0] !== null) pts.push([along(v.pos), v.pos[2]]);
  for (const o of scene.obstacles) { pts.push([along(o.center), o.center[2] - o.barrier]); pts.push([along(o.center), o.center[2] + o.barrier]); }
  const xs = pts.map(p => p[0]), zs = pts.map(p => p[1]);
  const [x0, x1, z0, z1] = [Math.min(...xs) - 5, Math.max(...xs) + 5, Math.min(...zs) - 3, Math.max(...zs) + 3];
  const w = svg.clientWidth || 600, h = svg.clientHeight || 170;
  const sx = (x) => (x - x0) / (x1 - x0) * w, sz = (z) => h - (z - z0) / (z1 - z0) * h;
  for (const o of scene.obstacles) {
    const a = along(o.center);
    el("ellipse", { cx: sx(a), cy: sz(o.center[2]), rx: o.radius * w / (x1 - x0), ry: o.radius * h / (z1 - z0), class: "obstacle" }, svg);
    el("ellipse", { cx: sx(a), cy: sz(o.center[2]), rx: o.barrier * w / (x1 - x0), ry: o.barrier * h / (z1 - z0), class: "barrier" }, svg);
  }
  el("polyline", { points: scene.leader_path.map(p => `${sx(along(p))},${sz(p[2])}`).join(" "), class: "path" }, svg);
  state.vehicles.forEach((v, i) => {
    if (v.pos[0] === null) return;
    el("circle", Object.assign({ cx: sx(along(v.pos)), cy: sz(v.pos[2]), r: 4, class: "side-vehicle" },
      v.stale ? { fill: "#fff", stroke: color(i), "stroke-width": 1.6 } : { fill: color(i) }), svg);
  });
}

// Rows are made once per vehicle and updated in place: a button under the pointer stays the same element
// between mousedown and mouseup, so a click on HOLD is never lost to a redraw.
const rows = new Map();

function tableRow(v) {
  const tr = document.createElement("tr");
  tr.dataset.id = v.id;
  for (const cls of ["id", "name", "mode", "armed", "link", "speed", "bank", "n", "barrier", "ido", "relaxed"]) {
    const td = document.createElement("td");
    td.dataset.col = cls;
    tr.appendChild(td);
  }
  const td = document.createElement("td");
  const b = document.createElement("button");
  b.textContent = "HOLD"; b.className = "hold-one"; b.hidden = true;
  b.onclick = () => { if (confirm(`Send ${b.dataset.name} (sysid ${v.id}) to HOLD?`)) command({ vehicle: v.id }); };
  td.appendChild(b);
  tr.appendChild(td);
  return tr;
}

function drawTable() {
  const body = document.querySelector("#vehicles tbody");
  const seen = new Set();
  state.vehicles.forEach((v, i) => {
    let tr = rows.get(v.id);
    if (!tr) { tr = tableRow(v); rows.set(v.id, tr); }
    if (body.children[i] !== tr) body.insertBefore(tr, body.children[i] || null);
    seen.add(v.id);
    tr.classList.toggle("stale", !!v.stale);
    tr.classList.toggle("lost", !!v.lost);
    const cells = [[v.id, ""], [v.name, "name"], [v.mode, "mode"], [v.armed ? "armed" : "disarmed", "armed"],
                   [fmt(v.link_age_s, 2), "link"], [fmt(v.speed, 1), v.stalled ? "stall" : "speed"], [fmt(v.bank_deg, 0), ""],
                   [fmt(v.load_factor, 2), ""], [fmt(v.barrier_m, 1), v.barrier_m !== null && v.barrier_m < 0 ? "hot" : "barrier"],
                   [fmt(v.ido_width, 3), ""], [v.relaxed ?? "–", v.relaxed > 0 ? "hot" : "relaxed"]];
    cells.forEach(([text, cls], j) => {
      const td = tr.children[j];
      if (td.textContent !== String(text)) td.textContent = text;
      if (td.className !== cls) td.className = cls;
    });
    const b = tr.querySelector("button.hold-one");
    b.dataset.name = v.name;
    b.hidden = !(scene.control && state.flying);
  });
  for (const [id, tr] of rows) if (!seen.has(id)) { tr.remove(); rows.delete(id); }
}

function drawEvents(events) {
  const ol = document.getElementById("events");
  ol.replaceChildren(...events.map(t => { const li = document.createElement("li"); li.textContent = t; return li; }));
  ol.scrollTop = ol.scrollHeight;
}

async function command(body) {
  const r = await fetch(withToken("api/hold"), { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
  if (!r.ok) alert((await r.json()).error);
}

async function replayControl(body) {
  await fetch(withToken("api/replay"), { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
}

function setupControls() {
  document.getElementById("title").textContent = `${scene.mission}: ${scene.run}` + (scene.kind === "replay" ? " (replay)" : "");
  const c = document.getElementById("controls");
  c.replaceChildren();
  if (scene.control) {
    const b = document.createElement("button");
    b.id = "hold-all"; b.textContent = "HOLD all";
    b.onclick = () => { if (confirm("Send every vehicle to HOLD and end the flight?")) command({ vehicle: "all" }); };
    c.appendChild(b);
  } else {
    c.textContent = scene.kind === "replay" ? "" : "view only";
  }
  if (scene.kind === "replay") {
    document.getElementById("replay").hidden = false;
    const play = document.getElementById("play");
    play.onclick = () => replayControl({ action: play.textContent === "Pause" ? "pause" : "play" });
    document.getElementById("speed").onchange = (e) => replayControl({ action: "speed", speed: Number(e.target.value) });
    const seek = document.getElementById("seek");
    seek.max = scene.duration_s;
    seek.onchange = () => { trails.clear(); replayControl({ action: "seek", t: Number(seek.value) }); };
  }
}

function onState(msg) {
  const back = state && msg.state.t < state.t;
  state = msg.state;
  if (back) trails.clear();
  for (const v of state.vehicles) {
    if (v.pos[0] === null) continue;
    const t = trails.get(v.id) || [];
    t.push(v.pos); if (t.length > TRAIL) t.shift();
    trails.set(v.id, t);
  }
  if (!fitted) { fit(); fitted = true; }
  document.getElementById("clock").textContent = `t = ${fmt(state.t, 1)} s`;
  const st = document.getElementById("status");
  st.textContent = state.flying ? (scene.kind === "replay" ? "replay" : "flying") : (state.complete === false ? "ended early" : "flight over");
  st.className = "status " + (state.flying ? "live" : "over");
  if (msg.replay) {
    document.getElementById("play").textContent = msg.replay.paused ? "Play" : "Pause";
    document.getElementById("replay-time").textContent = `${fmt(msg.replay.t, 1)} / ${fmt(msg.replay.duration, 1)} s`;
    const seek = document.getElementById("seek");
    if (document.activeElement !== seek) seek.value = msg.replay.t;
    const speed = document.getElementById("speed");
    if (document.activeElement !== speed && Number(speed.value) !== msg.replay.speed) {
      if (![...speed.options].some(o => Number(o.value) === msg.replay.speed)) speed.add(new Option(String(msg.replay.speed)));
      speed.value = [...speed.options].find(o => Number(o.value) === msg.replay.speed).value;
    }
  }
  drawTop(); drawSide(); drawTable();
  if (msg.events) drawEvents(msg.events);
}

function connect() {
  const ws = new WebSocket(withToken(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`));
  ws.onmessage = (e) => {
    const msg = JSON.parse(e.data);
    if (msg.type === "scene") { scene = msg.scene; setupControls(); }
    else if (msg.type === "state") onState(msg);
  };
  ws.onclose = () => {
    const st = document.getElementById("status");
    if (state && !state.flying) return;  // the flight is over and its server gone: nothing to come back to
    st.textContent = "disconnected"; st.className = "status over";
    setTimeout(connect, 1000);
  };
}

function setupPanZoom() {
  const svg = document.getElementById("top");
  let drag = null;
  svg.addEventListener("mousedown", (e) => { drag = [e.clientX, e.clientY]; });
  window.addEventListener("mouseup", () => { drag = null; });
  svg.addEventListener("mousemove", (e) => {
    if (!drag || !view) return;
    view.cx -= (e.clientX - drag[0]) / view.s; view.cy += (e.clientY - drag[1]) / view.s;
    drag = [e.clientX, e.clientY]; drawTop();
  });
  svg.addEventListener("wheel", (e) => {
    if (!view) return;
    e.preventDefault();
    view.s *= Math.exp(-e.deltaY * 0.001); drawTop();
  }, { passive: false });
  svg.addEventListener("dblclick", () => { if (scene) { fit(); drawTop(); } });
}

setupPanZoom();
connect();
