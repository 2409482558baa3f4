"use strict";
// The replay of an mslice plan, drawn on plain canvases from the data embedded in the page.
const errors = [];
window.addEventListener("error", (e) => errors.push(String(e.message)));
const consoleError = console.error.bind(console);
console.error = (...args) => { errors.push(args.map(String).join(" ")); consoleError(...args); };

const D = JSON.parse(document.getElementById("data").textContent);
const TYPES = { f8: Float64Array, f4: Float32Array, i4: Int32Array, u1: Uint8Array };
function unpack(packed) {
  const text = atob(packed.data);
  const bytes = new Uint8Array(text.length);
  for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
  return new TYPES[packed.type](bytes.buffer);
}
const MOTION_COLOURS = {
  print: "#2a9d2a", arc: "#1f77b4", pivot: "#ff7f0e", sweep: "#d62728", overprint: "#9467bd", travel: "#8c8c8c",
  lift: "#e0c000", wait: "#f2b8b8", edge: "#17becf",
};
const motionColour = (code) => MOTION_COLOURS[D.motions[code]] || "#444";

const robots = D.robots.map((r) => {
  const a = {};
  for (const [name, packed] of Object.entries(r.arrays)) a[name] = unpack(packed);
  const runs = [];
  for (let k = 0; k < a.runs.length; k += 3) runs.push([a.runs[k], a.runs[k + 1], a.runs[k + 2]]);
  const robot = { robot: r.robot, colour: r.colour, a, runs, strokes: strokesOf(a), stretches: r.stretches };
  if (r.sim) {
    // The simulated run (mslice simulate): the true base and nozzle, drawn over the plan.
    const s = {};
    for (const [name, packed] of Object.entries(r.sim)) s[name] = unpack(packed);
    robot.sim = { a: s, strokes: strokesOf(s) };
  }
  return robot;
});
const gapT = unpack(D.gap_t);
const gaps = D.gaps.map((g) => ({ pair: g.pair, values: unpack(g.data) }));

function strokesOf(a) {
  // Runs of extruding rows: the walls as the nozzle lays them.
  const strokes = [];
  let start = -1;
  for (let i = 0; i <= a.t.length; i++) {
    const on = i < a.t.length && a.extruding[i] === 1;
    if (on && start < 0) start = i;
    if (!on && start >= 0) {
      strokes.push({ i0: start, i1: i - 1, layer: a.layer[start], t0: a.t[start], t1: a.t[i - 1] });
      start = -1;
    }
  }
  return strokes;
}

const layerCount = Math.max(0, ...robots.flatMap((r) => r.strokes.map((s) => s.layer + 1)));
const layerStart = new Array(layerCount).fill(Infinity);
for (const r of robots) for (const s of r.strokes) layerStart[s.layer] = Math.min(layerStart[s.layer], s.t0);
const runStarts = Array.from(new Set(robots.flatMap((r) => r.runs.map((run) => run[0])))).sort((p, q) => p - q);

// The floor view: millimetres to canvas pixels, y up.
const floorCanvas = document.getElementById("floor");
const fx = floorCanvas.getContext("2d");
// The view frames where the robots go (bases, arms and patterns), within the projected floor.
// D.floor: each projector's image on the floor, four corners each.
const xs = D.floor.flat().map((p) => p[0]), ys = D.floor.flat().map((p) => p[1]);
const spread = D.base_radius + Math.max(D.reach, ...D.dots.map(([dx, dy]) => Math.hypot(dx, dy))) + 20;
function extent(name) {
  let lo = Infinity, hi = -Infinity;
  for (const r of robots) for (const v of r.a[name]) { if (v < lo) lo = v; if (v > hi) hi = v; }
  return [lo, hi];
}
const [bx0, bx1] = extent("x"), [by0, by1] = extent("y");
const box = {
  x0: Math.max(Math.min(...xs), bx0 - spread) - 20, x1: Math.min(Math.max(...xs), bx1 + spread) + 20,
  y0: Math.max(Math.min(...ys), by0 - spread) - 20, y1: Math.min(Math.max(...ys), by1 + spread) + 20,
};
const fitted = Math.min(floorCanvas.width / (box.x1 - box.x0), floorCanvas.height / (box.y1 - box.y0));
let scale = fitted, x0 = box.x0, y0 = box.y0;
const px = (x) => (x - x0) * scale;
const py = (y) => floorCanvas.height - (y - y0) * scale;
const mmx = (u) => u / scale + x0;
const mmy = (v) => (floorCanvas.height - v) / scale + y0;
// The wheel zooms about the pointer; a double click frames the whole floor again.
floorCanvas.addEventListener("wheel", (e) => {
  const rect = floorCanvas.getBoundingClientRect(), u = e.clientX - rect.left, v = e.clientY - rect.top;
  const x = mmx(u), y = mmy(v);
  scale = Math.min(40 * fitted, Math.max(fitted, scale * (e.deltaY < 0 ? 1.25 : 0.8)));
  x0 = x - u / scale; y0 = y - (floorCanvas.height - v) / scale;
  faint.layer = -1; draw(); e.preventDefault();
}, { passive: false });
floorCanvas.addEventListener("dblclick", () => { scale = fitted; x0 = box.x0; y0 = box.y0; faint.layer = -1; draw(); });

