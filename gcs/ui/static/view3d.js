// report.html's 3-D view: trajectories and obstacles on a canvas, orthographic, our own few lines.
"use strict";
(function () {
  const data = JSON.parse(document.getElementById("data3d").textContent);
  const canvas = document.getElementById("view3d");
  const ctx = canvas.getContext("2d");
  // the runs' colours; red is the barrier rings' alone
  const COLORS = ["#1e88e5", "#43a047", "#fb8c00", "#8e24aa", "#00897b", "#6d4c41", "#3949ab", "#c0ca33"];
  const runs = Object.keys(data.runs);
  const shown = new Set(runs);
  let azimuth = -0.7, elevation = 0.45, zoom = 1;
  const all = [];
  for (const r of runs) for (const v of data.runs[r].vehicles) for (const p of v) if (p[0] !== null) all.push(p);
  for (const o of data.obstacles) { all.push(o.center.map(c => c - o.barrier)); all.push(o.center.map(c => c + o.barrier)); }
  const lo = [0, 1, 2].map(a => Math.min(...all.map(p => p[a])));
  const hi = [0, 1, 2].map(a => Math.max(...all.map(p => p[a])));
  const mid = lo.map((l, a) => (l + hi[a]) / 2);
  const span = Math.max(...hi.map((h, a) => h - lo[a]), 1);

  function project(p) {  // east, north, up -> screen x, y and depth
    const x = p[0] - mid[0], y = p[1] - mid[1], z = p[2] - mid[2];
    const ca = Math.cos(azimuth), sa = Math.sin(azimuth), ce = Math.cos(elevation), se = Math.sin(elevation);
    const u = ca * x - sa * y, w = sa * x + ca * y;  // w: into the screen before the tilt
    const v = ce * z - se * w, depth = se * z + ce * w;
    const s = zoom * 0.85 * Math.min(canvas.width, canvas.height) / span;
    return [canvas.width / 2 + u * s, canvas.height / 2 - v * s, depth, s];
  }

  function line(points, color, dash, width) {
    ctx.beginPath(); ctx.setLineDash(dash || []); ctx.strokeStyle = color; ctx.lineWidth = width || 1.4;
    let pen = false;
    for (const p of points) {
      if (p[0] === null) { pen = false; continue; }
      const [x, y] = project(p);
      if (pen) ctx.lineTo(x, y); else ctx.moveTo(x, y);
      pen = true;
    }
    ctx.stroke(); ctx.setLineDash([]);
  }

  function draw() {
    canvas.width = canvas.clientWidth; canvas.height = canvas.clientHeight;
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const axis = span / 6;
    for (const [d, name] of [[[axis, 0, 0], "E"], [[0, axis, 0], "N"], [[0, 0, axis], "U"]]) {
      const o = [lo[0], lo[1], lo[2]], e = o.map((c, a) => c + d[a]);
      line([o, e], "#888"); const [x, y] = project(e); ctx.fillStyle = "#555"; ctx.fillText(name, x + 3, y);
    }
    const obstacles = data.obstacles.map(o => ({ o, p: project(o.center) })).sort((a, b) => b.p[2] - a.p[2]);
    for (const { o, p } of obstacles) {
      const [x, y, , s] = p;
      const g = ctx.createRadialGradient(x - o.radius * s * 0.3, y - o.radius * s * 0.3, 1, x, y, o.radius * s);
      g.addColorStop(0, "rgba(220,225,230,0.75)"); g.addColorStop(1, "rgba(96,125,139,0.75)");
      ctx.beginPath(); ctx.arc(x, y, o.radius * s, 0, 2 * Math.PI); ctx.fillStyle = g; ctx.fill();
      ctx.beginPath(); ctx.setLineDash([4, 3]); ctx.strokeStyle = "#e53935"; ctx.lineWidth = 1;
      ctx.arc(x, y, o.barrier * s, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
    }
    runs.forEach((r, i) => {
      if (!shown.has(r)) return;
      const run = data.runs[r];
      if (i === 0 || !shown.has(runs[0])) line(run.leader, "#000", [5, 4], 1);
      for (const v of run.vehicles) line(v, COLORS[i % COLORS.length]);
    });
  }

  const box = document.getElementById("runs3d");
  runs.forEach((r, i) => {
    const label = document.createElement("label");
    const input = document.createElement("input");
    input.type = "checkbox"; input.checked = true; input.dataset.run = r;
    input.onchange = () => { if (input.checked) shown.add(r); else shown.delete(r); draw(); };
    const swatch = document.createElement("span");
    swatch.className = "swatch"; swatch.style.background = COLORS[i % COLORS.length];
    label.append(input, swatch, r);
    box.appendChild(label);
  });
  let drag = null;
  canvas.addEventListener("mousedown", (e) => { drag = [e.clientX, e.clientY]; });
  window.addEventListener("mouseup", () => { drag = null; });
  canvas.addEventListener("mousemove", (e) => {
    if (!drag) return;
    azimuth += (e.clientX - drag[0]) * 0.01;
    elevation = Math.max(-1.5, Math.min(1.5, elevation + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY]; draw();
  });
  canvas.addEventListener("wheel", (e) => { e.preventDefault(); zoom *= Math.exp(-e.deltaY * 0.001); draw(); }, { passive: false });
  canvas.addEventListener("dblclick", () => { azimuth = -0.7; elevation = 0.45; zoom = 1; draw(); });
  window.addEventListener("resize", draw);
  draw();
})();
