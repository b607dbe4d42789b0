// slices.js - axial, coronal and sagittal 2D views of the volume beside the 3D view, from
// GET /api/volumes/{id}/slice (README "HTTP API": resampled exactly, windowed on the server),
// with window / level (right- or middle-drag: horizontal the window, vertical the level; the
// inputs; CT presets), a crosshair linked across the three (press or drag in one view: the
// other two move to that point; the wheel steps through a view's slices), and optionally the
// 3D view clipped at one of the slices.
//
// Which index axis each anatomical plane is comes from the volume's axis code (GET
// /api/volumes orientation.axes: the axis running S/I is axial's normal, A/P coronal's, L/R
// sagittal's); without patient axes k, j and i are taken as axial, coronal and sagittal (a
// z-up head). Views are shown in the radiological convention: axial with the patient's right
// on the left and anterior up, coronal right on the left and superior up, sagittal anterior on
// the left and superior up. The slice image (columns along its first in-plane index axis u,
// rows along the second v, row 0 at index 0) is drawn into the view's canvas at its own size
// through the orientation's flips and transposition (data-map on the canvas says which, for
// tests); the crosshair is drawn on an overlay canvas.
//
// The point is kept in continuous index coordinates [i, j, k]; slices are requested at its
// index along their axis (a fraction is blended exactly by the server). Pure helpers are
// exported for Node's tests.

import { ApiError, errorOf, request } from './api.js';

export const WL_PRESETS = [
  { id: 'full', name: 'full range' },
  { id: 'brain', name: 'CT brain', window: 80, level: 40 },
  { id: 'soft', name: 'CT soft tissue', window: 400, level: 40 },
  { id: 'bone', name: 'CT bone', window: 1800, level: 400 },
  { id: 'lung', name: 'CT lung', window: 1500, level: -600 },
];

// Screen directions each view wants (radiological): the letter toward the screen's right and
// the letter toward its bottom.
const WANT = { axial: ['L', 'P'], coronal: ['L', 'I'], sagittal: ['P', 'I'] };
const OPP = { L: 'R', R: 'L', A: 'P', P: 'A', S: 'I', I: 'S' };
const PAIR = { L: 'x', R: 'x', A: 'y', P: 'y', S: 'z', I: 'z' };

// The index axis of each plane's normal and the in-plane axes (u, v) of its slice image
// (core/slice.h: axis 0 -> (j, k), 1 -> (i, k), 2 -> (i, j)).
export const planeAxes = (axis) => (axis === 0 ? [1, 2] : axis === 1 ? [0, 2] : [0, 1]);

// For an axis code ("LPS", or null without patient axes): {axial, coronal, sagittal} -> {axis,
// map}, map = [su, sv, transpose]: without transpose the image's u axis runs across the screen
// (su = 1: to the right, -1: to the left) and v down it (sv = 1: down, -1: up); with transpose
// u runs down (su) and v across (sv).
export function viewLayout(code) {
  const out = {};
  const ok = typeof code === 'string' && code.length === 3;
  for (const name of ['axial', 'coronal', 'sagittal']) {
    if (!ok) {
      const axis = { axial: 2, coronal: 1, sagittal: 0 }[name];
      // Without patient axes: u to the right, v down for axial; v (k) up for the others.
      out[name] = { axis, map: [1, name === 'axial' ? 1 : -1, false] };
      continue;
    }
    const normal = { axial: 'z', coronal: 'y', sagittal: 'x' }[name];
    const axis = [...code].findIndex((c) => PAIR[c] === normal);
    const [ua, va] = planeAxes(axis);
    const [right, down] = WANT[name];
    const cu = code[ua], cv = code[va];
    if (PAIR[cu] === PAIR[right]) out[name] = { axis, map: [cu === right ? 1 : -1, cv === down ? 1 : -1, false] };
    else out[name] = { axis, map: [cu === down ? 1 : -1, cv === right ? 1 : -1, true] };
  }
  return out;
}

