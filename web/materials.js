// materials.js - the materials editor: one row per material (range, colour, opacity or
// extinction) and, above the rows, the volume's value histogram with the ranges drawn over it,
// so they can be placed by eye and dragged.
//
// The histogram's counts are drawn on a log scale (log(1 + count)): air or background owns
// most voxels and would flatten everything else. Each range is a band in its colour whose
// height shows how dense it is (the opacity of a slab ten voxels thick). On the histogram:
// drag an edge to move it, the inside to move the range, the empty space to add a range.
// Ranges stay (lo, hi] without overlap while dragged: an edge stops at its neighbour, and at the
// ends of the data range (an edge already beyond one is not pushed further out). The list is
// kept in value order. A new range's density comes from the volume (newExtinction). Typed
// numbers are sent as typed: if they are wrong (lo > hi, overlap) the server says so.
//
// Colours: the picker's #rrggbb / 255 is the request's colour, because 8-bit output is
// round(255 v) with no gamma (README "Pixels"), so a dense material of #ff8000 shows as #ff8000.

import { material } from './state.js';
import { drawHistogram, drawIso, drawValueAxis, fmtValue, prepareCanvas } from './plot.js';

const EDGE_PX = 7; // how close to an edge a press grabs it (CSS pixels)
const LOG_MIN = -4; // the value slider spans 10^LOG_MIN .. the kind's maximum, log scale
const SLIDER_STEPS = 1000;
// Colours for new materials, in turn: tissue-like tones that stay apart from each other.
const PALETTE = [[0.9, 0.35, 0.3], [1, 0.97, 0.9], [0.95, 0.75, 0.6], [0.45, 0.65, 1], [0.55, 0.85, 0.45], [0.95, 0.8, 0.3]];

const hex2 = (v) => Math.round(Math.min(1, Math.max(0, v)) * 255).toString(16).padStart(2, '0');
export const colorHex = (c) => '#' + hex2(c[0]) + hex2(c[1]) + hex2(c[2]);
// Four decimals hold any 8-bit level exactly: round(255 * round4(k / 255)) == k.
export const hexColor = (h) => [1, 3, 5].map((i) => Math.round((parseInt(h.slice(i, i + 2), 16) / 255) * 1e4) / 1e4);

// An element with attributes (class, text, on<event> handlers) and children; tf.js uses it too.
export function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const k of kids) e.append(k);
  return e;
}

// Value slider position <-> opacity or extinction.
function sliderMax(kind) {
  return kind === 'opacity' ? Math.log10(0.999) : Math.log10(10);
}
function toSlider(kind, v) {
  if (!(v > 0)) return 0;
  const t = (Math.log10(v) - LOG_MIN) / (sliderMax(kind) - LOG_MIN);
  return Math.round(Math.min(1, Math.max(0, t)) * SLIDER_STEPS);
}
function fromSlider(kind, p) {
  if (p <= 0) return 0;
  const v = Math.pow(10, LOG_MIN + (p / SLIDER_STEPS) * (sliderMax(kind) - LOG_MIN));
  return Number(v.toPrecision(3));
}

export class MaterialsEditor {
  // root: the element to fill; onChange(materials, interactive): interactive is true while a
  // drag goes on (a preview will do) and false when the edit is done.
  constructor(root, { onChange }) {
    this.onChange = onChange;
    this.materials = [];
    this.hist = null; // {lo, hi, counts}
    this.domain = [0, 1];
    this.spacing = 1;
    this.boxVolume = 0; // the volume's box, cubic world units
    this.iso = null; // an isosurface's value, drawn as a dashed line
    this.drag = null;
    this.typingTimer = 0;

    this.canvas = el('canvas', { class: 'hist', id: 'histogram', 'aria-label': 'value histogram with the material ranges; drag to edit' });
    this.readout = el('div', { class: 'hist-readout', id: 'hist-readout' });
    this.list = el('div', { class: 'mat-list', id: 'materials' });
    this.addBtn = el('button', { type: 'button', id: 'mat-add', text: '+ Add material', onclick: () => this.addInGap() });
    root.append(
      el('div', { class: 'hist-wrap' }, this.canvas, this.readout),
      el('p', { class: 'hint' }, 'Drag on the histogram: an edge to move it, a band to shift it, empty space to add a range.'),
      this.list,
      el('div', { class: 'row' }, this.addBtn),
    );
    this.canvas.addEventListener('pointerdown', (e) => this.down(e));
    this.canvas.addEventListener('pointermove', (e) => this.move(e));
    this.canvas.addEventListener('pointerup', (e) => this.up(e));
    this.canvas.addEventListener('pointercancel', (e) => this.up(e));
    this.canvas.addEventListener('pointerleave', () => { if (!this.drag) this.readout.textContent = ''; });
    new ResizeObserver(() => this.draw()).observe(this.canvas);
  }

