// state.js - the viewer's whole view state: defaults, the URL fragment that holds it, the render
// request it stands for and the curl command that repeats that request.
//
// The fragment uses the names and value syntax of GET /api/render's query parameters (README
// "HTTP API": background as r,g,b,a, materials as lo,hi,r,g,b,OPACITY or lo,hi,r,g,b,wEXTINCTION
// separated by ';'), plus `axis`, the viewer's orbit axis. So a shared link reads like the
// request it renders. Every number the state holds is already in its shortest form (angles to
// 0.01 degree and so on, see camera.js), and the fragment prints numbers with String(), which
// reads back exactly: a reload asks for the very same image. Pure functions, no DOM: Node's
// tests import this file too.

import { explicitCamera } from './camera.js';

export const SIZES = [
  [256, 256], [384, 384], [512, 512], [768, 768], [1024, 1024],
  [640, 480], [960, 540], [1280, 720],
];

export const ALGORITHMS = ['coherent', 'fixed', 'reference'];
export const SPLITS = ['exact', 'bisect'];
export const AXIS_NAMES = ['y', 'z', 'x', '-y', '-z', '-x'];
export const MODES = ['composite', 'mip', 'minip', 'average', 'isosurface'];
// VTK's lighting defaults (README "The request": shading).
export const SHADING_DEFAULT = { ambient: 0.1, diffuse: 0.7, specular: 0.2, specular_power: 10 };

export function defaultState() {
  return {
    volume: '',
    width: 512,
    height: 512,
    axis: 'y',
    // center / dist / frame: a camera with its own centre (camera.js explicitCamera); center
    // null is the angle camera, looking at the box centre.
    camera: { projection: 'orthographic', azimuth: 30, elevation: 20, roll: 0, zoom: 1, fov: 30, center: null, dist: null, frame: 'world' },
    materials: [],
    background: [0, 0, 0, 1],
    algorithm: 'coherent',
    step: 0.5,
    split: 'exact',
    bisect_tol: 0.01,
    reuse: false,
    // The optical model: materials, or a transfer function when tf is set ({color: [[v, r, g,
    // b], ...], opacity: [[v, a], ...], unit_distance}).
    tf: null,
    mode: 'composite',
    iso: null, // the isosurface's value (mode isosurface)
    shading: null, // null: off; else {ambient, diffuse, specular, specular_power}
    clip_planes: [], // [{point: [x, y, z], normal: [x, y, z]}], world coordinates
    crop: null, // [x0, x1, y0, y1, z0, z1], world coordinates
    preset: '', // the preset applied and not edited since ('' none; 'lib:ID' a library one)
    fit: false, // the size follows the view's size times the screen's devicePixelRatio
  };
}

// A deep copy (the state is plain data).
export function cloneState(s) {
  return JSON.parse(JSON.stringify(s));
}

// A material as the viewer edits it: kind says which of the two the value is.
export function material(lo, hi, color, kind, value) {
  return { lo, hi, color: [...color], kind: kind === 'opacity' ? 'opacity' : 'extinction', value };
}

// A material of a request or preset ({"range", "color", "extinction" | "opacity"}).
export function materialFromJSON(m) {
  const kind = typeof m.opacity === 'number' ? 'opacity' : 'extinction';
  const r = Array.isArray(m.range) ? m.range : [0, 1];
  const c = Array.isArray(m.color) ? m.color : [1, 1, 1];
  return material(r[0], r[1], c, kind, kind === 'opacity' ? m.opacity : m.extinction);
}

export function materialToJSON(m) {
  return { range: [m.lo, m.hi], color: [...m.color], [m.kind]: m.value };
}

// ---- the render request ----------------------------------------------------------------------