// Where image pixel (x, y) of a w x h slice lands on the view's canvas (cw x ch, the
// transposed size when map[2]), and back.
export function imageToView(map, w, h, x, y) {
  const [sx, sy, tr] = map;
  const a = sx > 0 ? x : w - 1 - x, b = sy > 0 ? y : h - 1 - y;
  return tr ? [b, a] : [a, b];
}

// The canvas transform (ctx.setTransform arguments) that draws the image through the map.
function transformOf(map, w, h) {
  const [su, sv, tr] = map;
  // Without transposition: X = su x (+ w when flipped), Y = sv y (+ h when flipped).
  if (!tr) return [su, 0, 0, sv, su > 0 ? 0 : w, sv > 0 ? 0 : h];
  // Transposed: X = sv y (+ h), Y = su x (+ w).
  return [0, su, sv, 0, sv > 0 ? 0 : h, su > 0 ? 0 : w];
}

export class SliceViews {
  // root: the element to fill; getVolume() -> the loaded entry (or null); onClip(axis, t | null):
  // clip the 3D view at that index plane (t: fraction along the axis) or not.
  constructor(root, { getVolume, onClip }) {
    this.root = root;
    this.getVolume = getVolume;
    this.onClip = onClip;
    this.entry = null;
    this.point = [0, 0, 0];
    this.window = 1;
    this.level = 0;
    this.layout = viewLayout(null);
    this.views = {};
    this.seq = 0;
    this.clipPlane = '';
    for (const name of ['axial', 'coronal', 'sagittal']) {
      const fig = document.createElement('figure');
      fig.className = 'slice-view';
      const wrap = document.createElement('div');
      wrap.className = 'slice-wrap';
      const img = document.createElement('canvas');
      img.className = 'slice-img';
      img.id = `slice-${name}`;
      img.setAttribute('aria-label', `${name} slice: press to move the crosshair, wheel to step, right-drag for window and level`);
      const over = document.createElement('canvas');
      over.className = 'slice-over';
      wrap.append(img, over);
      const cap = document.createElement('figcaption');
      cap.id = `slice-${name}-cap`;
      fig.append(wrap, cap);
      root.append(fig);
      const v = { name, img, over, cap, bitmap: null, w: 0, h: 0, ctrl: null };
      this.views[name] = v;
      img.addEventListener('pointerdown', (e) => this.down(v, e));
      img.addEventListener('pointermove', (e) => this.move(v, e));
      img.addEventListener('pointerup', (e) => this.up(v, e));
      img.addEventListener('pointercancel', (e) => this.up(v, e));
      img.addEventListener('contextmenu', (e) => e.preventDefault());
      img.addEventListener('wheel', (e) => this.wheel(v, e), { passive: false });
    }
    this.onWL = () => {};
    new ResizeObserver(() => { for (const v of Object.values(this.views)) this.drawOverlay(v); }).observe(root);
  }

  // A new volume (its entry): the point to its centre, the window to its range.
  setVolume(entry) {
    this.entry = entry && entry.loaded ? entry : null;
    if (!this.entry) return;
    this.point = this.entry.dims.map((n) => (n - 1) / 2);
    const [lo, hi] = this.entry.range;
    this.window = hi > lo ? hi - lo : 1;
    this.level = (lo + hi) / 2;
    this.layout = viewLayout(this.entry.orientation && this.entry.orientation.known ? this.entry.orientation.axes : null);
    this.refresh();
  }

  setWL(window, level) {
    if (!(window > 0) || !Number.isFinite(level)) return;
    this.window = window;
    this.level = level;
    this.refresh();
  }

  // Sets the point (index coordinates), clamped into the volume; refreshes the views.
  setPoint(p) {
    if (!this.entry) return;
    this.point = p.map((x, a) => Math.min(this.entry.dims[a] - 1, Math.max(0, x)));
    this.refresh();
    if (this.clipPlane) this.clipChanged();
  }

