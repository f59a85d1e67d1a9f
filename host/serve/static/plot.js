// Time plots on canvas for the dashboard: lines of [t, value] points over a window of time,
// the value axis scaled on the lines that ask for it (others are drawn where they fit), grid
// lines at round values, the time axis labelled by the caller. Plain canvas, no library.
"use strict";

// The round step (1, 2 or 5 times a power of ten) that cuts `span` into about `count` parts.
function niceStep(span, count) {
  const raw = span / count, power = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map(m => m * power).find(step => step >= raw * 0.999);
}

// The canvas's 2D context drawing in CSS pixels at the screen's resolution, and its size.
function canvasContext(canvas) {
  const ratio = window.devicePixelRatio || 1, box = canvas.getBoundingClientRect();
  const width = Math.max(1, Math.round(box.width * ratio)), height = Math.max(1, Math.round(box.height * ratio));
  if (canvas.width !== width || canvas.height !== height) { canvas.width = width; canvas.height = height; }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  return [ctx, box.width, box.height];
}

// Draw `lines` ({points: [[t, v] | null], colour, dash: true for a dashed line, scale: false to
// leave it out of the value axis's range}) from time.from to time.to (s), ticks every time.step s labelled time.label(t).
// options.minSpan: the least value range shown; options.zero: the range includes 0.
function drawTimePlot(canvas, title, lines, time, options = {}) {
  const [ctx, width, height] = canvasContext(canvas);
  const left = 58, right = 10, top = 20, bottom = 18;
  ctx.clearRect(0, 0, width, height);
  let low = Infinity, high = -Infinity;
  for (const line of lines) {
    if (line.scale === false) continue;
    for (const p of line.points) {
      if (p && p[0] >= time.from && p[0] <= time.to) { low = Math.min(low, p[1]); high = Math.max(high, p[1]); }
    }
  }
  if (!isFinite(low)) { low = 0; high = 0; }
  if (options.zero) { low = Math.min(low, 0); high = Math.max(high, 0); }
  const least = options.minSpan || 1e-3;
  if (high - low < least) {
    const middle = (high + low) / 2;
    low = options.zero && low >= 0 ? 0 : middle - least / 2;
    high = low + least;
  }
  const margin = (high - low) * 0.06;
  high += margin;
  if (!(options.zero && low === 0)) low -= margin;
  const x = t => left + (width - left - right) * (t - time.from) / (time.to - time.from);
  const y = v => top + (height - top - bottom) * (high - v) / (high - low);

  ctx.font = "11px sans-serif";
  ctx.lineWidth = 1;
  ctx.fillStyle = "#555";
  ctx.strokeStyle = "#e6e6e6";
  const step = niceStep(high - low, 4), digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  ctx.textAlign = "right";
  for (let v = Math.ceil(low / step) * step; v <= high; v += step) {
    ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(width - right, y(v)); ctx.stroke();
    ctx.fillText((Math.abs(v) < step / 2 ? 0 : v).toFixed(digits), left - 4, y(v) + 4);
  }
  ctx.textAlign = "center";
  for (let t = time.to - Math.floor((time.to - time.from) / time.step) * time.step; t <= time.to + 1e-9; t += time.step) {
    ctx.beginPath(); ctx.moveTo(x(t), top); ctx.lineTo(x(t), height - bottom); ctx.stroke();
    ctx.fillText(time.label(t), Math.min(Math.max(x(t), left + 12), width - right - 14), height - 4);
  }
  ctx.strokeStyle = "#bbb";
  ctx.strokeRect(left, top, width - left - right, height - top - bottom);

  ctx.save();
  ctx.beginPath(); ctx.rect(left, top, width - left - right, height - top - bottom); ctx.clip();
  ctx.lineWidth = 1.5;
  for (const line of lines) {
    ctx.strokeStyle = line.colour;
    ctx.setLineDash(line.dash ? [6, 4] : []);
    ctx.beginPath();
    let pen = false;
    for (const p of line.points) {
      if (!p || p[0] < time.from - time.step || p[0] > time.to) { pen = false; continue; }
      if (pen) ctx.lineTo(x(p[0]), y(p[1])); else ctx.moveTo(x(p[0]), y(p[1]));
      pen = true;
    }
    ctx.stroke();
  }
  ctx.restore();
  ctx.textAlign = "left";
  ctx.fillStyle = "#222";
  ctx.font = "bold 12px sans-serif";
  ctx.fillText(title, left, 14);
}

// An empty plot saying why it is empty.
function drawEmpty(canvas, text) {
  const [ctx, width, height] = canvasContext(canvas);
  ctx.clearRect(0, 0, width, height);
  ctx.fillStyle = "#888";
  ctx.font = "12px sans-serif";
  ctx.textAlign = "center";
  ctx.fillText(text, width / 2, height / 2);
}
