// The dashboard of stewart-host serve: a WebSocket stream of status snapshots (10 Hz) and
// camera pictures (about 3 Hz while a page is open), drawn with plain canvas (plot.js). STOP,
// Enable, moves, the jog, waves and recordings go to the same API as every client and get its
// checks. The token comes in the address's fragment (#token=...), never sent to a log.
// The server speaks SI (m, rad, s); the page shows mm and mrad.
"use strict";
const token = new URLSearchParams(location.hash.slice(1)).get("token") || sessionStorage.getItem("token") || "";
sessionStorage.setItem("token", token);
const AXES = ["x", "y", "z", "alpha", "beta", "theta"];
const NAMES = ["x", "y", "z", "α", "β", "θ"];
const UNITS = ["mm", "mm", "mm", "mrad", "mrad", "mrad"];
const COLUMN_UNITS = ["m", "m", "m", "rad", "rad", "rad"];
const COLOURS = { desired: "#2e7d32", measured: "#1565c0", true: "#8e24aa", error: "#c62828" };
const KEPT = 300;  // s of history (the longest window)
const REDRAW = 200;  // ms between redraws at most
const history = [];  // {t, desired, measured, exposed: s, the measurement's exposure} (home convention, m and rad; null when stopped)
window.dashboard = { updates: 0, pictures: 0, history, recording: null, response: null };
let stale = true;  // the plots need a redraw

// -- messages: one line, the page's own buttons named where the server names a command

const FOR_THE_PAGE = [
  [/until `stewart-host enable`/g, "until you press Enable"],
  [/`stewart-host enable --open-loop`/g, "Enable open loop"],
  [/`stewart-host enable`/g, "Enable"],
  [/stewart-host stop --keep-serving/g, "STOP"],
];

// The server's line as the page says it: its buttons for the commands, and of a list of
// limits broken (out of reach: a; b; c) the first, with how many more (all in the tooltip).
function forThePage(text) {
  let line = FOR_THE_PAGE.reduce((said, [command, button]) => said.replace(command, button), text || "");
  const found = line.match(/^(.*?out of reach: )(.*)$/);
  if (found) {
    const limits = found[2].split("; ");
    if (limits.length > 1) line = `${found[1]}${limits[0]} (and ${limits.length - 1} more)`;
  }
  return line;
}

function setLine(element, text, kind) {
  element.textContent = forThePage(text);
  element.title = text ? FOR_THE_PAGE.reduce((said, [command, button]) => said.replace(command, button), text) : "";
  element.className = "line" + (kind ? " " + kind : "");
}

function say(text, kind = "error") { setLine(document.getElementById("message"), text, kind); }

// -- the API

