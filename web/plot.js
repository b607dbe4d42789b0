// plot.js - what the materials editor and the transfer-function editor draw alike over a value
// axis: a canvas sized to its box, the volume's histogram as bars of log(1 + count), an isosurface's value as a dashed line,
// and the value axis's ticks and labels. Each takes the 2D context and v2x, the editor's map
// from a data value to a canvas x.

// Number text: short, without float noise (0.30000000000000004 -> 0.3); 3 significant digits
// in exponent form beyond 1e5 and below 1e-3.
export function fmtValue(v) {
  if (!Number.isFinite(v)) return String(v);
  if (v === 0) return '0';
  const a = Math.abs(v);
  if (a >= 1e5 || a < 1e-3) return v.toPrecision(3);
  return String(Number(v.toPrecision(6)));
}

// Sizes canvas c's backing store to its CSS box at the device's pixel ratio and clears it; its
// 2D context (in CSS pixels) and size, or null while it has no box (hidden).
export function prepareCanvas(c) {
  const dpr = window.devicePixelRatio || 1;
  const W = c.clientWidth, H = c.clientHeight;
  if (!W || !H) return null;
  if (c.width !== Math.round(W * dpr) || c.height !== Math.round(H * dpr)) {
    c.width = Math.round(W * dpr);
    c.height = Math.round(H * dpr);
  }
  const g = c.getContext('2d');
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, W, H);
  return { g, W, H };
}

// Nice tick values in [lo, hi], about n of them.
function ticks(lo, hi, n) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / n;
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map((m) => m * p).find((s) => s >= raw) || 10 * p;
  const out = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) out.push(Number(t.toPrecision(12)));
  return out;
}

// The histogram {lo, hi, counts} as bars filling the plot [top, top + h], log scale: air or
// background owns most voxels, and a linear scale would flatten everything else.
export function drawHistogram(g, hist, v2x, top, h, fill) {
  const n = hist.counts.length;
  let max = 0;
  for (const k of hist.counts) max = Math.max(max, Math.log1p(k));
  g.fillStyle = fill;
  const x0 = v2x(hist.lo), bw = (v2x(hist.hi) - x0) / n;
  for (let b = 0; b < n; b++) {
    const k = hist.counts[b];
    if (!k) continue;
    const hh = max > 0 ? (Math.log1p(k) / max) * h : 0;
    g.fillRect(x0 + b * bw, top + h - hh, Math.max(1, bw - (bw > 3 ? 0.5 : 0)), hh);
  }
}

// The isosurface's value as a dashed vertical line over the plot [top, top + h].
export function drawIso(g, x, top, h) {
  const xi = Math.round(x) + 0.5;
  g.setLineDash([4, 3]);
  g.strokeStyle = '#f2c14e';
  g.lineWidth = 1.5;
  g.beginPath(); g.moveTo(xi, top); g.lineTo(xi, top + h); g.stroke();
  g.setLineDash([]);
}

// Ticks and labels of the value axis along the canvas's bottom axisH pixels (W wide, H high),
// about one per 70 pixels over domain [lo, hi].
export function drawValueAxis(g, domain, v2x, W, H, axisH) {
  g.fillStyle = '#9aa4b0';
  g.font = '10px system-ui, sans-serif';
  g.textBaseline = 'top';
  for (const t of ticks(domain[0], domain[1], Math.max(2, Math.floor(W / 70)))) {
    const x = v2x(t);
    g.fillRect(x, H - axisH, 1, 3);
    const s = fmtValue(t);
    const tw = g.measureText(s).width;
    g.fillText(s, Math.min(W - tw, Math.max(0, x - tw / 2)), H - axisH + 4);
  }
  g.textBaseline = 'alphabetic';
}
