// The J plot on a canvas: thousands of points redraw in a few milliseconds (an SVG chart took
// hundreds on a loaded machine), so a new evaluation reaches the page within the second.
"use strict";

const VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];

function viridis(t) {
  const u = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(u));
  const f = u - i;
  return `rgb(${VIRIDIS[i].map((v, k) => Math.round(v + (VIRIDIS[i + 1][k] - v) * f)).join(",")})`;
}

function niceTicks(lo, hi, count) {
  const span = hi - lo || 1;
  const raw = span / count;
  const power = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * power).find((s) => s >= raw) || 10 * power;
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) ticks.push(Number(v.toFixed(10)));
  return ticks;
}

class JPlot {
  // points: [{idx, j, generation, valid, text}], best: [{x, y, text}]; onPick(idx) on a click.
  constructor(holder, onPick) {
    this.holder = holder;
    this.onPick = onPick;
    this.canvas = document.createElement("canvas");
    this.tip = document.createElement("div");
    this.tip.className = "tip";
    holder.style.position = "relative";
    holder.append(this.canvas, this.tip);
    this.points = [];
    this.best = [];
    this.screen = [];
    this.canvas.addEventListener("mousemove", (e) => this.hover(e));
    this.canvas.addEventListener("mouseleave", () => { this.tip.style.display = "none"; });
    this.canvas.addEventListener("click", (e) => {
      const hit = this.nearest(e);
      if (hit) this.onPick(hit.point.idx);
    });
    new ResizeObserver(() => this.draw(this.points, this.best)).observe(holder);
  }

  draw(points, best) {
    this.points = points;
    this.best = best;
    const ratio = window.devicePixelRatio || 1;
    const width = this.holder.clientWidth, height = this.holder.clientHeight;
    if (!width || !height) return;
    this.canvas.width = Math.round(width * ratio);
    this.canvas.height = Math.round(height * ratio);
    this.canvas.style.width = `${width}px`;
    this.canvas.style.height = `${height}px`;
    const g = this.canvas.getContext("2d");
    g.setTransform(ratio, 0, 0, ratio, 0, 0);
    g.clearRect(0, 0, width, height);
    const box = { left: 55, right: width - 15, top: 28, bottom: height - 40 };
    const js = points.map((p) => p.j).concat(best.map((b) => b.y));
    const [ylo, yhi] = this.yRange(js);
    const xhi = Math.max(10, ...points.map((p) => p.idx), ...best.map((b) => b.x));
    const sx = (x) => box.left + (x / xhi) * (box.right - box.left);
    const sy = (y) => box.bottom - ((Math.min(yhi, y) - ylo) / (yhi - ylo)) * (box.bottom - box.top);
    g.font = "11px system-ui, sans-serif";
    g.strokeStyle = "#e5e7eb";
    g.fillStyle = "#374151";
    g.textAlign = "right";
    for (const t of niceTicks(ylo, yhi, 5)) {
      g.beginPath(); g.moveTo(box.left, sy(t)); g.lineTo(box.right, sy(t)); g.stroke();
      g.fillText(String(t), box.left - 6, sy(t) + 4);
    }
    g.textAlign = "center";
    for (const t of niceTicks(0, xhi, 8)) g.fillText(String(t), sx(t), box.bottom + 15);
    g.fillText("evaluation", (box.left + box.right) / 2, height - 6);
    g.save(); g.translate(14, (box.top + box.bottom) / 2); g.rotate(-Math.PI / 2); g.fillText("J", 0, 0); g.restore();
    g.strokeStyle = "#6b7280";
    g.strokeRect(box.left, box.top, box.right - box.left, box.bottom - box.top);
    const maxGeneration = Math.max(1, ...points.map((p) => p.generation));
    this.screen = [];
    for (const p of points) {
      const x = sx(p.idx), y = sy(p.j);
      this.screen.push({ x, y, point: p });
      if (p.valid) {
        g.fillStyle = viridis(p.generation / maxGeneration);
        g.beginPath(); g.arc(x, y, 2.6, 0, 2 * Math.PI); g.fill();
      } else {
        g.strokeStyle = "#9ca3af";
        g.beginPath(); g.moveTo(x - 3, y - 3); g.lineTo(x + 3, y + 3); g.moveTo(x - 3, y + 3); g.lineTo(x + 3, y - 3); g.stroke();
      }
    }
    if (best.length) {
      g.strokeStyle = "#dc2626"; g.fillStyle = "#dc2626"; g.lineWidth = 2;
      g.beginPath();
      best.forEach((b, i) => {
        if (i === 0) g.moveTo(sx(b.x), sy(b.y));
        else { g.lineTo(sx(b.x), sy(best[i - 1].y)); g.lineTo(sx(b.x), sy(b.y)); }
      });
      g.stroke();
      g.lineWidth = 1;
      for (const b of best) { g.beginPath(); g.arc(sx(b.x), sy(b.y), 3.5, 0, 2 * Math.PI); g.fill(); }
    }
    g.textAlign = "left";
    g.fillStyle = viridis(0.5); g.beginPath(); g.arc(box.left + 8, 14, 3, 0, 2 * Math.PI); g.fill();
    g.fillStyle = "#374151"; g.fillText("J of an evaluation (colour: generation; x: invalid)", box.left + 16, 18);
    g.strokeStyle = "#dc2626"; g.lineWidth = 2; g.beginPath(); g.moveTo(box.left + 330, 14); g.lineTo(box.left + 350, 14); g.stroke();
    g.lineWidth = 1; g.fillText("best of each generation", box.left + 356, 18);
    if (js.some((v) => v > yhi)) g.fillText(`points above J = ${yhi.toFixed(2)} drawn at the top edge`, box.left + 520, 18);
  }

  yRange(values) {
    if (!values.length) return [0, 1.5];
    const sorted = [...values].sort((a, b) => a - b);
    const lo = sorted[0];
    const p98 = sorted[Math.floor(0.98 * (sorted.length - 1))];
    const hi = Math.min(sorted[sorted.length - 1], lo + 3 * Math.max(1e-6, p98 - lo));
    const pad = 0.05 * (hi - lo || 0.1);
    return [lo - pad, hi + pad];
  }

  nearest(event) {
    const rect = this.canvas.getBoundingClientRect();
    const x = event.clientX - rect.left, y = event.clientY - rect.top;
    let found = null, distance = 64;
    for (const s of this.screen) {
      const d = (s.x - x) ** 2 + (s.y - y) ** 2;
      if (d < distance) { distance = d; found = s; }
    }
    return found;
  }

  hover(event) {
    const hit = this.nearest(event);
    if (!hit) { this.tip.style.display = "none"; return; }
    this.tip.textContent = `${hit.point.text}: J = ${hit.point.j.toFixed(4)} (click for traces)`;
    this.tip.style.left = `${hit.x + 10}px`;
    this.tip.style.top = `${hit.y - 10}px`;
    this.tip.style.display = "block";
  }

  // Page coordinates of the k-th point (negative k counts from the end), for tests.
  pointAt(k) {
    const s = this.screen[k < 0 ? this.screen.length + k : k];
    if (!s) return null;
    const rect = this.canvas.getBoundingClientRect();
    return { x: rect.left + s.x, y: rect.top + s.y, idx: s.point.idx };
  }
}