function rowAt(a, t) {
  // The last row at or before t (0 before the first).
  let lo = 0, hi = a.t.length - 1;
  if (hi < 0 || t <= a.t[0]) return 0;
  if (t >= a.t[hi]) return hi;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (a.t[mid] <= t) lo = mid; else hi = mid;
  }
  return lo;
}

function stateAt(r, t) {
  const a = r.a, i = rowAt(a, t), j = Math.min(i + 1, a.t.length - 1);
  const span = a.t[j] - a.t[i];
  const f = span > 0 ? Math.min(1, Math.max(0, (t - a.t[i]) / span)) : 0;
  const mix = (v) => v[i] + (v[j] - v[i]) * f;
  return {
    robot: r.robot, t, x: mix(a.x), y: mix(a.y), theta: mix(a.theta), phi: mix(a.phi), nozzle_x: mix(a.nozzle_x),
    nozzle_y: mix(a.nozzle_y), z: mix(a.z), feed: mix(a.feed), speed: mix(a.speed), layer: a.layer[i],
    motion: D.motions[a.motion[i]], extruding: a.extruding[i], row: i,
  };
}

function simulatedAt(sim, t) {
  // The simulated base and nozzle at t, and the worst deviation of the stretch it is in (null where none).
  const a = sim.a, i = rowAt(a, t), j = Math.min(i + 1, a.t.length - 1);
  if (t > a.t[a.t.length - 1]) return null;
  const span = a.t[j] - a.t[i];
  const f = span > 0 ? Math.min(1, Math.max(0, (t - a.t[i]) / span)) : 0;
  const mix = (v) => v[i] + (v[j] - v[i]) * f;
  const deviation = Number.isNaN(a.deviation[i]) ? null : a.deviation[i];
  return { t, x: mix(a.x), y: mix(a.y), theta: mix(a.theta), nozzle_x: mix(a.nozzle_x), nozzle_y: mix(a.nozzle_y),
           deviation, row: i };
}

function currentLayer(t) {
  let layer = 0;
  for (let k = 0; k < layerCount; k++) if (layerStart[k] <= t) layer = k;
  return layer;
}

let T = 0, playing = false, lastFrame = null, drawn = [], shownLayer = 0, firstFrameMs = null;
const faint = { layer: -1, canvas: document.createElement("canvas") };
faint.canvas.width = floorCanvas.width; faint.canvas.height = floorCanvas.height;

function strokePath(ctx, a, s, upTo) {
  ctx.beginPath();
  ctx.moveTo(px(a.nozzle_x[s.i0]), py(a.nozzle_y[s.i0]));
  const last = Math.min(s.i1, upTo.row);
  for (let i = s.i0 + 1; i <= last; i++) ctx.lineTo(px(a.nozzle_x[i]), py(a.nozzle_y[i]));
  if (upTo.row < s.i1 && upTo.row >= s.i0) ctx.lineTo(px(upTo.x), py(upTo.y));
  ctx.stroke();
}

