// stats.js - the stats of each frame as the server reports them (README "Stats", the
// X-Cohray-Stats header), and a chart of the last 60 frames' times.
//
// Every number shown carries data-stat="path.in.the.json" so a person (or a test) can tell
// which figure it is; times show to 0.01 ms, counts in full with thousands separators. The
// chart stacks queue + load, render and encode per frame: exact frames (PNG) full width,
// previews (JPEG) as thin bars, so switching the algorithm shows its cost at a glance.

const HISTORY = 60;

export const fmtMs = (v) => (Number.isFinite(v) ? v.toFixed(2) : '–');
export const fmtCount = (v) => (Number.isFinite(v) ? Math.round(v).toLocaleString('en-US') : '–');

function get(o, path) {
  return path.split('.').reduce((x, k) => (x == null ? undefined : x[k]), o);
}

// Rows: label, then [path, kind] cells ('ms' or 'n'), with a unit after some.
const ROWS = [
  ['time ms', [['time_ms.queue', 'ms', 'queue'], ['time_ms.load', 'ms', 'load'], ['time_ms.render', 'ms', 'render'],
    ['time_ms.encode', 'ms', 'encode'], ['time_ms.total', 'ms', 'total']]],
  ['cpu', [['cpu_ms', 'ms', 'cpu ms'], ['threads', 'n', 'threads']]],
  ['rays', [['rays', 'n', 'rays'], ['rays_hit', 'n', 'hit'], ['early_terminated', 'n', 'early stop']]],
  ['cells', [['cells.blank', 'n', 'blank'], ['cells.voxel', 'n', 'voxel'], ['cells.complex', 'n', 'complex']]],
  ['bricks', [['bricks.skipped', 'n', 'skipped'], ['bricks.uniform', 'n', 'uniform']]],
  ['splits', [['splits.computed', 'n', 'computed'], ['splits.reused', 'n', 'reused']]],
  ['tiles', [['tiles.count', 'n', 'count'], ['tiles.min_ms', 'ms', 'min ms'], ['tiles.median_ms', 'ms', 'median ms'],
    ['tiles.max_ms', 'ms', 'max ms']]],
  ['work', [['samples', 'n', 'samples'], ['segments', 'n', 'segments']]],
];

export class StatsPanel {
  constructor(root) {
    this.frames = [];
    this.head = document.createElement('p');
    this.head.className = 'stats-head';
    this.head.id = 'stats-head';
    this.table = document.createElement('div');
    this.table.className = 'stats';
    this.table.id = 'stats';
    this.cells = new Map();
    for (const [label, cells] of ROWS) {
      const row = document.createElement('div');
      row.className = 'stats-row';
      const l = document.createElement('span');
      l.className = 'stats-label';
      l.textContent = label;
      const vals = document.createElement('span');
      vals.className = 'stats-cells';
      row.append(l, vals);
      for (const [path, kind, name] of cells) {
        const c = document.createElement('span');
        c.className = 'stat';
        const v = document.createElement('b');
        v.dataset.stat = path;
        v.dataset.kind = kind;
        v.textContent = '–';
        const n = document.createElement('small');
        n.textContent = name;
        c.append(v, n);
        vals.append(c);
        this.cells.set(path, v);
      }
      this.table.append(row);
    }
    this.chart = document.createElement('canvas');
    this.chart.className = 'chart';
    this.chart.id = 'chart';
    this.chart.setAttribute('aria-label', 'time of the last 60 frames');
    this.legend = document.createElement('p');
    this.legend.className = 'legend';
    this.legend.innerHTML =
      '<i class="sw q"></i>queue+load <i class="sw r"></i>render <i class="sw e"></i>encode · thin bars: previews';
    root.append(this.head, this.table, this.chart, this.legend);
    new ResizeObserver(() => this.drawChart()).observe(this.chart);
  }

  // A frame arrived: stats is the server's JSON (null if the header was missing).
  show({ stats, body, kind, clientMs, bytes }) {
    const alg = stats && stats.algorithm ? stats.algorithm : body.algorithm;
    const split = stats && stats.split && alg === 'coherent' ? ' · ' + stats.split : '';
    this.head.textContent =
      `${body.width}×${body.height} ${body.format.toUpperCase()} · ${alg}${split} · ` +
      `${(bytes / 1024).toFixed(1)} KiB · round trip ${clientMs.toFixed(1)} ms` + (kind === 'preview' ? ' · preview' : '');
    this.head.dataset.kind = kind;
    for (const [path, v] of this.cells) {
      const x = stats ? get(stats, path) : undefined;
      v.textContent = v.dataset.kind === 'ms' ? fmtMs(x) : fmtCount(x);
    }
    if (stats && stats.time_ms) {
      this.frames.push({ t: stats.time_ms, kind });
      if (this.frames.length > HISTORY) this.frames.shift();
    }
    this.drawChart();
  }

  drawChart() {
    const c = this.chart;
    const dpr = window.devicePixelRatio || 1;
    const W = c.clientWidth, H = c.clientHeight;
    if (!W || !H) return;
    c.width = Math.round(W * dpr);
    c.height = Math.round(H * dpr);
    const g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.fillStyle = '#0b0d10';
    g.fillRect(0, 0, W, H);
    const f = this.frames;
    g.fillStyle = '#9aa4b0';
    g.font = '10px system-ui, sans-serif';
    if (!f.length) {
      g.fillText('frame times appear here', 6, 14);
      return;
    }
    const max = Math.max(1, ...f.map((x) => x.t.total || 0));
    // A round top for the scale: 1, 2 or 5 times a power of ten.
    const p = Math.pow(10, Math.floor(Math.log10(max)));
    const top = [1, 2, 5, 10].map((m) => m * p).find((s) => s >= max);
    const padT = 14, plotH = H - padT - 2;
    const slot = W / HISTORY;
    f.forEach((x, i) => {
      const left = W - (f.length - i) * slot;
      const bw = x.kind === 'preview' ? Math.max(1, slot * 0.35) : Math.max(1, slot - 1);
      const off = (slot - 1 - bw) / 2;
      const parts = [
        [(x.t.queue || 0) + (x.t.load || 0), '#7d8794'],
        [x.t.render || 0, '#4da3ff'],
        [x.t.encode || 0, '#ffb347'],
      ];
      let y = H - 2;
      for (const [ms, col] of parts) {
        const h = (ms / top) * plotH;
        g.fillStyle = col;
        g.fillRect(left + off, y - h, bw, h);
        y -= h;
      }
    });
    g.fillStyle = '#9aa4b0';
    g.fillText(`${top} ms`, 4, 10);
    const last = f[f.length - 1].t.total;
    const s = `last ${fmtMs(last)} ms`;
    g.fillText(s, W - g.measureText(s).width - 4, 10);
    g.strokeStyle = '#2a3038';
    g.beginPath();
    g.moveTo(0, padT + 0.5);
    g.lineTo(W, padT + 0.5);
    g.stroke();
  }
}