  // The volume's histogram (or null) and value range; spacing: mean voxel size, for the bands'
  // heights; extent: its box's extent [x, y, z] in world units, for new ranges' density.
  setVolume(hist, range, spacing, extent = null) {
    const bv = Array.isArray(extent) ? extent[0] * extent[1] * extent[2] : 0;
    this.boxVolume = bv > 0 ? bv : 0;
    this.hist = hist && Array.isArray(hist.counts) && hist.counts.length ? hist : null;
    const lo = this.hist ? this.hist.lo : range ? range[0] : 0;
    const hi = this.hist ? this.hist.hi : range ? range[1] : 1;
    this.domain = hi > lo ? [lo, hi] : [lo, lo + 1];
    this.spacing = spacing > 0 ? spacing : 1;
    this.draw();
  }

  setIso(iso) {
    this.iso = Number.isFinite(iso) ? iso : null;
    this.draw();
  }

  set(materials) {
    this.materials = materials.map((m) => ({ ...m, color: [...m.color] }));
    this.renderRows();
    this.draw();
  }

  emit(interactive) {
    this.draw();
    this.onChange(this.materials.map((m) => ({ ...m, color: [...m.color] })), interactive);
  }

  // ---- rows ----

  renderRows() {
    this.list.textContent = '';
    this.materials.forEach((m, i) => this.list.append(this.row(m, i)));
    this.addBtn.disabled = this.materials.length >= 32;
  }

  row(m, i) {
    const r = el('div', { class: 'mat', 'data-index': String(i) });
    const numIn = (cls, v, label) =>
      el('input', { class: cls, type: 'number', step: 'any', value: fmtValue(v), 'aria-label': label, inputmode: 'decimal' });
    const color = el('input', { class: 'mat-color', type: 'color', value: colorHex(m.color), 'aria-label': `material ${i + 1} colour` });
    const lo = numIn('mat-lo', m.lo, `material ${i + 1} range low`);
    const hi = numIn('mat-hi', m.hi, `material ${i + 1} range high`);
    const kind = el('select', { class: 'mat-kind', 'aria-label': `material ${i + 1}: opacity or extinction` },
      el('option', { value: 'opacity', text: 'opacity' }), el('option', { value: 'extinction', text: 'extinction' }));
    kind.value = m.kind;
    const val = numIn('mat-value', m.value, `material ${i + 1} ${m.kind}`);
    val.min = '0';
    const slider = el('input', {
      class: 'mat-slider', type: 'range', min: '0', max: String(SLIDER_STEPS),
      value: String(toSlider(m.kind, m.value)), 'aria-label': `material ${i + 1} ${m.kind} (log scale)`,
    });
    const del = el('button', {
      type: 'button', class: 'mat-del', title: 'remove this material', 'aria-label': `remove material ${i + 1}`, text: '×',
    });

    const typed = (field, input) => {
      const v = input.value.trim() === '' ? NaN : Number(input.value);
      m[field] = v;
      if (field === 'value') slider.value = String(toSlider(m.kind, v));
      this.draw();
      // Each keystroke would be a render: wait for a pause (the last one wins anyway).
      clearTimeout(this.typingTimer);
      this.typingTimer = setTimeout(() => this.emit(false), 300);
    };
    lo.addEventListener('input', () => typed('lo', lo));
    hi.addEventListener('input', () => typed('hi', hi));
    val.addEventListener('input', () => typed('value', val));
    color.addEventListener('input', () => { m.color = hexColor(color.value); this.emit(true); });
    color.addEventListener('change', () => { m.color = hexColor(color.value); this.emit(false); });
    kind.addEventListener('change', () => {
      // Keep what the material looks like: a per-unit opacity a is extinction -ln(1 - a).
      const v = m.value;
      if (Number.isFinite(v) && v >= 0) {
        const w = kind.value === 'extinction' ? -Math.log(1 - Math.min(v, 0.999)) : 1 - Math.exp(-v);
        m.value = Number(w.toPrecision(3));
      }
      m.kind = kind.value;
      val.value = fmtValue(m.value);
      slider.value = String(toSlider(m.kind, m.value));
      val.setAttribute('aria-label', `material ${i + 1} ${m.kind}`);
      this.emit(false);
    });
    slider.addEventListener('input', () => {
      m.value = fromSlider(m.kind, Number(slider.value));
      val.value = fmtValue(m.value);
      this.emit(true);
    });
    slider.addEventListener('change', () => this.emit(false));
    del.addEventListener('click', () => { this.materials.splice(i, 1); this.renderRows(); this.emit(false); });

    r.append(
      el('span', { class: 'mat-n', text: String(i + 1) }), color,
      el('label', { class: 'mat-range' }, lo, el('span', { text: '…' }), hi),
      kind, val, slider, del,
    );
    return r;
  }

