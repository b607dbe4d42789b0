// clip.js - the clipping panel: a crop box set by six sliders in the volume's own index axes,
// and up to four clip planes (one across the view direction moved by a slider, and one per index
// axis, each with its position and which side it keeps). The API takes both in world
// coordinates (README "The request": crop, clip_planes; patient millimetres for a placed
// volume), so the panel converts through the volume's index -> world matrix (GET /api/volumes
// orientation.index_to_world): the crop box is the world bounding box of the index sub-box
// (exactly that sub-box for a volume whose axes are the world's, as scanners store them), an
// axis plane is an index plane {index_a = t} (its normal the gradient of index a, row a of the
// matrix's inverse), the view plane keeps what lies beyond it seen from the eye. A plane keeps
// the side its normal points to (VTK's convention, as the server's).
//
// The pure geometry is exported for Node's tests; ClipPanel is the DOM side.

import { frame, vec } from './camera.js';
import { fmtValue } from './plot.js';

const r6 = (x) => Number(x.toPrecision(6));

// {M (3x3, columns the index steps), Minv, o (origin), n (dims), c (world box centre), R (half
// its diagonal), patient} of a loaded volume entry.
export function geometry(entry) {
  const n = entry.dims;
  const o4 = entry.orientation && Array.isArray(entry.orientation.index_to_world) ? entry.orientation.index_to_world : null;
  const M = o4 ? [0, 1, 2].map((r) => [0, 1, 2].map((c) => o4[r][c])) : [[entry.spacing[0], 0, 0], [0, entry.spacing[1], 0], [0, 0, entry.spacing[2]]];
  const o = o4 ? [o4[0][3], o4[1][3], o4[2][3]] : [0, 0, 0];
  const Minv = inverse3(M);
  const wb = entry.orientation && entry.orientation.world_box;
  const lo = wb ? wb[0] : [0, 1, 2].map((a) => Math.min(o[a], o[a] + M[a][0] * (n[0] - 1) + M[a][1] * (n[1] - 1) + M[a][2] * (n[2] - 1)));
  const hi = wb ? wb[1] : [0, 1, 2].map((a) => Math.max(o[a], o[a] + M[a][0] * (n[0] - 1) + M[a][1] * (n[1] - 1) + M[a][2] * (n[2] - 1)));
  const c = [0, 1, 2].map((a) => (lo[a] + hi[a]) / 2);
  const R = vec.len(vec.sub(hi, lo)) / 2;
  return { M, Minv, o, n, c, R, lo, hi, patient: !!(entry.orientation && entry.orientation.known) };
}

function inverse3(m) {
  const [a, b, c] = m[0], [d, e, f] = m[1], [g, h, i] = m[2];
  const A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
  const det = a * A + b * B + c * C;
  return [
    [A / det, -(b * i - c * h) / det, (b * f - c * e) / det],
    [B / det, (a * i - c * g) / det, -(a * f - c * d) / det],
    [C / det, -(a * h - b * g) / det, (a * e - b * d) / det],
  ];
}

const mul = (M, v) => [0, 1, 2].map((r) => M[r][0] * v[0] + M[r][1] * v[1] + M[r][2] * v[2]);
export const toWorld = (G, ijk) => vec.add(G.o, mul(G.M, ijk));
export const toIndex = (G, p) => mul(G.Minv, vec.sub(p, G.o));

// The crop box (world [x0, x1, y0, y1, z0, z1]) of index fractions f = [i0, i1, j0, j1, k0, k1]
// (0..1 of each axis).
export function cropFromFractions(G, f) {
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (let m = 0; m < 8; m++) {
    const ijk = [0, 1, 2].map((a) => f[2 * a + ((m >> a) & 1)] * (G.n[a] - 1));
    const p = toWorld(G, ijk);
    for (let a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], p[a]); hi[a] = Math.max(hi[a], p[a]); }
  }
  return [r6(lo[0]), r6(hi[0]), r6(lo[1]), r6(hi[1]), r6(lo[2]), r6(hi[2])];
}

// The index fractions of a world crop box (the index bounding box of its corners, clamped).
export function fractionsFromCrop(G, crop) {
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (let m = 0; m < 8; m++) {
    const q = toIndex(G, [0, 1, 2].map((a) => crop[2 * a + ((m >> a) & 1)]));
    for (let a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], q[a]); hi[a] = Math.max(hi[a], q[a]); }
  }
  const f = [];
  for (let a = 0; a < 3; a++) {
    const k = G.n[a] - 1;
    f.push(Math.min(1, Math.max(0, Number((lo[a] / k).toFixed(4)))), Math.min(1, Math.max(0, Number((hi[a] / k).toFixed(4)))));
  }
  return f;
}