  clipChanged() {
    if (!this.entry) return;
    const lay = this.layout[this.clipPlane];
    this.onClip(lay ? lay.axis : -1, lay ? this.point[lay.axis] / (this.entry.dims[lay.axis] - 1) : null);
  }

  setClipPlane(name) {
    this.clipPlane = name;
    this.clipChanged();
  }

  refresh() {
    for (const v of Object.values(this.views)) this.load(v);
  }

  url(v) {
    const lay = this.layout[v.name];
    const idx = Number(this.point[lay.axis].toFixed(3));
    const q = new URLSearchParams({ axis: 'xyz'[lay.axis], index: String(idx), window: String(Number(this.window.toPrecision(6))), level: String(Number(this.level.toPrecision(6))) });
    return `/api/volumes/${encodeURIComponent(this.entry.id)}/slice?${q}`;
  }

  async load(v) {
    if (!this.entry || this.root.hidden) return;
    const url = this.url(v);
    if (v.url === url) { this.drawOverlay(v); return; }
    if (v.ctrl) v.ctrl.abort();
    const ctrl = new AbortController();
    v.ctrl = ctrl;
    v.url = url;
    try {
      const res = await request(url, { signal: ctrl.signal });
      if (!res.ok) throw await errorOf(res);
      const blob = new Blob([await res.arrayBuffer()], { type: 'image/png' });
      const bm = await createImageBitmap(blob);
      if (v.ctrl !== ctrl) { bm.close(); return; }
      v.ctrl = null;
      if (v.bitmap) v.bitmap.close();
      v.bitmap = bm;
      v.w = bm.width;
      v.h = bm.height;
      this.draw(v);
      v.img.dataset.src = url;
      v.img.dataset.loaded = String(Number(v.img.dataset.loaded || 0) + 1);
    } catch (e) {
      if (e && e.name === 'AbortError') return;
      if (v.ctrl === ctrl) v.ctrl = null;
      v.url = '';
      v.cap.textContent = `${v.name}: ${e instanceof ApiError ? e.message : e}`;
    }
  }

  draw(v) {
    const lay = this.layout[v.name];
    const [cw, ch] = lay.map[2] ? [v.h, v.w] : [v.w, v.h];
    const c = v.img;
    if (c.width !== cw || c.height !== ch) { c.width = cw; c.height = ch; }
    const g = c.getContext('2d');
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.clearRect(0, 0, cw, ch);
    g.setTransform(...transformOf(lay.map, v.w, v.h));
    g.imageSmoothingEnabled = false;
    g.drawImage(v.bitmap, 0, 0);
    g.setTransform(1, 0, 0, 1, 0, 0);
    c.dataset.map = JSON.stringify(lay.map);
    c.dataset.axis = 'xyz'[lay.axis];
    c.dataset.index = String(Number(this.point[lay.axis].toFixed(3)));
    this.drawOverlay(v);
  }

  // The point's position on view v's canvas (canvas pixels), and back from a canvas position.
  pointOnView(v) {
    const lay = this.layout[v.name];
    const [ua, va] = planeAxes(lay.axis);
    const nu = this.entry.dims[ua], nv = this.entry.dims[va];
    const x = v.w > 1 ? (this.point[ua] * (v.w - 1)) / (nu - 1) : 0;
    const y = v.h > 1 ? (this.point[va] * (v.h - 1)) / (nv - 1) : 0;
    return imageToView(lay.map, v.w, v.h, x, y);
  }

  viewToPoint(v, X, Y) {
    const lay = this.layout[v.name];
    const [sx, sy, tr] = lay.map;
    let [a, b] = tr ? [Y, X] : [X, Y];
    const x = sx > 0 ? a : v.w - 1 - a, y = sy > 0 ? b : v.h - 1 - b;
    const [ua, va] = planeAxes(lay.axis);
    const p = [...this.point];
    p[ua] = (x * (this.entry.dims[ua] - 1)) / Math.max(1, v.w - 1);
    p[va] = (y * (this.entry.dims[va] - 1)) / Math.max(1, v.h - 1);
    return p;
  }

