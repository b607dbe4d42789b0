// tf.js - the transfer-function editor, as in 3D Slicer's Volume Rendering module and ParaView's
// colour map editor: a piecewise-linear opacity curve drawn over the volume's histogram (log
// counts), and below it a colour bar with its colour points.
//
// Opacity curve: press on empty space to add a point there (and drag it on), press a point to
// drag it (value and opacity; its value stays between its neighbours, so the points stay in
// order), double-click a point or press Delete to remove it. The opacity axis is drawn on a
// square-root scale (y = sqrt(a)) so that the small opacities of soft tissue and MR, where most
// of the editing is, get room. Colour bar: press to add a colour point (the colour there) or to
// pick one and drag it; the colour input sets the picked point's colour. The value axis is the
// histogram's (the volume's range), as in the materials editor. An isosurface's value is drawn
// as a dashed line. Values are the volume's data units, opacities per unit_distance world units
// (README "What the fields mean").

import { colorHex, hexColor, el } from './materials.js';
import { evalPoints } from './tfpresets.js';
import { drawHistogram, drawIso, drawValueAxis, fmtValue, prepareCanvas } from './plot.js';

const HIT_PX = 9;
const MAX_POINTS = 32; // the API's limit per list

const r6 = (x) => Number(x.toPrecision(6));
const clamp = (x, lo, hi) => (x < lo ? lo : x > hi ? hi : x);

export class TfEditor {
  // root: the element to fill; onChange(tf, interactive) as the materials editor's.
  constructor(root, { onChange }) {
    this.onChange = onChange;
    this.tf = null;
    this.hist = null;
    this.domain = [0, 1];
    this.iso = null;
    this.sel = null; // {list: 'opacity' | 'color', i}
    this.drag = null;

    this.canvas = el('canvas', { class: 'tf-curve', id: 'tf-canvas', tabindex: '0', 'aria-label': 'opacity curve over the histogram: press to add or drag a point, double-click or Delete removes it' });
    this.bar = el('canvas', { class: 'tf-bar', id: 'tf-bar', 'aria-label': 'colour bar: press to add or pick a colour point' });
    this.readout = el('div', { class: 'hist-readout', id: 'tf-readout' });
    this.selText = el('span', { class: 'tf-sel', id: 'tf-sel', text: 'no point picked' });
    this.colorIn = el('input', { type: 'color', id: 'tf-color', 'aria-label': 'colour of the picked colour point', disabled: '' });
    this.delBtn = el('button', { type: 'button', id: 'tf-del', text: 'Delete point', disabled: '' });
    this.unitIn = el('input', { type: 'number', id: 'tf-unit', step: 'any', min: '0', inputmode: 'decimal', 'aria-label': 'opacity unit distance' });
    root.append(
      el('div', { class: 'hist-wrap' }, this.canvas, this.readout),
      this.bar,
      el('div', { class: 'row wrap tf-row' }, this.selText, this.colorIn, this.delBtn,
        el('label', { class: 'field' }, el('span', { text: 'opacity per (world units)' }), this.unitIn)),
      el('p', { class: 'hint' }, 'Press on the curve\'s space to add a point, drag a point to move it, double-click (or Delete) removes it; press the colour bar to add or pick a colour point.'),
    );
    const c = this.canvas;
    c.addEventListener('pointerdown', (e) => this.down(e, 'opacity'));
    c.addEventListener('pointermove', (e) => this.move(e));
    c.addEventListener('pointerup', (e) => this.up(e));
    c.addEventListener('pointercancel', (e) => this.up(e));
    c.addEventListener('dblclick', (e) => this.dbl(e));
    c.addEventListener('keydown', (e) => {
      if ((e.key === 'Delete' || e.key === 'Backspace') && this.sel) { e.preventDefault(); this.remove(); }
    });
    c.addEventListener('pointerleave', () => { if (!this.drag) this.readout.textContent = ''; });
    this.bar.addEventListener('pointerdown', (e) => this.down(e, 'color'));
    this.bar.addEventListener('pointermove', (e) => this.move(e));
    this.bar.addEventListener('pointerup', (e) => this.up(e));
    this.bar.addEventListener('pointercancel', (e) => this.up(e));
    this.colorIn.addEventListener('input', () => this.setColor(true));
    this.colorIn.addEventListener('change', () => this.setColor(false));
    this.delBtn.addEventListener('click', () => this.remove());
    let t = 0;
    this.unitIn.addEventListener('input', () => {
      clearTimeout(t);
      t = setTimeout(() => {
        if (!this.tf) return;
        this.tf.unit_distance = this.unitIn.value.trim() === '' ? NaN : Number(this.unitIn.value);
        this.emit(false);
      }, 300);
    });
    new ResizeObserver(() => this.draw()).observe(this.canvas);
  }