  // Marks the row and input a server error names ("materials[1].range"), or clears the marks.
  markField(field) {
    for (const x of this.list.querySelectorAll('.invalid')) x.classList.remove('invalid');
    const m = /^materials\[(\d+)\](?:\.(\w+))?/.exec(field || '');
    if (!m) return;
    const row = this.list.children[Number(m[1])];
    if (!row) return;
    const sel = { range: ['.mat-lo', '.mat-hi'], color: ['.mat-color'], opacity: ['.mat-value'], extinction: ['.mat-value'] }[m[2]] || [];
    row.classList.add('invalid');
    for (const s of sel) row.querySelector(s)?.classList.add('invalid');
  }

  // The first palette colour no material has yet.
  nextColor() {
    const used = new Set(this.materials.map((m) => colorHex(m.color)));
    return [...(PALETTE.find((c) => !used.has(colorHex(c))) || PALETTE[this.materials.length % PALETTE.length])];
  }

  // The extinction of a new range (lo, hi]: a ray through the middle of what the range holds
  // should lose about e^-1 of its light, whatever its share: that region, taken as a ball of
  // its volume f V (f the share of voxels in the range, from the histogram, 0.1 without; V the
  // box's volume), is L = 1.24 (f V)^(1/3) across, and w = 1 / L; at most what makes 4 voxels
  // 90% opaque (a thin band of few voxels still shows), at least 1e-4.
  newExtinction(lo, hi) {
    let f = 0.1;
    if (this.hist) {
      const n = this.hist.counts.length, w = (this.hist.hi - this.hist.lo) / n;
      let inside = 0, total = 0;
      this.hist.counts.forEach((k, b) => {
        const v = this.hist.lo + (b + 0.5) * w;
        total += k;
        if (v > lo && v <= hi) inside += k;
      });
      if (total > 0) f = Math.max(inside / total, 1e-3);
    }
    const V = this.boxVolume > 0 ? this.boxVolume : (100 * this.spacing) ** 3;
    const L = 1.24 * Math.cbrt(f * V);
    const wmax = Math.log(10) / (4 * this.spacing);
    const w = Math.min(wmax, Math.max(1e-4, 1 / L));
    return Number(w.toPrecision(2));
  }

  // Keeps the list in value order (by lo); returns the new index of material m.
  sortMaterials(m) {
    this.materials.sort((a, b) => a.lo - b.lo);
    return this.materials.indexOf(m);
  }

  // A new material in the widest stretch of the value range no material covers.
  addInGap() {
    const [dlo, dhi] = this.domain;
    const taken = this.materials
      .filter((m) => Number.isFinite(m.lo) && Number.isFinite(m.hi))
      .map((m) => [Math.max(dlo, m.lo), Math.min(dhi, m.hi)])
      .sort((a, b) => a[0] - b[0]);
    let best = null, at = dlo;
    for (const [a, b] of [...taken, [dhi, dhi]]) {
      if (a > at && (!best || a - at > best[1] - best[0])) best = [at, a];
      at = Math.max(at, b);
    }
    if (!best) return; // all of it is taken
    const w = best[1] - best[0];
    const lo = this.snap(best[0] + w / 3), hi = this.snap(best[0] + (2 * w) / 3);
    if (!(hi > lo)) return;
    const m = material(lo, hi, this.nextColor(), 'extinction', this.newExtinction(lo, hi));
    this.materials.push(m);
    this.sortMaterials(m);
    this.renderRows();
    this.emit(false);
  }