  // Sizes the view's canvas to fill its box, aspect kept, and the overlay over it.
  fit(v) {
    const box = v.img.parentElement.getBoundingClientRect();
    if (!box.width || !box.height || !v.img.width) return;
    const k = Math.min(box.width / v.img.width, box.height / v.img.height);
    const w = Math.floor(v.img.width * k), h = Math.floor(v.img.height * k);
    for (const c of [v.img, v.over]) {
      c.style.width = w + 'px';
      c.style.height = h + 'px';
    }
    v.over.style.left = Math.round((box.width - w) / 2) + 'px';
    v.over.style.top = Math.round((box.height - h) / 2) + 'px';
  }

  drawOverlay(v) {
    if (!v.bitmap || !this.entry) return;
    this.fit(v);
    const o = v.over, r = v.img.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const W = Math.max(1, Math.round(r.width * dpr)), H = Math.max(1, Math.round(r.height * dpr));
    if (o.width !== W || o.height !== H) { o.width = W; o.height = H; }
    const g = o.getContext('2d');
    g.clearRect(0, 0, W, H);
    const [X, Y] = this.pointOnView(v);
    const kx = W / v.img.width, ky = H / v.img.height;
    const px = (X + 0.5) * kx, py = (Y + 0.5) * ky;
    g.strokeStyle = 'rgba(255, 210, 60, 0.85)';
    g.lineWidth = dpr;
    g.beginPath();
    g.moveTo(px, 0); g.lineTo(px, H);
    g.moveTo(0, py); g.lineTo(W, py);
    g.stroke();
    const lay = this.layout[v.name];
    const n = this.entry.dims[lay.axis];
    v.cap.textContent = `${v.name} · ${'ijk'[lay.axis]} ${Number(this.point[lay.axis].toFixed(2))} / ${n - 1}`;
  }

  canvasPos(v, e) {
    const r = v.img.getBoundingClientRect();
    return [((e.clientX - r.left) / r.width) * v.img.width - 0.5, ((e.clientY - r.top) / r.height) * v.img.height - 0.5];
  }

  down(v, e) {
    if (!this.entry || !v.bitmap) return;
    v.img.setPointerCapture(e.pointerId);
    const wl = e.button === 1 || e.button === 2;
    v.drag = { wl, x0: e.clientX, y0: e.clientY, w0: this.window, l0: this.level };
    if (!wl) this.setPoint(this.viewToPoint(v, ...this.canvasPos(v, e)));
    e.preventDefault();
  }

  move(v, e) {
    const d = v.drag;
    if (!d) return;
    if (d.wl) {
      // A drag across the view's width changes the window by the whole value range.
      const [lo, hi] = this.entry.range;
      const k = (hi - lo) / Math.max(100, v.img.getBoundingClientRect().width);
      const w = Math.max(1e-6 * (hi - lo || 1), d.w0 + (e.clientX - d.x0) * k);
      const l = d.l0 - (e.clientY - d.y0) * k;
      this.setWL(Number(w.toPrecision(4)), Number(l.toPrecision(4)));
      this.onWL(this.window, this.level);
    } else {
      this.setPoint(this.viewToPoint(v, ...this.canvasPos(v, e)));
    }
  }

  up(v, e) {
    v.drag = null;
    try { v.img.releasePointerCapture(e.pointerId); } catch { /* not captured */ }
  }

  wheel(v, e) {
    if (!this.entry) return;
    e.preventDefault();
    const lay = this.layout[v.name];
    const p = [...this.point];
    p[lay.axis] = Math.round(p[lay.axis]) + (e.deltaY > 0 ? -1 : 1);
    this.setPoint(p);
  }
}