  setVolume(hist, range) {
    this.hist = hist && Array.isArray(hist.counts) && hist.counts.length ? hist : null;
    const lo = this.hist ? this.hist.lo : range ? range[0] : 0;
    const hi = this.hist ? this.hist.hi : range ? range[1] : 1;
    this.domain = hi > lo ? [lo, hi] : [lo, lo + 1];
    this.draw();
  }

  set(tf) {
    this.tf = tf ? { color: tf.color.map((p) => [...p]), opacity: tf.opacity.map((p) => [...p]), unit_distance: tf.unit_distance } : null;
    if (this.sel && (!this.tf || !this.tf[this.sel.list][this.sel.i])) this.sel = null;
    if (document.activeElement !== this.unitIn) this.unitIn.value = this.tf ? fmtValue(this.tf.unit_distance) : '';
    this.showSel();
    this.draw();
  }

  setIso(iso) {
    this.iso = Number.isFinite(iso) ? iso : null;
    this.draw();
  }

  emit(interactive) {
    this.draw();
    this.showSel();
    if (this.tf) this.onChange({ color: this.tf.color.map((p) => [...p]), opacity: this.tf.opacity.map((p) => [...p]), unit_distance: this.tf.unit_distance }, interactive);
  }

  // ---- geometry ----

  x2v(x, c = this.canvas) {
    const [lo, hi] = this.domain;
    return lo + (x / (c.clientWidth || 1)) * (hi - lo);
  }
  v2x(v, c = this.canvas) {
    const [lo, hi] = this.domain;
    return ((v - lo) / (hi - lo)) * (c.clientWidth || 1);
  }
  plot() {
    const H = this.canvas.clientHeight || 1;
    return { top: 6, h: H - 6 - 16 };
  }
  a2y(a) {
    const { top, h } = this.plot();
    return top + h * (1 - Math.sqrt(clamp(a, 0, 1)));
  }
  y2a(y) {
    const { top, h } = this.plot();
    const s = clamp(1 - (y - top) / h, 0, 1);
    return s * s;
  }

  hitPoint(list, x, y) {
    if (!this.tf) return -1;
    let best = -1, bd = HIT_PX;
    this.tf[list].forEach((p, i) => {
      const d = list === 'opacity' ? Math.hypot(this.v2x(p[0]) - x, this.a2y(p[1]) - y) : Math.abs(this.v2x(p[0], this.bar) - x);
      if (d < bd) { bd = d; best = i; }
    });
    return best;
  }

  // ---- editing ----

  down(e, list) {
    if (!this.tf || e.button !== 0) return;
    const c = list === 'opacity' ? this.canvas : this.bar;
    const x = e.offsetX, y = e.offsetY;
    let i = this.hitPoint(list, x, y);
    const pts = this.tf[list];
    if (i < 0) {
      if (pts.length >= MAX_POINTS) return;
      const v = r6(this.x2v(x, c));
      const p = list === 'opacity' ? [v, r6(this.y2a(y))] : [v, ...evalPoints(this.tf.color, v).map(r6)];
      i = pts.findIndex((q) => q[0] > v);
      if (i < 0) i = pts.length;
      pts.splice(i, 0, p);
      this.sel = { list, i };
      this.emit(true);
    }
    this.sel = { list, i };
    this.drag = { list, i, c, x0: x, y0: y, moved: false, added: false };
    c.setPointerCapture(e.pointerId);
    if (list === 'opacity') this.canvas.focus({ preventScroll: true });
    this.showSel();
    this.draw();
    e.preventDefault();
  }