// The body of POST /api/render for state s, at another size or format when asked (the preview
// frames while dragging). Fields that do not apply to the algorithm are left out, so the body
// (and the curl command) says only what matters.
export function renderBody(s, { width, height, format = 'png', quality = 80 } = {}) {
  const c = s.camera;
  const x = explicitCamera(c);
  const camera = x
    ? { projection: c.projection, eye: x.eye, center: x.center, up: x.up, zoom: c.zoom }
    : { projection: c.projection, azimuth: c.azimuth, elevation: c.elevation, roll: c.roll, zoom: c.zoom };
  if (c.projection === 'perspective') camera.fov = c.fov;
  const b = {
    volume: s.volume,
    width: width ?? s.width,
    height: height ?? s.height,
    camera,
  };
  if (s.tf) b.transfer_function = tfToJSON(s.tf);
  else if (s.materials.length || s.mode !== 'isosurface') b.materials = s.materials.map(materialToJSON);
  b.background = [...s.background];
  b.algorithm = s.algorithm;
  if (s.mode !== 'composite') b.mode = s.mode;
  if (s.mode === 'isosurface') b.iso = s.iso;
  if (s.shading) b.shading = { ...s.shading };
  if (s.clip_planes.length) b.clip_planes = s.clip_planes.map((p) => ({ point: [...p.point], normal: [...p.normal] }));
  if (s.crop) b.crop = [...s.crop];
  if (s.algorithm === 'fixed') b.step = s.step;
  if (s.algorithm === 'coherent') {
    b.split = s.split;
    if (s.split === 'bisect') b.bisect_tol = s.bisect_tol;
    if (s.reuse) b.reuse = true;
  }
  b.format = format;
  if (format === 'jpeg') b.quality = quality;
  return b;
}

// A transfer function as the request has it (copies).
export function tfToJSON(tf) {
  return {
    color: tf.color.map((p) => [...p]),
    opacity: tf.opacity.map((p) => [...p]),
    unit_distance: tf.unit_distance,
  };
}

// A request's or preset's transfer_function as the state keeps it (null when unusable).
export function tfFromJSON(j) {
  if (!j || !Array.isArray(j.color) || !Array.isArray(j.opacity)) return null;
  return {
    color: j.color.map((p) => [...p]),
    opacity: j.opacity.map((p) => [...p]),
    unit_distance: typeof j.unit_distance === 'number' ? j.unit_distance : 1,
  };
}