// The index plane {index_a = t (n_a - 1)}; keeps the higher indices (flip: the lower ones).
export function axisPlane(G, a, t, flip) {
  const ijk = [0, 1, 2].map((b) => (b === a ? t : 0.5) * (G.n[b] - 1));
  const g = vec.unit(G.Minv[a]);
  return { point: toWorld(G, ijk).map(r6), normal: (flip ? vec.scale(g, -1) : g).map(r6) };
}

// The world direction from the box centre to the eye for camera angles (the angles are the
// patient frame's for a patient volume: x left, y superior, z anterior; LPS = (x, -z, y)).
export function eyeDirection(G, cam) {
  const { e } = frame(cam.azimuth, cam.elevation, cam.roll);
  return G.patient ? [e[0], -e[2], e[1]] : e;
}

// The plane across the view at depth t in [-1, 1] (t R toward the eye from the centre), keeping
// what lies beyond it.
export function viewPlane(G, cam, t) {
  const e = eyeDirection(G, cam);
  return { point: vec.add(G.c, vec.scale(e, t * G.R)).map(r6), normal: vec.scale(e, -1).map(r6) };
}

// What a plane of the state is to the panel: {kind: 'axis', a, t, flip} for an index plane,
// else {kind: 'view', t}.
export function classifyPlane(G, p) {
  const n = vec.unit(p.normal);
  for (let a = 0; a < 3; a++) {
    const g = vec.unit(G.Minv[a]);
    const d = vec.dot(n, g);
    if (Math.abs(d) > 1 - 1e-6) {
      const t = toIndex(G, p.point)[a] / (G.n[a] - 1);
      return { kind: 'axis', a, t: Number(t.toFixed(4)), flip: d < 0 };
    }
  }
  return { kind: 'view', t: Number((vec.dot(vec.sub(p.point, G.c), vec.scale(n, -1)) / G.R).toFixed(4)) };
}

// Patient letters of each index axis' two ends from the axis code ("LPS": i runs R -> L).
const OPP = { L: 'R', R: 'L', A: 'P', P: 'A', S: 'I', I: 'S' };
export function axisEnds(code) {
  if (typeof code !== 'string' || code.length !== 3) return null;
  return [...code].map((c) => [OPP[c], c]);
}

// ---- the panel ----

export class ClipPanel {
  // onChange({crop, clip_planes}, interactive); getCamera() -> the camera (for the view plane).
  constructor({ grid, planes, on, reset }, { onChange, getCamera }) {
    this.onChange = onChange;
    this.getCamera = getCamera;
    this.G = null;
    this.f = [0, 1, 0, 1, 0, 1];
    this.cropOn = on;
    this.ui = { view: { on: false, t: 0 }, axes: [0, 1, 2].map(() => ({ on: false, t: 0.5, flip: false })) };
    this.sliders = [];
    for (let a = 0; a < 3; a++)
      for (let s = 0; s < 2; s++) {
        const lab = document.createElement('label');
        lab.className = 'field';
        const span = document.createElement('span');
        const inp = document.createElement('input');
        Object.assign(inp, { type: 'range', min: '0', max: '1', step: '0.005', id: `crop-${'ijk'[a]}${s ? 'hi' : 'lo'}` });
        inp.setAttribute('aria-label', `crop ${'ijk'[a]} ${s ? 'high' : 'low'}`);
        inp.addEventListener('input', () => this.slide(2 * a + s, true));
        inp.addEventListener('change', () => this.slide(2 * a + s, false));
        lab.append(span, inp);
        grid.append(lab);
        this.sliders.push({ inp, span, a, s });
      }
    on.addEventListener('change', () => this.emit(false));
    reset.addEventListener('click', () => { this.f = [0, 1, 0, 1, 0, 1]; this.syncSliders(); this.emit(false); });
    this.rows = [];
    const row = (key, label) => {
      const r = document.createElement('div');
      r.className = 'row clip-row';
      const cb = Object.assign(document.createElement('input'), { type: 'checkbox', id: `clip-${key}-on` });
      const cl = document.createElement('label');
      cl.className = 'check';
      const name = document.createElement('span');
      name.textContent = label;
      cl.append(cb, name);
      const sl = Object.assign(document.createElement('input'), { type: 'range', min: key === 'view' ? '-1' : '0', max: '1', step: '0.005', id: `clip-${key}` });
      sl.setAttribute('aria-label', `${label} position`);
      r.append(cl, sl);
      let flip = null;
      if (key !== 'view') {
        flip = document.createElement('button');
        flip.type = 'button';
        flip.id = `clip-${key}-flip`;
        flip.textContent = 'flip';
        flip.title = 'keep the other side';
        r.append(flip);
      }
      planes.append(r);
      return { r, cb, sl, flip, name };
    };
    const v = row('view', 'across the view');
    v.cb.addEventListener('change', () => { this.ui.view.on = v.cb.checked; this.emit(false); });
    v.sl.addEventListener('input', () => { this.ui.view.t = Number(v.sl.value); this.ui.view.on = v.cb.checked = true; this.emit(true); });
    v.sl.addEventListener('change', () => this.emit(false));
    this.viewRow = v;
    for (let a = 0; a < 3; a++) {
      const x = row('ijk'[a], `${'ijk'[a]} plane`);
      const u = this.ui.axes[a];
      x.cb.addEventListener('change', () => { u.on = x.cb.checked; this.emit(false); });
      x.sl.addEventListener('input', () => { u.t = Number(x.sl.value); u.on = x.cb.checked = true; this.emit(true); });
      x.sl.addEventListener('change', () => this.emit(false));
      x.flip.addEventListener('click', () => { u.flip = !u.flip; u.on = x.cb.checked = true; this.emit(false); });
      this.rows.push(x);
    }
    this.viewPlaneCache = null;
  }