  move(e) {
    const d = this.drag;
    if (!d) {
      if (e.currentTarget === this.canvas) this.showReadout(e.offsetX);
      return;
    }
    const x = e.offsetX, y = e.offsetY;
    if (!d.moved && Math.hypot(x - d.x0, y - d.y0) < 2) return;
    d.moved = true;
    const pts = this.tf[d.list];
    const p = pts[d.i];
    const lo = d.i > 0 ? pts[d.i - 1][0] : -Infinity, hi = d.i < pts.length - 1 ? pts[d.i + 1][0] : Infinity;
    p[0] = r6(clamp(this.x2v(x, d.c), lo, hi));
    if (d.list === 'opacity') p[1] = r6(this.y2a(y));
    if (d.c === this.canvas) this.showReadout(x);
    this.emit(true);
  }

  up(e) {
    const d = this.drag;
    this.drag = null;
    try { e.currentTarget.releasePointerCapture(e.pointerId); } catch { /* not captured */ }
    if (d) this.emit(false);
  }

  dbl(e) {
    const i = this.hitPoint('opacity', e.offsetX, e.offsetY);
    if (i < 0) return;
    this.sel = { list: 'opacity', i };
    this.remove();
  }

  remove() {
    if (!this.tf || !this.sel) return;
    const pts = this.tf[this.sel.list];
    if (pts.length <= 1) return; // the API needs a point in each list
    pts.splice(this.sel.i, 1);
    this.sel = null;
    this.emit(false);
  }

  setColor(interactive) {
    if (!this.tf || !this.sel || this.sel.list !== 'color') return;
    const p = this.tf.color[this.sel.i];
    if (!p) return;
    const [r, g, b] = hexColor(this.colorIn.value);
    p[1] = r, p[2] = g, p[3] = b;
    this.emit(interactive);
  }

  showSel() {
    const s = this.sel && this.tf ? this.tf[this.sel.list][this.sel.i] : null;
    this.delBtn.disabled = !s || this.tf[this.sel.list].length <= 1;
    this.colorIn.disabled = !s || this.sel.list !== 'color';
    if (!s) {
      this.selText.textContent = 'no point picked';
      return;
    }
    if (this.sel.list === 'opacity') this.selText.textContent = `opacity point ${this.sel.i + 1}: value ${fmtValue(s[0])}, opacity ${fmtValue(s[1])}`;
    else {
      this.selText.textContent = `colour point ${this.sel.i + 1}: value ${fmtValue(s[0])}`;
      if (document.activeElement !== this.colorIn) this.colorIn.value = colorHex(s.slice(1));
    }
  }

  showReadout(x) {
    const v = this.x2v(x);
    let t = 'value ' + fmtValue(Number(v.toPrecision(4)));
    if (this.hist) {
      const n = this.hist.counts.length;
      const b = clamp(Math.floor(((v - this.hist.lo) / (this.hist.hi - this.hist.lo)) * n), 0, n - 1);
      t += ' · ' + this.hist.counts[b].toLocaleString('en-US') + ' voxels';
    }
    if (this.tf) t += ' · opacity ' + fmtValue(Number(evalPoints(this.tf.opacity, v)[0].toPrecision(3)));
    this.readout.textContent = t;
  }

  // ---- drawing ----

  draw() {
    this.drawCurve();
    this.drawBar();
  }