function drawFaint(layer) {
  // Layers below the current one that were finished before it began, drawn once per layer.
  const ctx = faint.canvas.getContext("2d");
  ctx.clearRect(0, 0, faint.canvas.width, faint.canvas.height);
  ctx.strokeStyle = "#c8c8c8"; ctx.lineWidth = 1;
  const begun = layerStart[layer] ?? Infinity;
  for (const r of robots) for (const s of r.strokes) {
    if (s.layer < layer && s.t1 <= begun) strokePath(ctx, r.a, s, { row: s.i1 });
  }
  faint.layer = layer;
}

function drawFloor() {
  const ctx = fx;
  ctx.clearRect(0, 0, floorCanvas.width, floorCanvas.height);
  ctx.fillStyle = "#f4f4ee";
  ctx.beginPath();
  for (const image of D.floor) {
    image.forEach((p, k) => (k ? ctx.lineTo(px(p[0]), py(p[1])) : ctx.moveTo(px(p[0]), py(p[1]))));
    ctx.closePath();
  }
  ctx.fill("nonzero");
  ctx.strokeStyle = "#bbb"; ctx.stroke();
  if (D.floor.length > 1) {
    ctx.fillStyle = "#999";
    D.floor.forEach((image, k) => {
      const cx = image.reduce((a, p) => a + p[0], 0) / image.length, cy = image.reduce((a, p) => a + p[1], 0) / image.length;
      ctx.fillText("projector " + (k + 1), px(cx) - 28, py(cy));
    });
  }
  const layer = currentLayer(T);
  shownLayer = layer;
  if (faint.layer !== layer) drawFaint(layer);
  ctx.drawImage(faint.canvas, 0, 0);
  const begun = layerStart[layer] ?? Infinity;
  for (const r of robots) {
    const now = stateAt(r, T);
    const tip = { row: now.row, x: now.nozzle_x, y: now.nozzle_y };
    for (const s of r.strokes) {
      if (s.t0 > T) continue;
      if (s.layer < layer && s.t1 <= begun) continue;
      ctx.strokeStyle = s.layer === layer ? r.colour : "#c8c8c8";
      ctx.lineWidth = s.layer === layer ? 2 : 1;
      strokePath(ctx, r.a, s, tip);
    }
  }
  ctx.setLineDash([4, 3]); ctx.strokeStyle = "#222"; ctx.lineWidth = 1;
  for (const r of robots) {
    if (!r.sim) continue;
    const now = simulatedAt(r.sim, T);
    const tip = now ? { row: now.row, x: now.nozzle_x, y: now.nozzle_y } : { row: r.sim.a.t.length - 1 };
    for (const s of r.sim.strokes) if (s.t0 <= T && s.layer === layer) strokePath(ctx, r.sim.a, s, tip);
  }
  ctx.setLineDash([]);
  ctx.strokeStyle = "#000"; ctx.lineWidth = 1.5;
  for (const j of D.junctions) {
    if (j.layer !== layer) continue;
    const u = px(j.at[0]), v = py(j.at[1]);
    ctx.beginPath(); ctx.moveTo(u - 5, v - 5); ctx.lineTo(u + 5, v + 5); ctx.moveTo(u - 5, v + 5); ctx.lineTo(u + 5, v - 5);
    ctx.stroke();
  }
  drawHandOvers(ctx, layer);
  drawn = robots.map((r) => drawRobot(ctx, r, stateAt(r, T)));
  drawFindings(ctx);
}

// Where each robot's pattern passed from one projector to the next, so far in the layer shown: a square at the base.
function drawHandOvers(ctx, layer) {
  ctx.lineWidth = 1.5;
  for (const h of D.hand_overs) {
    const r = robots.find((q) => q.robot === h.robot);
    if (!r || h.t > T) continue;
    const at = stateAt(r, h.t);
    if (at.layer !== layer) continue;
    const u = px(at.x), v = py(at.y);
    ctx.strokeStyle = r.colour; ctx.strokeRect(u - 5, v - 5, 10, 10);
    ctx.fillStyle = "#000"; ctx.fillText(h.from + "\u2192" + h.to, u + 7, v - 6);
  }
}

// The projector drawing a robot's pattern at time t, from its hand-overs (null for a robot never handed over).
function projectorAt(robot, t) {
  const mine = D.hand_overs.filter((h) => h.robot === robot);
  if (!mine.length) return null;
  const last = mine.filter((h) => h.t <= t).pop();
  return last ? last.to : mine[0].from;
}