  // The volume (its entry) and the state's crop and planes to show.
  set(entry, crop, planes) {
    this.G = entry && entry.loaded && entry.dims ? geometry(entry) : null;
    const ends = entry && entry.orientation && entry.orientation.known ? axisEnds(entry.orientation.axes) : null;
    const axisName = (a) => `${'ijk'[a]}${ends ? ` (${ends[a][0]}→${ends[a][1]})` : ''}`;
    for (const s of this.sliders) s.span.textContent = `${axisName(s.a)} ${s.s ? 'to' : 'from'}`;
    this.rows.forEach((x, a) => { x.name.textContent = `${axisName(a)} plane`; });
    if (!this.G) return;
    this.cropOn.checked = !!crop;
    if (crop) this.f = fractionsFromCrop(this.G, crop);
    this.ui.view.on = false;
    this.ui.axes.forEach((u) => { u.on = false; });
    this.viewPlaneCache = null;
    for (const p of planes || []) {
      const k = classifyPlane(this.G, p);
      if (k.kind === 'axis') Object.assign(this.ui.axes[k.a], { on: true, t: k.t, flip: k.flip });
      else { Object.assign(this.ui.view, { on: true, t: k.t }); this.viewPlaneCache = p; }
    }
    this.syncSliders();
  }

  syncSliders() {
    for (const s of this.sliders) s.inp.value = String(this.f[2 * s.a + s.s]);
    this.viewRow.cb.checked = this.ui.view.on;
    this.viewRow.sl.value = String(this.ui.view.t);
    this.rows.forEach((x, a) => {
      const u = this.ui.axes[a];
      x.cb.checked = u.on;
      x.sl.value = String(u.t);
      x.flip.setAttribute('aria-pressed', String(u.flip));
    });
  }

  slide(k, interactive) {
    let v = Number(this.sliders[k].inp.value);
    // Low stays below high.
    if (k % 2 === 0) v = Math.min(v, this.f[k + 1] - 0.005);
    else v = Math.max(v, this.f[k - 1] + 0.005);
    this.f[k] = Math.min(1, Math.max(0, Number(v.toFixed(4))));
    this.sliders[k].inp.value = String(this.f[k]);
    this.cropOn.checked = true;
    this.emit(interactive);
  }

  // Turns the clip plane of index axis a on at fraction t (null: off), as the slice views ask
  // (-1: all three off).
  setAxisPlane(a, t) {
    if (!this.G) return;
    this.ui.axes.forEach((u, b) => {
      if (a < 0 || b === a) u.on = false;
    });
    if (a >= 0 && t !== null) Object.assign(this.ui.axes[a], { on: true, t: Number(t.toFixed(4)) });
    this.emit(false);
  }

  // The state's crop and planes from the panel.
  value() {
    if (!this.G) return { crop: null, clip_planes: [] };
    const planes = [];
    if (this.ui.view.on) {
      // The plane is fixed in the world where it was set: moving the camera does not move it.
      const cached = this.viewPlaneCache && classifyPlane(this.G, this.viewPlaneCache);
      if (!(cached && cached.kind === 'view' && cached.t === this.ui.view.t)) this.viewPlaneCache = viewPlane(this.G, this.getCamera(), this.ui.view.t);
      planes.push(this.viewPlaneCache);
    }
    this.ui.axes.forEach((u, a) => { if (u.on) planes.push(axisPlane(this.G, a, u.t, u.flip)); });
    return { crop: this.cropOn.checked ? cropFromFractions(this.G, this.f) : null, clip_planes: planes };
  }

  emit(interactive) {
    this.syncSliders();
    this.onChange(this.value(), interactive);
  }
}

export const fmtCrop = (c) => (c ? c.map((v) => fmtValue(v)).join(', ') : 'none');
