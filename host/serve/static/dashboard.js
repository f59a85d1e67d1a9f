// The dashboard of stewart-host serve: a WebSocket stream of status snapshots (10 Hz) and
// camera pictures, drawn with plain canvas; STOP, Enable (closed or open loop) and jog go to the same API as
// every client. The token comes in the address's fragment (#token=...), never sent to a log.
"use strict";
const token = new URLSearchParams(location.hash.slice(1)).get("token") || sessionStorage.getItem("token") || "";
sessionStorage.setItem("token", token);
const AXES = ["x", "y", "z", "alpha", "beta", "theta"];
const UNITS = ["mm", "mm", "mm", "mrad", "mrad", "mrad"];
const WINDOW = 60;  // s of history
const COLOURS = { desired: "#2e7d32", measured: "#1565c0", commanded: "#ef6c00" };
const history = [];  // {t, desired, measured, commanded}
const plots = [];
window.dashboard = { updates: 0, pictures: 0, history };

function makePlots() {
  const box = document.getElementById("plots");
  for (const name of [...AXES, "error"]) {
    const canvas = document.createElement("canvas");
    canvas.width = 700; canvas.height = 95; canvas.id = "plot-" + name;
    box.appendChild(canvas);
    plots.push(canvas);
  }
}

function series(key, axis) {
  return history.map(h => h[key] ? [h.t, h[key][axis] * 1000] : null);
}

function errorSeries() {
  return [
    history.map(h => h.measured && h.desired ? [h.t, 1000 * Math.hypot(...[0, 1, 2].map(i => h.measured[i] - h.desired[i]))] : null),
    history.map(h => h.measured && h.desired ? [h.t, 1000 * Math.hypot(...[3, 4, 5].map(i => h.measured[i] - h.desired[i]))] : null),
  ];
}

function drawPlot(canvas, title, lines, colours, now, span) {
  const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  let low = Infinity, high = -Infinity;
  for (const line of lines) for (const p of line) if (p) { low = Math.min(low, p[1]); high = Math.max(high, p[1]); }
  if (!isFinite(low)) { low = -1; high = 1; }
  const pad = Math.max((high - low) * 0.1, 1e-3); low -= pad; high += pad;
  const x = t => 50 + (w - 60) * (1 - (now - t) / span), y = v => h - 12 - (h - 24) * (v - low) / (high - low);
  ctx.strokeStyle = "#ddd"; ctx.beginPath(); ctx.moveTo(50, y(0)); ctx.lineTo(w - 10, y(0)); ctx.stroke();
  lines.forEach((line, k) => {
    ctx.strokeStyle = colours[k]; ctx.lineWidth = 1.5; ctx.beginPath();
    let pen = false;
    for (const p of line) {
      if (!p) { pen = false; continue; }
      if (pen) ctx.lineTo(x(p[0]), y(p[1])); else ctx.moveTo(x(p[0]), y(p[1]));
      pen = true;
    }
    ctx.stroke();
  });
  ctx.fillStyle = "#222"; ctx.font = "12px sans-serif";
  ctx.fillText(title, 4, 14);
  ctx.fillText(high.toPrecision(3), 4, 28); ctx.fillText(low.toPrecision(3), 4, h - 4);
}

function redraw() {
  if (!history.length) return;
  const now = history[history.length - 1].t;
  const span = Math.min(WINDOW, Math.max(10, now - history[0].t));  // s across the plot
  AXES.forEach((axis, i) => drawPlot(plots[i], `${axis} ${UNITS[i]} (last ${span.toFixed(0)} s)`,
    ["desired", "measured", "commanded"].map(key => series(key, i)), [COLOURS.desired, COLOURS.measured, COLOURS.commanded], now, span));
  drawPlot(plots[6], "error |measured - desired|: mm (red), mrad (purple)", errorSeries(), ["#c62828", "#6a1b9a"], now, span);
}

function show(status) {
  window.dashboard.updates += 1;
  window.dashboard.status = status;
  const state = document.getElementById("state");
  const open = status.loop === "open";
  state.textContent = status.state + (open ? " (open loop: no vision correction)" : "");
  state.className = "state " + status.state + (open ? " open" : "");
  document.getElementById("reason").textContent = status.reason || "";
  history.push({ t: status.t, desired: status.desired, measured: status.measured, commanded: status.commanded });
  while (history.length && history[0].t < status.t - WINDOW) history.shift();
  const rows = status.legs.map(leg => `<tr><td>${leg.node}</td><td>${leg.state}</td><td>${mm(leg.extension)}</td>` +
    `<td>${mm(leg.commanded)}</td><td>${leg.following_error == null ? "" : (leg.following_error * 1e6).toFixed(1)}</td><td>${leg.faults}</td></tr>`);
  document.querySelector("#legs tbody").innerHTML = rows.join("");
  const timing = status.timing;
  document.getElementById("rates").textContent =
    `loop ${status.rates.loop.toFixed(1)} Hz (period p50 ${timing.period_ms_p50.toFixed(2)} ms, p99 ${timing.period_ms_p99.toFixed(2)} ms, ` +
    `max ${timing.period_ms_max.toFixed(1)} ms), vision ${status.rates.vision.toFixed(1)} Hz` +
    (status.measured_age == null ? "" : `, newest measurement ${status.measured_age.toFixed(2)} s old`) +
    (status.vision_failure ? `; last vision failure: ${status.vision_failure}` : "");
}

function mm(value) { return value == null ? "" : (value * 1000).toFixed(3); }

function connect() {
  const socket = new WebSocket(`ws://${location.host}/api/stream?token=${encodeURIComponent(token)}`);
  socket.onmessage = event => {
    const message = JSON.parse(event.data);
    if (message.status) show(message.status);
    if (message.pictures) {
      window.dashboard.pictures += 1;
      message.pictures.forEach((url, i) => { document.getElementById("camera-" + i).src = url; });
    }
  };
  socket.onclose = () => {
    document.getElementById("state").textContent = "disconnected";
    document.getElementById("state").className = "state";
    setTimeout(connect, 1000);
  };
}

async function call(route, body) {
  const message = document.getElementById("message");
  message.textContent = "";
  const response = await fetch(route, { method: "POST", headers: { "Authorization": "Bearer " + token, "Content-Type": "application/json" },
    body: JSON.stringify(body || {}) });
  const answer = await response.json();
  if (!response.ok) message.textContent = answer.error;
  return answer;
}

function jog(sign) {
  const axis = document.getElementById("jog-axis").value, step = parseFloat(document.getElementById("jog-step").value);
  call("/api/move", { pose: { [axis]: sign * step, frame: "home" }, relative: true });
}

makePlots();
document.getElementById("stop").onclick = () => call("/api/stop", { shutdown: false });
document.getElementById("enable").onclick = () => call("/api/enable");
document.getElementById("enable-open").onclick = () => call("/api/enable", { open_loop: true });
document.getElementById("jog-minus").onclick = () => jog(-1);
document.getElementById("jog-plus").onclick = () => jog(1);
setInterval(redraw, 200);
connect();