  drawCurve() {
    const p = prepareCanvas(this.canvas);
    if (!p) return;
    const { g, W, H } = p;
    const { top, h } = this.plot();
    g.fillStyle = '#0b0d10';
    g.fillRect(0, 0, W, H - 16);
    if (this.hist) drawHistogram(g, this.hist, (v) => this.v2x(v), top, h, '#4a5360');
    // Opacity grid: 0.01, 0.1, 0.25, 0.5, 1 on the square-root scale.
    g.font = '10px system-ui, sans-serif';
    g.fillStyle = '#6b7785';
    g.strokeStyle = 'rgba(255,255,255,0.08)';
    g.lineWidth = 1;
    for (const a of [0.01, 0.1, 0.25, 0.5, 1]) {
      const y = Math.round(this.a2y(a)) + 0.5;
      g.beginPath(); g.moveTo(0, y); g.lineTo(W, y); g.stroke();
      g.fillText(String(a), W - 26, y + (a === 1 ? 10 : -2));
    }
    if (this.tf) {
      const pts = this.tf.opacity;
      // The curve, filled with the colour function under it.
      const grad = g.createLinearGradient(0, 0, W, 0);
      const [lo, hi] = this.domain;
      for (const c of this.tf.color) {
        const t = (c[0] - lo) / (hi - lo);
        if (t >= 0 && t <= 1) grad.addColorStop(t, colorHex(c.slice(1)));
      }
      const ends = [evalPoints(this.tf.color, lo), evalPoints(this.tf.color, hi)];
      grad.addColorStop(0, colorHex(ends[0]));
      grad.addColorStop(1, colorHex(ends[1]));
      g.beginPath();
      g.moveTo(0, this.a2y(0));
      g.lineTo(0, this.a2y(evalPoints(pts, lo)[0]));
      for (const q of pts) g.lineTo(this.v2x(q[0]), this.a2y(q[1]));
      g.lineTo(W, this.a2y(evalPoints(pts, hi)[0]));
      g.lineTo(W, this.a2y(0));
      g.closePath();
      g.globalAlpha = 0.35;
      g.fillStyle = grad;
      g.fill();
      g.globalAlpha = 1;
      g.beginPath();
      g.moveTo(0, this.a2y(evalPoints(pts, lo)[0]));
      for (const q of pts) g.lineTo(this.v2x(q[0]), this.a2y(q[1]));
      g.lineTo(W, this.a2y(evalPoints(pts, hi)[0]));
      g.strokeStyle = '#e8edf2';
      g.lineWidth = 1.5;
      g.stroke();
      pts.forEach((q, i) => {
        const on = this.sel && this.sel.list === 'opacity' && this.sel.i === i;
        g.beginPath();
        g.arc(this.v2x(q[0]), this.a2y(q[1]), on ? 5.5 : 4.5, 0, 2 * Math.PI);
        g.fillStyle = on ? '#4da3ff' : '#fff';
        g.fill();
        g.strokeStyle = '#0b0d10';
        g.stroke();
      });
    }
    if (this.iso !== null) drawIso(g, this.v2x(this.iso), top, h);
    drawValueAxis(g, this.domain, (v) => this.v2x(v), W, H, 16);
  }

  drawBar() {
    const p = prepareCanvas(this.bar);
    if (!p) return;
    const { g, W, H } = p;
    if (!this.tf) return;
    const bh = H - 8;
    for (let x = 0; x < W; x++) {
      g.fillStyle = colorHex(evalPoints(this.tf.color, this.x2v(x + 0.5, this.bar)));
      g.fillRect(x, 0, 1, bh);
    }
    this.tf.color.forEach((q, i) => {
      const x = this.v2x(q[0], this.bar);
      const on = this.sel && this.sel.list === 'color' && this.sel.i === i;
      g.beginPath();
      g.moveTo(x, bh - 7); g.lineTo(x - 5, H); g.lineTo(x + 5, H); g.closePath();
      g.fillStyle = colorHex(q.slice(1));
      g.fill();
      g.strokeStyle = on ? '#4da3ff' : '#fff';
      g.lineWidth = on ? 2 : 1;
      g.stroke();
    });
  }
}