async function request(method, route, body) {
  const response = await fetch(route, {
    method,
    headers: { "Authorization": "Bearer " + token, "Content-Type": "application/json" },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  let answer;
  try { answer = await response.json(); } catch { answer = { error: `HTTP ${response.status}` }; }
  if (!response.ok) throw new Error(answer.error || `HTTP ${response.status}`);
  return answer;
}

// POST `body` to `route`; the answer, or null with the refusal said in one line.
async function call(route, body) {
  try {
    const answer = await request("POST", route, body || {});
    say("");
    return answer;
  } catch (error) {
    say(error.message);
    return null;
  }
}

// -- the status

// A value in m or rad as mm or mrad (or scaled otherwise), "" when unknown.
function number(value, scale = 1000, digits = 3) { return value == null ? "" : (value * scale).toFixed(digits); }

function setText(element, text) { if (element.textContent !== text) element.textContent = text; }

function poseRow(id, pose, title) {
  const row = document.getElementById(id);
  while (row.cells.length < 7) row.insertCell();
  for (let i = 0; i < 6; i++) setText(row.cells[i + 1], pose ? number(pose[i]) : "");
  row.title = title || "";
}

function showPoses(status) {
  const held = status.desired != null;
  const poses = held ? status : (status.at_stop || {});
  const { desired, measured } = poses;
  const error = desired && measured ? measured.map((v, i) => v - desired[i]) : null;
  poseRow("pose-desired", desired);
  poseRow("pose-measured", measured, held && status.measured_age != null ? `${status.measured_age.toFixed(2)} s old` : "");
  poseRow("pose-error", error, "measured − desired");
  poseRow("pose-commanded", held ? status.commanded : null);
  const table = document.getElementById("pose");
  table.classList.toggle("stale", !held);
  document.querySelector(".cameras").classList.toggle("stale", !held);  // the last pictures before the stop
  setText(document.getElementById("pose-note"), held
    ? "home frame; mm and mrad"
    : status.at_stop ? `at the stop, ${(status.t - status.at_stop.t).toFixed(1)} s ago: not held now` : "not held");
}

function showLegs(status) {
  const rows = status.legs.map(leg => `<tr><td>${leg.node}</td><td>${leg.state}</td><td>${number(leg.extension)}</td>` +
    `<td>${number(leg.commanded)}</td><td>${number(leg.following_error, 1e6, 1)}</td><td>${leg.faults}</td></tr>`).join("");
  const body = document.querySelector("#legs tbody");
  if (body.innerHTML !== rows) body.innerHTML = rows;
}

function showRates(status) {
  const timing = status.timing;
  setText(document.getElementById("rates"),
    `loop ${status.rates.loop.toFixed(1)} Hz (period p50 ${timing.period_ms_p50.toFixed(2)} ms, p99 ${timing.period_ms_p99.toFixed(2)} ms, ` +
    `max ${timing.period_ms_max.toFixed(1)} ms), vision ${status.rates.vision.toFixed(1)} Hz` +
    (status.measured_age == null ? "" : `, newest measurement ${status.measured_age.toFixed(2)} s old`) +
    (status.vision_failure ? `; last vision failure: ${status.vision_failure}` : ""));
}

function showStatus(status) {
  window.dashboard.updates += 1;
  window.dashboard.status = status;
  const state = document.getElementById("state"), open = status.loop === "open";
  setText(state, status.state + (open ? " (open loop: no vision correction)" : ""));
  state.className = "state " + status.state + (open ? " open" : "");
  setLine(document.getElementById("reason"), status.reason);
  const exposed = status.measured_age == null ? null : status.t - status.measured_age;
  history.push({ t: status.t, desired: status.desired, measured: status.measured, exposed });
  while (history.length && history[0].t < status.t - KEPT) history.shift();
  showPoses(status);
  showLegs(status);
  showRates(status);
  stale = true;
}

// -- the plots

function windowSeconds() { return parseFloat(document.getElementById("window").value); }

function agoLabel(now) { return t => Math.abs(now - t) < 1e-6 ? "now" : `−${(now - t).toFixed(0)} s`; }

function redraw() {
  if (!stale || document.hidden || !history.length) return;
  stale = false;
  const now = history[history.length - 1].t, span = windowSeconds();
  const time = { from: now - span, to: now, step: span / 5, label: agoLabel(now) };
  // the measured pose at its images' exposure (the camera's latency is not the platform's lag),
  // set against the desired pose then
  const desired = history.map(h => h.desired ? [h.t, h.desired] : null);
  const measured = history.map(h => h.measured && h.exposed != null ? [h.exposed, h.measured] : null);
  const wanted = desiredAt(measured.map(p => p && p[0]));
  const along = (series, i) => series.map(p => p ? [p[0], p[1][i] * 1000] : null);
  AXES.forEach((axis, i) => drawTimePlot(document.getElementById("plot-" + axis), `${NAMES[i]} ${UNITS[i]}`,
    [{ points: along(measured, i), colour: COLOURS.measured }, { points: along(desired, i), colour: COLOURS.desired, dash: true }],
    time, { minSpan: 0.02 }));
  for (const [name, axes, unit] of [["mm", [0, 1, 2], "mm"], ["mrad", [3, 4, 5], "mrad"]]) {
    const points = measured.map((p, k) => p && wanted[k] ? [p[0], 1000 * Math.hypot(...axes.map(i => p[1][i] - wanted[k][i]))] : null);
    drawTimePlot(document.getElementById("plot-error-" + name), `error |measured − desired| ${unit}, at the exposure`,
      [{ points, colour: COLOURS.error }], time, { minSpan: 0.01, zero: true });
  }
}

// The desired pose (m, rad) at each of `times` (s, rising; null for none), interpolated in the
// history between two held poses; null outside them.
function desiredAt(times) {
  let k = 0;
  return times.map(t => {
    if (t == null) return null;
    while (k < history.length - 2 && history[k + 1].t < t) k++;
    const a = history[k], b = history[k + 1];
    if (!b || !a.desired || !b.desired || t < a.t || t > b.t) return null;
    const share = (t - a.t) / (b.t - a.t);
    return a.desired.map((v, i) => v + share * (b.desired[i] - v));
  });
}

// -- moves and the jog

function formPose(form) {
  const pose = { frame: form.frame.value };
  AXES.forEach(axis => { pose[axis] = parseFloat(form[axis].value || "0") / 1000; });
  return pose;
}

async function moveTo(event) {
  event.preventDefault();
  const form = event.target, pose = formPose(form), speed = parseFloat(form.speed.value) / 1000;
  if (AXES.some(axis => !isFinite(pose[axis]))) return say("move: every axis needs a number (mm, mrad)");
  const answer = await call("/api/move", { pose, velocity: speed });
  if (answer) say(`move to ${form.frame.value} pose: starts in ${answer.start_in.toFixed(2)} s, lasts ${answer.duration.toFixed(2)} s`, "info");
}

async function fillHere() {
  const form = document.getElementById("move-form");
  try {
    const found = await request("GET", `/api/status?frame=${encodeURIComponent(form.frame.value)}`);
    const pose = found.desired || (found.at_stop && found.at_stop.desired);
    if (pose) AXES.forEach(axis => { form[axis].value = (pose[axis] * 1000).toFixed(3); });
  } catch (error) { say(error.message); }
}

// A click while a jog is being planned is kept (the newest one) and sent once it is answered:
// each retargets the motion in progress, so clicks never pile up into a queue of moves.
const jogging = { busy: false, next: null };
window.dashboard.jogging = jogging;

function jog(sign) {
  jogging.next = sign;
  if (!jogging.busy) sendJogs();
}

async function sendJogs() {
  jogging.busy = true;
  while (jogging.next !== null) {
    const sign = jogging.next;
    jogging.next = null;
    const axis = document.getElementById("jog-axis").value, step = parseFloat(document.getElementById("jog-step").value);
    const speed = parseFloat(document.getElementById("jog-speed").value);
    const answer = await call("/api/move", { pose: { [axis]: sign * step, frame: "home" }, relative: true, retarget: true, velocity: speed });
    if (!answer) jogging.next = null;  // refused: the clicks made meanwhile go too
  }
  jogging.busy = false;
}

// -- waves and recordings

async function recorded(number, wait) {
  let first = 0, columns = null;
  const data = {};
  for (;;) {
    const page = await request("GET", `/api/recordings/${number}?start=${first}&count=20000&wait=${first ? 0 : wait}`);
    columns = page.columns;
    for (const name of columns) data[name] = (data[name] || []).concat(page.data[name]);
    first += page.data.t_s.length;
    if (first >= page.rows || !page.data.t_s.length) return { ...page, data, columns };
  }
}

function interpolate(times, values, at) {
  let k = 0;
  return at.map(t => {
    while (k < times.length - 2 && times[k + 1] < t) k++;
    const share = (t - times[k]) / (times[k + 1] - times[k]);
    return share >= 0 && share <= 1 ? values[k] + share * (values[k + 1] - values[k]) : null;
  });
}

// Plot a recording's desired, measured (at its images' exposure) and true pose on one axis,
// and measured - desired and true - desired.
function showRecording(recording, axis, title) {
  window.dashboard.recording = recording;
  document.getElementById("download").disabled = false;
  const data = recording.data, i = AXES.indexOf(axis), name = `${axis}_${COLUMN_UNITS[i]}`, scale = 1000;
  const t = data.t_s, origin = t[0];
  const pairs = (times, values) => times.map((time, k) => time != null && values[k] != null ? [time - origin, values[k] * scale] : null);
  const desired = data["desired_" + name], measuredAt = data.measured_t_s || [], measured = data["measured_" + name];
  const lines = [], errors = [];
  if (measured) {
    lines.push({ points: pairs(measuredAt, measured), colour: COLOURS.measured });
    const exposed = measuredAt.map((time, k) => time != null && measured[k] != null ? k : -1).filter(k => k >= 0);
    const wanted = interpolate(t, desired, exposed.map(k => measuredAt[k]));
    errors.push({ points: exposed.map((k, n) => wanted[n] == null ? null : [measuredAt[k] - origin, (measured[k] - wanted[n]) * scale]), colour: COLOURS.measured });
  }
  if (data["true_" + name]) {
    lines.push({ points: pairs(t, data["true_" + name]), colour: COLOURS.true });
    errors.push({ points: t.map((time, k) => [time - origin, (data["true_" + name][k] - desired[k]) * scale]), colour: COLOURS.true });
  }
  lines.push({ points: pairs(t, desired), colour: COLOURS.desired, dash: true });
  const span = Math.max(t[t.length - 1] - origin, 0.01), step = niceStep(span, 6);
  const time = { from: 0, to: step * Math.ceil(span / step - 1e-9), step, label: s => `${+s.toFixed(3)} s` };
  drawTimePlot(document.getElementById("plot-recorded"), `${NAMES[i]} ${UNITS[i]}`, lines, time, { minSpan: 0.01 });
  drawTimePlot(document.getElementById("plot-recorded-error"), `${NAMES[i]} error ${UNITS[i]} (measured or true − desired)`, errors, time, { minSpan: 0.01 });
  setText(document.getElementById("recording-title"), title);
}

function degrees(radians) { return (radians * 180 / Math.PI).toFixed(1) + "°"; }

async function runWave(event) {
  event.preventDefault();
  const form = event.target, axis = form.axis.value, i = AXES.indexOf(axis);
  const body = { axis, amplitude: parseFloat(form.amplitude.value) / 1000, frequency: parseFloat(form.frequency.value),
    cycles: parseInt(form.cycles.value, 10), shape: form.shape.value };
  const answer = await call("/api/wave", body);
  if (!answer) return;
  const wait = answer.start_in + answer.duration + 30;
  say(`wave ${answer.wave}: ${body.cycles} cycles at ${body.frequency} Hz, starts in ${answer.start_in.toFixed(2)} s, lasts ${answer.duration.toFixed(1)} s`, "info");
  try {
    const response = await request("GET", `/api/waves/${answer.wave}?wait=${wait}`);
    window.dashboard.response = response;
    const recording = await recorded(answer.recording.recording, wait);
    showRecording(recording, axis, `wave ${answer.wave}: ${NAMES[i]}, ${form.amplitude.value} ${UNITS[i]} at ${body.frequency} Hz (recording ${recording.recording}, ${recording.rows} rows, ${recording.lost} lost)`);
    const part = (ratio, lag, rms, amplitude) => `${(amplitude * 1000).toFixed(3)} ${UNITS[i]} (ratio ${ratio.toFixed(3)}), phase lag ${degrees(lag)}, RMS error ${(rms * 1000).toFixed(3)} ${UNITS[i]}`;
    setLine(document.getElementById("response-measured"), `measured: ${part(response.amplitude_ratio, response.phase_lag, response.rms_error, response.measured_amplitude)} (asked ${form.amplitude.value} ${UNITS[i]})`, "info");
    setLine(document.getElementById("response-true"), response.true_amplitude_ratio == null ? "" :
      `true: ${part(response.true_amplitude_ratio, response.true_phase_lag, response.true_rms_error, response.true_amplitude)}`, "info");
    say("");
  } catch (error) { say(error.message); }
}

// The axis whose desired pose moved most over a recording (else the measured one).
function busiest(data) {
  const range = group => AXES.map((axis, i) => {
    const values = (data[`${group}_${axis}_${COLUMN_UNITS[i]}`] || []).filter(v => v != null);
    return values.length ? Math.max(...values) - Math.min(...values) : 0;
  });
  const moved = range("desired"), seen = Math.max(...moved) > 0 ? moved : range("measured");
  return AXES[seen.indexOf(Math.max(...seen))];
}

async function record(event) {
  event.preventDefault();
  const duration = parseFloat(event.target.duration.value);
  const answer = await call("/api/record", { duration });
  if (!answer) return;
  say(`recording ${answer.recording}: ${duration} s at ${answer.rate} Hz`, "info");
  try {
    const recording = await recorded(answer.recording, duration + 30);
    const axis = busiest(recording.data);
    showRecording(recording, axis, `recording ${recording.recording}: ${duration} s (${recording.rows} rows, ${recording.lost} lost), ${NAMES[AXES.indexOf(axis)]} moved most`);
    say("");
  } catch (error) { say(error.message); }
}

function download() {
  const recording = window.dashboard.recording, columns = recording.columns;
  const rows = recording.data.t_s.map((_, k) => columns.map(name => recording.data[name][k] ?? "").join(","));
  const link = document.createElement("a");
  link.href = URL.createObjectURL(new Blob([[columns.join(","), ...rows].join("\n") + "\n"], { type: "text/csv" }));
  link.download = `recording-${recording.recording}.csv`;
  link.click();
  URL.revokeObjectURL(link.href);
}

// -- the stream

function connect() {
  const socket = new WebSocket(`ws://${location.host}/api/stream?token=${encodeURIComponent(token)}`);
  socket.onmessage = event => {
    const message = JSON.parse(event.data);
    if (message.status) showStatus(message.status);
    if (message.pictures) {
      window.dashboard.pictures += 1;
      message.pictures.forEach((url, i) => { document.getElementById("camera-" + i).src = url; });
    }
  };
  socket.onclose = () => {
    setText(document.getElementById("state"), "disconnected");
    document.getElementById("state").className = "state";
    setTimeout(connect, 1000);
  };
}

async function loadFrames() {
  try {
    const frames = await request("GET", "/api/frames");
    document.getElementById("move-frame").innerHTML = Object.keys(frames).map(name => `<option>${name}</option>`).join("");
  } catch (error) { say(error.message); }
}

document.getElementById("stop").onclick = () => call("/api/stop", { shutdown: false });
document.getElementById("enable").onclick = () => call("/api/enable");
document.getElementById("enable-open").onclick = () => call("/api/enable", { open_loop: true });
document.getElementById("jog-minus").onclick = () => jog(-1);
document.getElementById("jog-plus").onclick = () => jog(1);
document.getElementById("move-form").onsubmit = moveTo;
document.getElementById("move-here").onclick = fillHere;
document.getElementById("wave-form").onsubmit = runWave;
document.getElementById("record-form").onsubmit = record;
document.getElementById("download").onclick = download;
document.getElementById("window").onchange = () => { stale = true; };
window.addEventListener("resize", () => { stale = true; });
for (const id of ["plot-recorded", "plot-recorded-error"]) drawEmpty(document.getElementById(id), "no wave or recording yet");
setInterval(redraw, REDRAW);
loadFrames();
connect();