// Single quotes for the shell: the text as it is, each ' written as '\''.
export function shellQuote(t) {
  return "'" + String(t).replace(/'/g, "'\\''") + "'";
}

// The curl command that renders the same image through the API.
export function curlCommand(origin, body, out = 'out.png') {
  return (
    `curl -sS -H 'Content-Type: application/json' --data-binary ${shellQuote(JSON.stringify(body))} ` +
    `${shellQuote(origin + '/api/render')} -o ${shellQuote(out)}`
  );
}

// ---- the URL fragment ------------------------------------------------------------------------

const num = (x) => String(x);
const numList = (a) => a.map(num).join(',');

function materialText(m) {
  const v = m.kind === 'extinction' ? 'w' + num(m.value) : num(m.value);
  return [m.lo, m.hi, ...m.color].map(num).join(',') + ',' + v;
}

// Characters that need no escape in a fragment and make it readable when left alone.
function enc(t) {
  return encodeURIComponent(t).replace(/%3A/gi, ':').replace(/%2C/gi, ',').replace(/%3B/gi, ';');
}

export function toHash(s) {
  const c = s.camera;
  const p = [
    ['volume', s.volume],
    ['width', num(s.width)],
    ['height', num(s.height)],
    ['projection', c.projection],
    ['azimuth', num(c.azimuth)],
    ['elevation', num(c.elevation)],
    ['roll', num(c.roll)],
    ['zoom', num(c.zoom)],
    ['fov', num(c.fov)],
    ['center', Array.isArray(c.center) ? numList(c.center) : ''],
    ['dist', c.dist > 0 ? num(c.dist) : ''],
    ['cframe', c.frame === 'lps' ? 'lps' : 'world'],
    ['axis', s.axis],
    ['materials', s.materials.map(materialText).join(';')],
    ['background', numList(s.background)],
    ['algorithm', s.algorithm],
    ['step', num(s.step)],
    ['split', s.split],
    ['bisect_tol', num(s.bisect_tol)],
    ['reuse', s.reuse ? 'true' : 'false'],
    ['tf_color', s.tf ? s.tf.color.map(numList).join(';') : ''],
    ['tf_opacity', s.tf ? s.tf.opacity.map(numList).join(';') : ''],
    ['tf_unit_distance', s.tf ? num(s.tf.unit_distance) : ''],
    ['mode', s.mode],
    ['iso', s.iso === null ? '' : num(s.iso)],
    ['shading', s.shading ? numList(SHADING_KEYS.map((k) => s.shading[k])) : 'false'],
    ['clip_planes', s.clip_planes.map((p) => numList([...p.point, ...p.normal])).join(';')],
    ['crop', s.crop ? numList(s.crop) : ''],
    ['preset', s.preset],
    ['fit', s.fit ? '1' : '0'],
  ];
  return '#' + p.map(([k, v]) => k + '=' + enc(v)).join('&');
}

// Number text as JSON would take it; anything else is NaN (so "12px" is not 12).
function parseNum(t) {
  if (typeof t !== 'string' || !/^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/.test(t.trim())) return NaN;
  return Number(t);
}

function parseNums(t, n) {
  const a = String(t).split(',').map(parseNum);
  return a.length === n && a.every(Number.isFinite) ? a : null;
}

const SHADING_KEYS = ['ambient', 'diffuse', 'specular', 'specular_power'];

// "a,b;c,d;..." with n numbers an item; null when unreadable ("" is no items).
function parseItems(t, n) {
  if (!t) return [];
  const out = [];
  for (const part of t.split(';')) {
    const v = parseNums(part, n);
    if (!v) return null;
    out.push(v);
  }
  return out;
}

function parseMaterials(t) {
  if (!t) return [];
  const out = [];
  for (const part of t.split(';')) {
    const f = part.split(',');
    if (f.length !== 6) return null;
    const nums = f.slice(0, 5).map(parseNum);
    const ext = f[5].startsWith('w');
    const v = parseNum(ext ? f[5].slice(1) : f[5]);
    if (![...nums, v].every(Number.isFinite)) return null;
    out.push(material(nums[0], nums[1], nums.slice(2, 5), ext ? 'extinction' : 'opacity', v));
  }
  return out;
}

// The state a fragment describes, starting from `base` (fields the fragment lacks keep their
// value there). Values that cannot be read are not taken: their keys are listed in `ignored`
// for the page to mention. Range checks are the server's (its message names the field).
export function fromHash(hash, base = defaultState()) {
  const s = cloneState(base);
  const ignored = [];
  const q = new URLSearchParams(String(hash || '').replace(/^#/, ''));
  const take = (key, ok) => {
    if (!q.has(key)) return;
    if (!ok(q.get(key))) ignored.push(key);
  };
  const setNum = (obj, field) => (t) => {
    const v = parseNum(t);
    if (!Number.isFinite(v)) return false;
    obj[field] = v;
    return true;
  };
  const setChoice = (obj, field, list) => (t) => {
    if (!list.includes(t)) return false;
    obj[field] = t;
    return true;
  };
  take('volume', (t) => {
    if (!t) return false;
    s.volume = t;
    return true;
  });
  take('width', setNum(s, 'width'));
  take('height', setNum(s, 'height'));
  take('projection', setChoice(s.camera, 'projection', ['orthographic', 'perspective']));
  for (const k of ['azimuth', 'elevation', 'roll', 'zoom', 'fov']) take(k, setNum(s.camera, k));
  take('center', (t) => {
    if (t === '') { s.camera.center = null; return true; }
    const v = parseNums(t, 3);
    if (!v) return false;
    s.camera.center = v;
    return true;
  });
  take('dist', (t) => {
    if (t === '') { s.camera.dist = null; return true; }
    return setNum(s.camera, 'dist')(t);
  });
  take('cframe', setChoice(s.camera, 'frame', ['lps', 'world']));
  take('axis', setChoice(s, 'axis', AXIS_NAMES));
  take('materials', (t) => {
    const m = parseMaterials(t);
    if (!m) return false;
    s.materials = m;
    return true;
  });
  take('background', (t) => {
    const v = parseNums(t, 4);
    if (!v) return false;
    s.background = v;
    return true;
  });
  take('algorithm', setChoice(s, 'algorithm', ALGORITHMS));
  take('step', setNum(s, 'step'));
  take('split', setChoice(s, 'split', SPLITS));
  take('bisect_tol', setNum(s, 'bisect_tol'));
  take('reuse', (t) => {
    if (t !== 'true' && t !== 'false') return false;
    s.reuse = t === 'true';
    return true;
  });
  // The transfer function: its three keys together ("" for none).
  if (q.has('tf_color') || q.has('tf_opacity')) {
    const c = parseItems(q.get('tf_color') || '', 4), o = parseItems(q.get('tf_opacity') || '', 2);
    const d = q.has('tf_unit_distance') && q.get('tf_unit_distance') !== '' ? parseNum(q.get('tf_unit_distance')) : 1;
    if (c && o && !c.length && !o.length) s.tf = null;
    else if (c && o && c.length && o.length && Number.isFinite(d)) s.tf = { color: c, opacity: o, unit_distance: d };
    else ignored.push('tf_color');
  }
  take('mode', setChoice(s, 'mode', MODES));
  take('iso', (t) => {
    if (t === '') { s.iso = null; return true; }
    return setNum(s, 'iso')(t);
  });
  take('shading', (t) => {
    if (t === 'false') { s.shading = null; return true; }
    if (t === 'true') { s.shading = { ...SHADING_DEFAULT }; return true; }
    const v = parseNums(t, 4);
    if (!v) return false;
    s.shading = Object.fromEntries(SHADING_KEYS.map((k, i) => [k, v[i]]));
    return true;
  });
  take('clip_planes', (t) => {
    const v = parseItems(t, 6);
    if (!v) return false;
    s.clip_planes = v.map((p) => ({ point: p.slice(0, 3), normal: p.slice(3) }));
    return true;
  });
  take('crop', (t) => {
    if (t === '') { s.crop = null; return true; }
    const v = parseNums(t, 6);
    if (!v) return false;
    s.crop = v;
    return true;
  });
  take('preset', (t) => { s.preset = t; return true; });
  take('fit', (t) => {
    if (t !== '1' && t !== '0') return false;
    s.fit = t === '1';
    return true;
  });
  for (const k of q.keys()) if (!HASH_KEYS.has(k) && !ignored.includes(k)) ignored.push(k);
  return { state: s, ignored, given: new Set(q.keys()) };
}

const HASH_KEYS = new Set([
  'volume', 'width', 'height', 'projection', 'azimuth', 'elevation', 'roll', 'zoom', 'fov', 'center', 'dist', 'cframe',
  'axis', 'materials', 'background', 'algorithm', 'step', 'split', 'bisect_tol', 'reuse',
  'tf_color', 'tf_opacity', 'tf_unit_distance', 'mode', 'iso', 'shading', 'clip_planes', 'crop', 'preset', 'fit',
]);

// ---- defaults per volume ---------------------------------------------------------------------

// Materials that show a volume when no preset names it: the phantoms' known values (README and
// core/phantom.c: a cube of 60, spheres of 150 and 220; Marschner-Lobb in [0, 1]); for anything
// else the upper part of its value range, faint, then dense. lo/hi: the volume's value range.
export function defaultMaterials(volume, lo, hi) {
  const base = String(volume).split(':').slice(0, 2).join(':');
  if (base === 'phantom:tangent' || base === 'phantom:nested')
    return [
      material(30, 100, [0.2, 0.4, 1.0], 'extinction', 0.02),
      material(100, 255, [1.0, 0.9, 0.6], 'opacity', 0.18),
    ];
  if (base === 'phantom:ml') return [material(0.5, 1, [1, 1, 1], 'extinction', 0.1)];
  if (!(Number.isFinite(lo) && Number.isFinite(hi) && hi > lo)) return [material(0.5, 1, [1, 1, 1], 'extinction', 0.05)];
  const w = hi - lo;
  const r = (x) => Number(x.toPrecision(4));
  return [
    material(r(lo + 0.25 * w), r(lo + 0.5 * w), [0.9, 0.6, 0.5], 'extinction', 0.01),
    material(r(lo + 0.5 * w), r(hi), [1, 1, 0.95], 'extinction', 0.08),
  ];
}