  // A value at the resolution the histogram can show (1/2000 of the range), as a short number;
  // whole numbers for integer-looking domains.
  snap(v) {
    const [lo, hi] = this.domain;
    const res = (hi - lo) / 2000;
    const p = Math.pow(10, Math.floor(Math.log10(res)));
    const q = p >= 1 ? Math.max(1, Math.round(p)) : p;
    return Number((Math.round(v / q) * q).toPrecision(10));
  }

  // ---- the histogram ----

  x2v(x) {
    const w = this.canvas.clientWidth || 1;
    const [lo, hi] = this.domain;
    return lo + (x / w) * (hi - lo);
  }
  v2x(v) {
    const w = this.canvas.clientWidth || 1;
    const [lo, hi] = this.domain;
    return ((v - lo) / (hi - lo)) * w;
  }

  // What a press at x grabs: {i, part: 'lo' | 'hi' | 'body'} or null.
  hit(x) {
    let best = null, bd = EDGE_PX + 1;
    this.materials.forEach((m, i) => {
      for (const part of ['lo', 'hi']) {
        const d = Math.abs(this.v2x(m[part]) - x);
        if (d < bd) { bd = d; best = { i, part }; }
      }
    });
    if (best) return best;
    const v = this.x2v(x);
    const i = this.materials.findIndex((m) => v > m.lo && v <= m.hi);
    return i >= 0 ? { i, part: 'body' } : null;
  }

  // How far material i's lo may go down and hi up without overlapping another.
  room(i) {
    const m = this.materials[i];
    let below = -Infinity, above = Infinity;
    this.materials.forEach((o, j) => {
      if (j === i) return;
      if (o.hi <= m.lo) below = Math.max(below, o.hi);
      if (o.lo >= m.hi) above = Math.min(above, o.lo);
    });
    return [below, above];
  }

  down(e) {
    if (e.button !== 0) return;
    const x = e.offsetX;
    const h = this.hit(x);
    this.canvas.setPointerCapture(e.pointerId);
    if (h) {
      const m = this.materials[h.i];
      this.drag = { ...h, x0: x, lo0: m.lo, hi0: m.hi, room: this.room(h.i), moved: false };
    } else {
      this.drag = { part: 'new', x0: x, v0: this.snap(this.x2v(x)), i: -1, moved: false };
    }
    e.preventDefault();
  }

  move(e) {
    const x = e.offsetX;
    if (!this.drag) {
      const h = this.hit(x);
      this.canvas.style.cursor = !h ? 'crosshair' : h.part === 'body' ? 'grab' : 'ew-resize';
      this.showReadout(x);
      return;
    }
    const d = this.drag;
    if (!d.moved && Math.abs(x - d.x0) < 3) return;
    d.moved = true;
    const [dlo, dhi] = this.domain;
    const v = Math.min(dhi, Math.max(dlo, this.snap(this.x2v(x))));
    const eps = (this.domain[1] - this.domain[0]) / 2000;
    if (d.part === 'new') {
      let lo = Math.min(d.v0, v), hi = Math.max(d.v0, v);
      if (d.i < 0) {
        if (this.materials.length >= 32 || !(hi > lo)) return;
        d.m = material(lo, hi, this.nextColor(), 'extinction', 0.05);
        this.materials.push(d.m);
        d.i = this.sortMaterials(d.m);
        this.renderRows();
      }
      // Not over a neighbour: the room around the press point.
      const m = this.materials[d.i];
      m.lo = m.hi = d.v0;
      const [below, above] = this.room(d.i);
      m.lo = Math.max(lo, below);
      m.hi = Math.min(hi, above);
      if (!(m.hi > m.lo)) m.hi = m.lo + eps;
      m.value = this.newExtinction(m.lo, m.hi);
    } else {
      const m = this.materials[d.i];
      const [below, above] = d.room;
      // The data range bounds what a drag moves (an end already outside it may stay there).
      const floor = Math.max(below, Math.min(dlo, d.lo0)), ceil = Math.min(above, Math.max(dhi, d.hi0));
      if (d.part === 'lo') m.lo = Math.min(Math.max(v, floor), m.hi - eps);
      else if (d.part === 'hi') m.hi = Math.max(Math.min(v, ceil), m.lo + eps);
      else {
        const dv = this.x2v(x) - this.x2v(d.x0);
        const w = d.hi0 - d.lo0;
        let lo = this.snap(d.lo0 + dv);
        lo = Math.max(Math.min(lo, ceil - w), floor);
        if (lo + w > ceil) lo = d.lo0; // no room to move it
        m.lo = lo;
        m.hi = Number((lo + w).toPrecision(12));
      }
      m.lo = Number(m.lo.toPrecision(10));
      m.hi = Number(m.hi.toPrecision(10));
    }
    this.syncRow(d.i);
    this.showReadout(x);
    this.emit(true);
  }