// How far robot r's pattern is drawn from the plan's place at time t: its stretches, gliding in and out
// (mslice.projector.pattern.stretch_offsets).
function stretchShift(r, t) {
  const base = D.pattern_offset, knots = [], list = r.stretches;
  list.forEach(([start, end, x, y], k) => {
    const touching = k > 0 && Math.abs(list[k - 1][1] - start) < 1e-9;
    knots.push([start - D.glide, touching ? [list[k - 1][2], list[k - 1][3]] : base], [start, [x, y]]);
    if (k + 1 === list.length || Math.abs(list[k + 1][0] - end) >= 1e-9) knots.push([end, [x, y]], [end + D.glide, base]);
  });
  if (!knots.length || t <= knots[0][0] || t >= knots[knots.length - 1][0]) return [0, 0];
  const i = knots.findIndex(([at]) => at > t), [t0, a] = knots[i - 1], [t1, b] = knots[i];
  const f = t1 > t0 ? (t - t0) / (t1 - t0) : 1;
  return [a[0] + f * (b[0] - a[0]) - base[0], a[1] + f * (b[1] - a[1]) - base[1]];
}

function drawRobot(ctx, r, s) {
  const c = Math.cos(s.theta), n = Math.sin(s.theta);
  const joint = [s.x + c * D.pivot[0] - n * D.pivot[1], s.y + n * D.pivot[0] + c * D.pivot[1]];
  ctx.globalAlpha = 0.25; ctx.fillStyle = r.colour;
  ctx.beginPath(); ctx.arc(px(s.x), py(s.y), D.base_radius * scale, 0, 2 * Math.PI); ctx.fill();
  ctx.globalAlpha = 0.45; ctx.strokeStyle = r.colour; ctx.lineCap = "round";
  ctx.lineWidth = Math.max(2, D.arm_width * scale);
  ctx.beginPath(); ctx.moveTo(px(joint[0]), py(joint[1])); ctx.lineTo(px(s.nozzle_x), py(s.nozzle_y)); ctx.stroke();
  ctx.globalAlpha = 1; ctx.lineWidth = 1.5; ctx.strokeStyle = "#000"; ctx.lineCap = "butt";
  ctx.beginPath(); ctx.arc(px(s.x), py(s.y), D.base_radius * scale, 0, 2 * Math.PI); ctx.stroke();
  ctx.beginPath(); ctx.moveTo(px(s.x), py(s.y));
  ctx.lineTo(px(s.x + c * D.base_radius), py(s.y + n * D.base_radius)); ctx.stroke();
  ctx.fillStyle = s.extruding ? "#000" : "#fff";
  ctx.beginPath(); ctx.arc(px(s.nozzle_x), py(s.nozzle_y), 3, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  ctx.fillStyle = r.colour;
  const [sx, sy] = stretchShift(r, s.t);
  const dots = D.dots.map(([dx, dy]) => [s.x + c * (dx + sx) - n * (dy + sy), s.y + n * (dx + sx) + c * (dy + sy)]);
  for (const [x, y] of dots) {
    ctx.beginPath(); ctx.arc(px(x), py(y), Math.max(2, 0.5 * D.dot_size * scale), 0, 2 * Math.PI); ctx.fill();
  }
  ctx.fillStyle = "#000"; ctx.fillText(String(r.robot), px(s.x) - 3, py(s.y) + 4);
  let sim = null;
  const now = r.sim ? simulatedAt(r.sim, s.t) : null;
  if (now) {
    // The simulated robot: its base outline dashed, its nozzle a cross.
    ctx.setLineDash([5, 4]); ctx.strokeStyle = "#222"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.arc(px(now.x), py(now.y), D.base_radius * scale, 0, 2 * Math.PI); ctx.stroke();
    ctx.setLineDash([]);
    const u = px(now.nozzle_x), v = py(now.nozzle_y);
    ctx.beginPath(); ctx.moveTo(u - 4, v); ctx.lineTo(u + 4, v); ctx.moveTo(u, v - 4); ctx.lineTo(u, v + 4); ctx.stroke();
    sim = { x: now.x, y: now.y, theta: now.theta, nozzle: [now.nozzle_x, now.nozzle_y], deviation: now.deviation,
            off: Math.hypot(now.x - s.x, now.y - s.y) };
  }
  return { robot: r.robot, t: s.t, x: s.x, y: s.y, theta: s.theta, phi: s.phi, nozzle: [s.nozzle_x, s.nozzle_y],
           layer: s.layer, motion: s.motion, dots, sim, projector: projectorAt(r.robot, s.t) };
}

function drawFindings(ctx) {
  const found = (D.check.findings || []);
  ctx.strokeStyle = "#d00"; ctx.lineWidth = 2;
  for (const f of found) {
    if (Math.abs(f.t - T) > 60) continue;
    ctx.beginPath(); ctx.arc(px(f.x), py(f.y), 8, 0, 2 * Math.PI); ctx.stroke();
  }
}

// Charts on the shared clock: a window of WINDOW s around the time (timeline, speeds) or the whole print (gaps).
const WINDOW = 600;
const windowOf = () => {
  const start = Math.max(0, Math.min(T - WINDOW / 2, D.makespan - WINDOW));
  return [start, Math.min(D.makespan, start + WINDOW)];
};

function drawTimeline() {
  const cv = document.getElementById("timeline"), ctx = cv.getContext("2d");
  ctx.clearRect(0, 0, cv.width, cv.height);
  const [t0, t1] = windowOf(), left = 40, width = cv.width - left - 8, row = 22;
  const u = (t) => left + (t - t0) / Math.max(t1 - t0, 1e-9) * width;
  const whole = (t) => left + t / Math.max(D.makespan, 1e-9) * width;
  ctx.font = "11px sans-serif";
  robots.forEach((r, k) => {
    const top = 6 + k * (2 * row + 6);
    ctx.fillStyle = "#000"; ctx.fillText("robot " + r.robot, 0, top + 14);
    for (const [a, b, m] of r.runs) {
      ctx.fillStyle = motionColour(m);
      if (b >= t0 && a <= t1) ctx.fillRect(u(Math.max(a, t0)), top, Math.max(1, u(Math.min(b, t1)) - u(Math.max(a, t0))), row - 4);
      ctx.fillRect(whole(a), top + row, Math.max(0.5, whole(b) - whole(a)), 6);
    }
    ctx.strokeStyle = "#000";
    for (const w of D.waits) {
      if (w.robot !== r.robot || w.t + w.duration < t0 || w.t > t1) continue;
      ctx.strokeRect(u(Math.max(w.t, t0)), top, Math.max(1, u(Math.min(w.t + w.duration, t1)) - u(Math.max(w.t, t0))), row - 4);
    }
    ctx.fillStyle = "#06c";
    for (const h of D.hand_overs) {
      if (h.robot === r.robot && h.t >= t0 && h.t <= t1) ctx.fillRect(u(h.t) - 1, top - 3, 2, 5);
    }
    ctx.fillStyle = "#d00";
    for (const f of (D.check.findings || [])) {
      if (f.robot !== r.robot) continue;
      if (f.t >= t0 && f.t <= t1) ctx.fillRect(u(f.t) - 1, top - 3, 3, row + 2);
      ctx.fillRect(whole(f.t), top + row + 6, 1, 4);
    }
    ctx.fillStyle = "#000"; ctx.fillRect(whole(T), top + row - 2, 1, 10);
  });
  ctx.fillStyle = "#000"; ctx.fillRect(u(T), 0, 1, cv.height - 16);
  let x = left;
  for (const name of D.motions) {
    if (!MOTION_COLOURS[name]) continue;
    ctx.fillStyle = MOTION_COLOURS[name]; ctx.fillRect(x, cv.height - 12, 10, 10);
    ctx.fillStyle = "#000"; ctx.fillText(name, x + 12, cv.height - 3); x += 14 + ctx.measureText(name).width + 8;
  }
}

function drawGaps() {
  const cv = document.getElementById("gaps"), ctx = cv.getContext("2d");
  ctx.clearRect(0, 0, cv.width, cv.height);
  const left = 40, width = cv.width - left - 8, height = cv.height - 30, top = 6;
  const ceiling = Math.max(4 * D.safety, 400);
  const v = (g) => top + height - Math.min(g, ceiling) / ceiling * height;
  ctx.font = "11px sans-serif"; ctx.fillStyle = "#000";
  ctx.fillText("gap between robots (mm), whole print", left, cv.height - 4);
  ctx.fillText(String(Math.round(ceiling)), 0, top + 8); ctx.fillText("0", 0, top + height);
  const palette = ["#333", "#b05", "#07b", "#a60", "#080", "#60a"];
  gaps.forEach((g, k) => {
    ctx.strokeStyle = palette[k % palette.length]; ctx.beginPath();
    const per = Math.max(1, Math.floor(g.values.length / width));
    for (let p = 0; p * per < g.values.length; p++) {
      let least = Infinity;
      for (let i = p * per; i < Math.min(g.values.length, (p + 1) * per); i++) least = Math.min(least, g.values[i]);
      const x = left + p * per / Math.max(g.values.length - 1, 1) * width;
      p ? ctx.lineTo(x, v(least)) : ctx.moveTo(x, v(least));
    }
    ctx.stroke();
    ctx.fillStyle = ctx.strokeStyle; ctx.fillText(g.pair.join("-"), left + width - 30 - 30 * k, top + 10);
  });
  ctx.strokeStyle = "#d00"; ctx.setLineDash([4, 3]); ctx.beginPath();
  ctx.moveTo(left, v(D.safety)); ctx.lineTo(left + width, v(D.safety)); ctx.stroke(); ctx.setLineDash([]);
  ctx.fillStyle = "#d00"; ctx.fillText("safety " + D.safety + " mm", left + 4, v(D.safety) - 3);
  ctx.fillStyle = "#000"; ctx.fillRect(left + T / Math.max(D.makespan, 1e-9) * width, top, 1, height);
}

function drawSpeeds() {
  const cv = document.getElementById("speeds"), ctx = cv.getContext("2d");
  ctx.clearRect(0, 0, cv.width, cv.height);
  const [t0, t1] = windowOf(), left = 40, width = cv.width - left - 8, height = (cv.height - 30) / 2;
  const u = (t) => left + (t - t0) / Math.max(t1 - t0, 1e-9) * width;
  ctx.font = "11px sans-serif";
  const panels = [["speed", "nozzle speed (mm/s)"], ["feed", "feed (mm/s of filament)"]];
  panels.forEach(([name, label], k) => {
    const top = 4 + k * (height + 10);
    let peak = 1e-9;
    for (const r of robots) {
      const a = r.a;
      for (let i = rowAt(a, t0); i <= rowAt(a, t1); i++) peak = Math.max(peak, a[name][i]);
    }
    for (const r of robots) {
      const a = r.a; ctx.strokeStyle = r.colour; ctx.beginPath();
      for (let i = rowAt(a, t0), first = true; i <= rowAt(a, t1); i++, first = false) {
        const x = u(a.t[i]), y = top + height - a[name][i] / peak * height;
        first ? ctx.moveTo(x, y) : ctx.lineTo(x, y);
      }
      ctx.stroke();
    }
    ctx.fillStyle = "#000"; ctx.fillText(label + ", peak " + peak.toFixed(2), left, top + 10);
  });
  ctx.fillStyle = "#000"; ctx.fillRect(u(T), 0, 1, cv.height);
  ctx.fillText(t0.toFixed(0) + " s", left, cv.height - 2); ctx.fillText(t1.toFixed(0) + " s", left + width - 40, cv.height - 2);
}

const timeInput = document.getElementById("time"), layerInput = document.getElementById("layer");
timeInput.max = String(D.makespan); layerInput.max = String(Math.max(0, layerCount - 1));
document.getElementById("title").textContent = D.title;
document.getElementById("check").textContent = (D.check.ok
  ? "checker: all invariants hold on " + D.check.samples + " samples"
  : "checker: " + (D.check.first || []).join("\n")) + (D.simulation
  ? "\nsimulated (" + D.simulation.mode + ", dashed): nozzle within " + D.simulation.nozzle_deviation.p95.toFixed(2) +
    " mm of the wall 95 % of the time, " + D.simulation.nozzle_deviation.max.toFixed(2) + " mm at worst" : "");

function hms(t) {
  const h = Math.floor(t / 3600), m = Math.floor((t % 3600) / 60), s = t % 60;
  return h + ":" + String(m).padStart(2, "0") + ":" + s.toFixed(1).padStart(4, "0");
}

function draw() {
  drawFloor(); drawTimeline(); drawGaps(); drawSpeeds();
  timeInput.value = String(T); layerInput.value = String(shownLayer);
  document.getElementById("clock").textContent = hms(T) + " / " + hms(D.makespan);
  document.getElementById("layerlabel").textContent = shownLayer + " / " + Math.max(0, layerCount - 1);
  document.getElementById("info").textContent = drawn.map((d) => {
    const wait = D.waits.find((w) => w.robot === d.robot && w.t <= T && T <= w.t + w.duration);
    const sim = d.sim ? "; simulated: base " + d.sim.off.toFixed(2) + " mm off the plan" +
      (d.sim.deviation === null ? "" : ", nozzle " + d.sim.deviation.toFixed(2) + " mm off the wall") : "";
    return "robot " + d.robot + ": (" + d.x.toFixed(1) + ", " + d.y.toFixed(1) + ") mm, heading " + d.theta.toFixed(3) +
      " rad, layer " + d.layer + ", " + d.motion + (d.projector ? ", projector " + d.projector : "") +
      (wait ? " " + wait.duration.toFixed(1) + " s: " + wait.reason : "") + sim;
  }).join("\n");
  if (firstFrameMs === null) firstFrameMs = performance.now();
}

function seek(t) { T = Math.min(Math.max(t, 0), D.makespan); draw(); }
function seekLayer(k) { if (k >= 0 && k < layerCount) seek(layerStart[k]); }

document.getElementById("play").onclick = () => {
  playing = !playing; lastFrame = null;
  document.getElementById("play").textContent = playing ? "pause" : "play";
};
timeInput.oninput = () => seek(Number(timeInput.value));
layerInput.oninput = () => seekLayer(Number(layerInput.value));
document.addEventListener("keydown", (e) => {
  if (e.key === " ") { document.getElementById("play").onclick(); e.preventDefault(); }
  else if (e.key === "ArrowRight") { const next = runStarts.find((t) => t > T + 1e-6); if (next !== undefined) seek(next); }
  else if (e.key === "ArrowLeft") { const back = runStarts.filter((t) => t < T - 1e-6).pop(); seek(back ?? 0); }
  else if (e.key === "ArrowUp") seekLayer(shownLayer + 1);
  else if (e.key === "ArrowDown") seekLayer(layerStart[shownLayer] < T - 1e-6 ? shownLayer : shownLayer - 1);
  else return;
  e.preventDefault();
});
function tick(now) {
  if (playing) {
    if (lastFrame !== null) seek(T + (now - lastFrame) / 1000 * Number(document.getElementById("speed").value));
    lastFrame = now;
    if (T >= D.makespan) { playing = false; document.getElementById("play").textContent = "play"; }
  }
  requestAnimationFrame(tick);
}

// Hovering: a robot, else the wall printed nearest the pointer; on the timeline, the run and any wait.
const tipBox = document.getElementById("tip");
function showTip(e, text) {
  if (!text) { tipBox.style.display = "none"; return; }
  tipBox.textContent = text; tipBox.style.display = "block";
  tipBox.style.left = e.clientX + 14 + "px"; tipBox.style.top = e.clientY + 10 + "px";
}
floorCanvas.addEventListener("mousemove", (e) => {
  const rect = floorCanvas.getBoundingClientRect(), x = mmx(e.clientX - rect.left), y = mmy(e.clientY - rect.top);
  const robot = drawn.find((d) => Math.hypot(d.x - x, d.y - y) <= D.base_radius);
  if (robot) {
    showTip(e, "robot " + robot.robot + " at " + hms(robot.t) + "\nbase (" + robot.x.toFixed(1) + ", " + robot.y.toFixed(1) +
      ") mm, heading " + robot.theta.toFixed(3) + " rad\narm " + robot.phi.toFixed(3) + " rad, nozzle (" +
      robot.nozzle[0].toFixed(1) + ", " + robot.nozzle[1].toFixed(1) + ")\nlayer " + robot.layer + ", " + robot.motion);
    return;
  }
  let best = null, reach = 6 / scale;
  for (const r of robots) for (const s of r.strokes) {
    if (s.t0 > T || s.layer > shownLayer) continue;
    for (let i = s.i0; i <= s.i1 && r.a.t[i] <= T; i++) {
      const d = Math.hypot(r.a.nozzle_x[i] - x, r.a.nozzle_y[i] - y);
      if (d < reach) { reach = d; best = { r, i }; }
    }
  }
  if (!best) { showTip(e, ""); return; }
  const a = best.r.a, i = best.i;
  showTip(e, "wall of layer " + a.layer[i] + ", robot " + best.r.robot + "\nprinted at " + hms(a.t[i]) + " (" +
    D.motions[a.motion[i]] + ")\n(" + a.nozzle_x[i].toFixed(1) + ", " + a.nozzle_y[i].toFixed(1) + ") mm, z " + a.z[i].toFixed(2));
});
floorCanvas.addEventListener("mouseleave", (e) => showTip(e, ""));
const timelineCanvas = document.getElementById("timeline");
timelineCanvas.addEventListener("mousemove", (e) => {
  const rect = timelineCanvas.getBoundingClientRect(), [t0, t1] = windowOf();
  const t = t0 + (e.clientX - rect.left - 40) / (timelineCanvas.width - 48) * (t1 - t0);
  const k = Math.floor((e.clientY - rect.top - 6) / 50);
  const r = robots[k];
  if (!r || t < t0 || t > t1) { showTip(e, ""); return; }
  const run = r.runs.find(([a, b]) => a <= t && t <= b);
  const wait = D.waits.find((w) => w.robot === r.robot && w.t <= t && t <= w.t + w.duration);
  const near = (t1 - t0) / (timelineCanvas.width - 48) * 3;
  const hand = D.hand_overs.find((h) => h.robot === r.robot && Math.abs(h.t - t) <= near);
  showTip(e, run ? "robot " + r.robot + ": " + D.motions[run[2]] + " " + hms(run[0]) + " to " + hms(run[1]) +
    (wait ? "\nwait " + wait.duration.toFixed(1) + " s: " + wait.reason : "") +
    (hand ? "\nhanded from projector " + hand.from + " to " + hand.to + " at " + hms(hand.t) +
     (hand.extruding ? ", while extruding" : "") : "") : "");
});
timelineCanvas.addEventListener("click", (e) => {
  const rect = timelineCanvas.getBoundingClientRect(), [t0, t1] = windowOf();
  seek(t0 + (e.clientX - rect.left - 40) / (timelineCanvas.width - 48) * (t1 - t0));
});
document.getElementById("gaps").addEventListener("click", (e) => {
  const cv = document.getElementById("gaps"), rect = cv.getBoundingClientRect();
  seek((e.clientX - rect.left - 40) / (cv.width - 48) * D.makespan);
});

// ?t=SECONDS or ?layer=K opens the page there. A probe for tests: ?probe=t1,t2,...&layers=k1,k2 seeks to each and
// writes what was drawn, and any error, into #probe.
function probe(params) {
  const out = { times: [], layers: [], errors, first_frame_ms: firstFrameMs, layer_count: layerCount };
  for (const t of (params.get("probe") || "").split(",").filter((v) => v !== "")) {
    seek(Number(t)); out.times.push({ t: T, drawn: drawn.map((d) => ({ ...d, dots: d.dots })) });
  }
  for (const k of (params.get("layers") || "").split(",").filter((v) => v !== "")) {
    seekLayer(Number(k)); out.layers.push({ layer: Number(k), t: T, shown: shownLayer, drawn });
  }
  const element = document.getElementById("probe");
  element.textContent = JSON.stringify(out); element.hidden = false;
}

draw();
const params = new URLSearchParams(window.location.search);
if (params.has("layer")) seekLayer(Number(params.get("layer")));
if (params.has("t")) seek(Number(params.get("t")));
if (params.has("probe") || params.has("layers")) probe(params);
requestAnimationFrame(tick);