  up(e) {
    const d = this.drag;
    this.drag = null;
    try { this.canvas.releasePointerCapture(e.pointerId); } catch { /* not captured */ }
    if (d && d.moved) this.emit(false);
  }

  syncRow(i) {
    const row = this.list.children[i];
    if (!row) return;
    const m = this.materials[i];
    row.querySelector('.mat-lo').value = fmtValue(m.lo);
    row.querySelector('.mat-hi').value = fmtValue(m.hi);
    row.querySelector('.mat-value').value = fmtValue(m.value);
    row.querySelector('.mat-slider').value = String(toSlider(m.kind, m.value));
  }

  showReadout(x) {
    const v = this.x2v(x);
    let t = 'value ' + fmtValue(Number(v.toPrecision(4)));
    if (this.hist) {
      const n = this.hist.counts.length;
      const b = Math.min(n - 1, Math.max(0, Math.floor(((v - this.hist.lo) / (this.hist.hi - this.hist.lo)) * n)));
      t += ' · ' + this.hist.counts[b].toLocaleString('en-US') + ' voxels';
    }
    const m = this.materials.findIndex((mm) => v > mm.lo && v <= mm.hi);
    if (m >= 0) t += ' · material ' + (m + 1);
    this.readout.textContent = t;
  }

  draw() {
    const p = prepareCanvas(this.canvas);
    if (!p) return;
    const { g, W, H } = p;
    const axisH = 16, top = 4, plotH = H - axisH - top;
    g.fillStyle = '#0b0d10';
    g.fillRect(0, 0, W, H - axisH);

    // Counts, log scale.
    if (this.hist) {
      drawHistogram(g, this.hist, (v) => this.v2x(v), top, plotH, '#6b7785');
    } else {
      g.fillStyle = '#8a94a0';
      g.font = '12px system-ui, sans-serif';
      g.textAlign = 'center';
      g.fillText('(no histogram)', W / 2, top + plotH - 6);
      g.textAlign = 'start';
    }

    // Material bands: the height is the opacity of a slab ten voxels thick.
    this.materials.forEach((m, i) => {
      if (!(Number.isFinite(m.lo) && Number.isFinite(m.hi))) return;
      const x0 = Math.max(0, this.v2x(m.lo)), x1 = Math.min(W, this.v2x(m.hi));
      if (x1 < 0 || x0 > W) return;
      const w = m.kind === 'opacity' ? -Math.log(1 - Math.min(Math.max(m.value, 0), 0.999999)) : Math.max(m.value, 0);
      const a = 1 - Math.exp(-w * 10 * this.spacing);
      const hh = Math.max(0.08, Number.isFinite(a) ? a : 0) * plotH;
      const [r, gg, b] = m.color.map((v) => Math.round(Math.min(1, Math.max(0, v)) * 255));
      g.fillStyle = `rgba(${r},${gg},${b},0.30)`;
      g.fillRect(x0, top, x1 - x0, plotH);
      g.fillStyle = `rgba(${r},${gg},${b},0.75)`;
      g.fillRect(x0, top + plotH - hh, x1 - x0, hh);
      g.strokeStyle = `rgb(${r},${gg},${b})`;
      g.lineWidth = 2;
      g.beginPath();
      g.moveTo(x0, top); g.lineTo(x0, top + plotH);
      g.moveTo(x1, top); g.lineTo(x1, top + plotH);
      g.stroke();
      g.fillStyle = '#fff';
      g.font = 'bold 11px system-ui, sans-serif';
      if (x1 - x0 > 12) g.fillText(String(i + 1), x0 + 3, top + 12);
    });

    if (this.iso !== null) drawIso(g, this.v2x(this.iso), top, plotH);

    drawValueAxis(g, this.domain, (v) => this.v2x(v), W, H, axisH);
  }
}
