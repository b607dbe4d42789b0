// main.js - the viewer's wiring: the state (state.js) in the URL, the controls, the volume and
// preset lists, and the frames (renderer.js) shown in the view (view.js) with their stats
// (stats.js), the materials editor (materials.js) or the transfer-function editor (tf.js, with
// the preset library of tfpresets.js), the rendering mode and shading, and clipping (clip.js).
// The algorithm, frame-stats and curl panels are behind the "Advanced" toggle (remembered in
// localStorage).
//
// One state object describes the whole view; every control changes it through update(), which
// writes the URL fragment, refreshes the controls and asks the renderer for a frame (a preview
// while a gesture goes on, the exact frame when it ends). The URL is read once at start and
// again when someone edits it by hand (hashchange). A volume or preset change first makes sure
// the volume is loaded: its box is needed to convert a preset's camera, and its value range for
// default materials. Server errors are shown as the server words them, with the field marked.
//
// window.cohray is a read-only handle for tests and curious users: the state and the frame
// counters.

import {
    VIEWS,
    anglesAbout,
    edgeLabels,
    frame,
    fromPresetCamera,
    homeCamera,
    nearestAxis,
    patientFrameOf,
    vec,
    worldExtent,
} from './camera.js';
import { ApiError, getVolume, histogram, listPresets, listVolumes, loadVolume, serverStats } from './api.js';
import { MaterialsEditor, colorHex, hexColor } from './materials.js';
import { fmtValue } from './plot.js';
import { ClipPanel } from './clip.js';
import { SliceViews, WL_PRESETS } from './slices.js';
import { TfEditor } from './tf.js';
import { TF_PRESETS, defaultTF, presetTF } from './tfpresets.js';
import { Renderer } from './renderer.js';
import {
  SHADING_DEFAULT, SIZES, cloneState, curlCommand, defaultMaterials, defaultState, fromHash, materialFromJSON, renderBody,
  tfFromJSON, toHash,
} from './state.js';
import { StatsPanel } from './stats.js';
import { View } from './view.js';

const $ = (id) => document.getElementById(id);
const URL_THROTTLE_MS = 200;
const BUSY_SHOW_MS = 200;
const PROGRESS_POLL_MS = 400;

let state = defaultState();
let volumes = []; // GET /api/volumes entries
let presets = []; // GET /api/presets entries
let volEntry = null; // the current volume's entry once loaded
let volSeq = 0; // the latest volume change (older answers are dropped)
let writtenHash = '';
let urlTimer = 0;
const counters = { frames: 0, full: 0, previews: 0, errors: 0 };
let lastError = null;

// ---- frames ------------------------------------------------------------------------------------

// The volume's world box centre and half diagonal, and whether it has patient axes (for pan and
// zoom toward the cursor); null until its entry is known.
function worldInfo() {
  const e = volEntry;
  if (!e || e.id !== state.volume || !e.loaded) return null;
  const b = e.orientation && e.orientation.world_box;
  const ext = worldExtent(e);
  if (!ext) return null;
  const lo = Array.isArray(b) ? b[0] : [0, 0, 0];
  return { c: lo.map((x, i) => x + ext[i] / 2), R: Math.hypot(...ext) / 2, patient: isPatient(e) };
}

const view = new View($('view'), {
  getCamera: () => ({ camera: state.camera, axis: state.axis, world: worldInfo() }),
  onCamera: (camera, interactive) => update({ camera }, interactive),
  onReset: () => resetCamera(),
});
const editor = new MaterialsEditor($('materials-editor'), {
  onChange: (materials, interactive) => update({ materials, preset: '' }, interactive, { fromEditor: true }),
});
const tfEditor = new TfEditor($('tf-editor'), {
  onChange: (tf, interactive) => update({ tf, preset: '' }, interactive, { fromEditor: true }),
});
const clip = new ClipPanel(
  { grid: $('crop-grid'), planes: $('clip-planes'), on: $('crop-on'), reset: $('crop-reset') },
  { onChange: (c, interactive) => update(c, interactive), getCamera: () => state.camera },
);
const stats = new StatsPanel($('stats-panel'));
const renderer = new Renderer({ onFrame, onError: onRenderError, onBusy });

let lastFrameMs = NaN; // the render time of the exact frame shown

function onFrame(f) {
  view.draw(f.bitmap, state.width, state.height);
  f.bitmap.close();
  counters.frames++;
  if (f.kind === 'full') counters.full++;
  else counters.previews++;
  const c = $('view');
  c.dataset.frames = String(counters.frames);
  c.dataset.kind = f.kind;
  stats.show(f);
  if (f.kind === 'full') lastFrameMs = f.stats && f.stats.time_ms ? f.stats.time_ms.render : NaN;
  // A comparison was of the frame before.
  $('compare-result').textContent = '';
  delete $('compare-result').dataset.max;
  clearError();
}

function onRenderError(err, body, kind) {
  counters.errors++;
  if (err.status === 503) {
    // The queue is full: the server asks to come back in a second.
    showError(err, 'server busy, trying again');
    setTimeout(() => { renderer.invalidate(); renderer.want(state, kind); }, 1000);
    return;
  }
  showError(err);
}

let busyTimer = 0, pollTimer = 0, pollCtrl = null;
function onBusy(job) {
  clearTimeout(busyTimer);
  clearTimeout(pollTimer);
  if (pollCtrl) pollCtrl.abort();
  pollCtrl = null;
  const box = $('busy');
  if (!job) {
    box.hidden = true;
    return;
  }
  const b = job.body;
  const what = `rendering ${b.width}×${b.height}${job.kind === 'preview' ? ' preview' : ''}`;
  busyTimer = setTimeout(() => {
    $('busy-text').textContent = what;
    box.hidden = false;
  }, BUSY_SHOW_MS);
  if (job.kind === 'preview') return;
  // A slow frame: its progress from GET /api/stats (the newest render of this size and volume).
  const poll = async () => {
    pollCtrl = new AbortController();
    try {
      const s = await serverStats(pollCtrl.signal);
      const mine = (s.in_flight || []).filter((r) => r.volume === b.volume && r.width === b.width && r.height === b.height).pop();
      if (mine && renderer.inflight === job) {
        const lp = mine.load_progress && Number.isFinite(mine.load_progress.fraction) ? ` ${Math.round(mine.load_progress.fraction * 100)}%` : '';
        $('busy-text').textContent = mine.state === 'loading' ? `loading ${b.volume}${lp}` : `${what} · ${Math.round(mine.progress * 100)}%`;
      }
    } catch {
      /* progress is a nicety: the frame itself reports any error */
    }
    if (renderer.inflight === job) pollTimer = setTimeout(poll, PROGRESS_POLL_MS);
  };
  pollTimer = setTimeout(poll, 600);
}

// ---- errors ------------------------------------------------------------------------------------

const FIELD_INPUT = {
  step: 'step', bisect_tol: 'bisect-tol', 'camera.fov': 'fov', width: 'size', height: 'size',
  background: 'bg', volume: 'volume', algorithm: 'algorithm', split: 'split', 'camera.zoom': 'view',
  mode: 'mode', iso: 'iso', 'shading.ambient': 'sh-ambient', 'shading.diffuse': 'sh-diffuse',
  'shading.specular': 'sh-specular', 'shading.specular_power': 'sh-specular_power', crop: 'crop-grid',
  transfer_function: 'tf-editor', 'transfer_function.unit_distance': 'tf-unit',
};

function showError(err, note = '') {
  lastError = err;
  const e = err instanceof ApiError ? err : new ApiError(String(err && err.message ? err.message : err));
  $('error-status').textContent = e.status ? `${e.status}${e.field ? ' · ' + e.field : ''}` : 'error';
  $('error-message').textContent = e.message + (note ? ` (${note})` : '');
  $('error').hidden = false;
  for (const x of document.querySelectorAll('.view-pane .invalid, .panel .invalid')) x.classList.remove('invalid');
  editor.markField(e.field);
  const id = FIELD_INPUT[e.field] || (/^transfer_function/.test(e.field || '') ? 'tf-editor' : /^clip_planes/.test(e.field || '') ? 'clip-planes' : '');
  if (id) $(id).classList.add('invalid');
}

function clearError() {
  if (!lastError) return;
  lastError = null;
  $('error').hidden = true;
  editor.markField('');
  for (const x of document.querySelectorAll('.invalid')) x.classList.remove('invalid');
}

$('error-close').addEventListener('click', () => clearError());

// ---- state -------------------------------------------------------------------------------------

// Applies a change. interactive: a gesture goes on (a preview frame, the URL written a little
// later); fromEditor: the materials editor sent it (its rows are already right, and rebuilding
// them would steal the focus from the input being typed in).
function update(patch, interactive = false, { fromEditor = false } = {}) {
  state = { ...state, ...patch };
  if (patch.materials && !fromEditor) editor.set(state.materials);
  if ('tf' in patch && !fromEditor) tfEditor.set(state.tf);
  syncControls();
  writeUrl(interactive);
  if (state.volume) renderer.want(state, interactive ? 'preview' : 'full');
}

function writeUrl(later) {
  clearTimeout(urlTimer);
  const write = () => {
    writtenHash = toHash(state);
    if (location.hash !== writtenHash) history.replaceState(null, '', writtenHash);
  };
  if (later) urlTimer = setTimeout(write, URL_THROTTLE_MS);
  else write();
}

window.addEventListener('hashchange', () => {
  if (location.hash === writtenHash) return;
  let { state: s, ignored } = fromHash(location.hash, state);
  const volumeChanged = s.volume !== state.volume;
  // Another volume: what the fragment does not say is not carried over from this one (a camera
  // centre, clip planes, a transfer function belong to their volume).
  if (volumeChanged) ({ state: s, ignored } = fromHash(location.hash, { ...defaultState(), width: state.width, height: state.height }));
  update(s);
  if (!volumeChanged && volEntry) clip.set(volEntry, state.crop, state.clip_planes);
  if (volumeChanged) showVolume(state.volume);
  if (ignored.length) showNote(`ignored URL parameters: ${ignored.join(', ')}`);
});

// Reset: the framing of the preset shown (its camera as applied), else the home view.
function resetCamera() {
  const p = presets.find((x) => x.id === state.preset && x.volume === state.volume);
  if (p && volEntry && volEntry.id === state.volume) {
    const { camera, axis } = presetPatch(p, volEntry);
    update({ camera, axis });
    return;
  }
  update({ camera: homeCamera(state.axis, state.camera) });
}

// ---- controls ----------------------------------------------------------------------------------

// Sets an input's value unless the user is typing in it.
function setValue(input, v) {
  if (document.activeElement === input) return;
  input.value = v;
}

function syncControls() {
  const c = state.camera;
  if ($('volume').value !== state.volume) {
    ensureOption($('volume'), state.volume, state.volume);
    $('volume').value = state.volume;
  }
  $('proj-ortho').setAttribute('aria-pressed', String(c.projection === 'orthographic'));
  $('proj-persp').setAttribute('aria-pressed', String(c.projection === 'perspective'));
  $('fov-field').hidden = c.projection !== 'perspective';
  setValue($('fov'), fmtValue(c.fov));
  const size = `${state.width}x${state.height}`;
  ensureOption($('size'), size, `${state.width} × ${state.height}`);
  $('size').value = state.fit ? 'fit' : size;
  $('size-fit').textContent = `fit the view (${state.fit ? `${state.width} × ${state.height}` : `× ${fmtValue(window.devicePixelRatio || 1)}`})`;
  $('axis').value = state.axis;
  setValue($('bg'), colorHex(state.background));
  $('bg-clear').checked = state.background[3] === 0;
  $('bg-clear').indeterminate = state.background[3] > 0 && state.background[3] < 1;
  $('algorithm').value = state.algorithm;
  setValue($('step'), fmtValue(state.step));
  $('split').value = state.split;
  setValue($('bisect-tol'), fmtValue(state.bisect_tol));
  $('reuse').checked = state.reuse;
  $('step-field').hidden = state.algorithm !== 'fixed';
  $('split-field').hidden = state.algorithm !== 'coherent';
  $('tol-field').hidden = state.algorithm !== 'coherent' || state.split !== 'bisect';
  $('reuse-field').hidden = state.algorithm !== 'coherent';
  // The angles about the orbit axis (a frontal view of a z-up head reads 0, 0, 0).
  const a = anglesAbout(c, state.axis);
  const f2 = (x) => (Math.abs(x) < 0.005 ? 0 : x).toFixed(2);
  $('camera-line').textContent =
    `azimuth ${f2(a.azimuth)}° · elevation ${f2(a.elevation)}° · roll ${f2(a.roll)}° · zoom ${c.zoom}` +
    (c.projection === 'perspective' ? ` · fov ${c.fov}°` : '') + (state.axis !== 'y' ? ` · about ${state.axis.replace('-', '−').toUpperCase()}` : '') +
    (Array.isArray(c.center) ? ` · centre ${c.center.map((x) => fmtValue(Number(x.toPrecision(4)))).join(', ')}` : '');
  drawLabels();
  $('curl').value = state.volume ? curlCommand(location.origin, renderBody(state)) : '';
  $('compare').disabled = state.algorithm === 'reference';
  syncModel();
  drawGizmo();
  // A new size takes its shape at once (the old picture stretched) rather than when it arrives.
  const canvas = $('view');
  if (canvas.width !== state.width || canvas.height !== state.height) view.setSize(state.width, state.height);
}

function ensureOption(select, value, label) {
  if (!value) return;
  for (const o of select.options) if (o.value === value) return;
  const o = document.createElement('option');
  o.value = value;
  o.textContent = label;
  select.append(o);
}

for (const [w, h] of SIZES) ensureOption($('size'), `${w}x${h}`, `${w} × ${h}`);
{
  const o = document.createElement('option');
  o.value = 'fit';
  o.id = 'size-fit';
  o.textContent = 'fit the view';
  $('size').prepend(o);
}

// "Fit": the frame is the view's size in device pixels (CSS size times devicePixelRatio), so
// the picture is drawn 1:1 on the screen; its long side capped at FIT_MAX (the server takes up
// to 8192, but a 2-core server renders 2048² in about a second). On a narrow screen, where the
// view's height follows the image, the view is taken as wide as the pane and at most half the
// window high.
const FIT_MAX = 2048;
function fitSize() {
  const box = $('viewport');
  const narrow = window.matchMedia('(max-width: 900px)').matches;
  const cw = box.clientWidth, ch = narrow ? Math.min(cw, Math.floor(window.innerHeight * 0.5)) : box.clientHeight;
  if (!cw || !ch) return null;
  const dpr = window.devicePixelRatio || 1;
  let w = Math.round(cw * dpr), h = Math.round(ch * dpr);
  const k = Math.min(1, FIT_MAX / Math.max(w, h));
  w = Math.max(16, Math.round(w * k));
  h = Math.max(16, Math.round(h * k));
  return [w, h];
}
function refit(interactive = false) {
  if (!state.fit) return;
  const f = fitSize();
  if (f && (f[0] !== state.width || f[1] !== state.height)) update({ width: f[0], height: f[1] }, interactive);
}
let fitTimer = 0;
new ResizeObserver(() => {
  clearTimeout(fitTimer);
  fitTimer = setTimeout(() => refit(), 150);
}).observe($('viewport'));
window.matchMedia(`(resolution: ${window.devicePixelRatio || 1}dppx)`).addEventListener?.('change', () => refit());

$('size').addEventListener('change', () => {
  if ($('size').value === 'fit') {
    const f = fitSize();
    if (f) update({ fit: true, width: f[0], height: f[1] });
    return;
  }
  const [w, h] = $('size').value.split('x').map(Number);
  update({ width: w, height: h, fit: false });
});
for (const b of [$('proj-ortho'), $('proj-persp')])
  b.addEventListener('click', () => update({ camera: { ...state.camera, projection: b.dataset.proj } }));
$('axis').addEventListener('change', () => {
  state.axis = $('axis').value;
  resetCamera();
});
$('reset').addEventListener('click', () => resetCamera());

// Named views (a volume with patient axes): the view's angles in the patient frame, level, and
// superior up for orbiting.
for (const b of document.querySelectorAll('#views button'))
    b.addEventListener('click', () => {
        const [azimuth, elevation] = VIEWS[b.dataset.view];
        update({axis : 'y', camera : {...state.camera, azimuth, elevation, roll : 0}});
    });

// Typed numbers: sent after a pause, as typed (the server checks them and says what is wrong).
function typedNumber(input, apply) {
  let t = 0;
  input.addEventListener('input', () => {
    clearTimeout(t);
    t = setTimeout(() => apply(input.value.trim() === '' ? NaN : Number(input.value)), 300);
  });
}
typedNumber($('fov'), (v) => update({ camera: { ...state.camera, fov: v } }));
typedNumber($('step'), (v) => update({ step: v }));
typedNumber($('bisect-tol'), (v) => update({ bisect_tol: v }));

function background() {
  const rgb = hexColor($('bg').value);
  const a = $('bg-clear').checked ? 0 : state.background[3] > 0 && !$('bg-clear').indeterminate ? state.background[3] : 1;
  return [...rgb, a];
}
$('bg').addEventListener('input', () => update({ background: background() }, true));
$('bg').addEventListener('change', () => update({ background: background() }));
$('bg-clear').addEventListener('change', () => {
  $('bg-clear').indeterminate = false;
  update({ background: [...state.background.slice(0, 3), $('bg-clear').checked ? 0 : 1] });
});
$('algorithm').addEventListener('change', () => update({ algorithm: $('algorithm').value }));
$('split').addEventListener('change', () => update({ split: $('split').value }));
$('reuse').addEventListener('change', () => update({ reuse: $('reuse').checked }));

// ---- slice views -------------------------------------------------------------------------------

const slices = new SliceViews($('slices'), {
  getVolume: () => volEntry,
  onClip: (axis, t) => clip.setAxisPlane(axis, t),
});
for (const p of WL_PRESETS) {
  const o = document.createElement('option');
  o.value = p.id;
  o.textContent = p.window ? `${p.name} (${p.window} / ${p.level})` : p.name;
  $('wl-preset').append(o);
}
function showWL() {
  setValue($('wl-window'), fmtValue(slices.window));
  setValue($('wl-level'), fmtValue(slices.level));
}
slices.onWL = () => { $('wl-preset').value = ''; showWL(); };
$('wl-preset').addEventListener('change', () => {
  const p = WL_PRESETS.find((x) => x.id === $('wl-preset').value);
  if (!p || !volEntry) return;
  const [lo, hi] = volEntry.range;
  if (p.window) slices.setWL(p.window, p.level);
  else slices.setWL(hi > lo ? hi - lo : 1, (lo + hi) / 2);
  showWL();
});
typedNumber($('wl-window'), (v) => { $('wl-preset').value = ''; slices.setWL(v, slices.level); });
typedNumber($('wl-level'), (v) => { $('wl-preset').value = ''; slices.setWL(slices.window, v); });
$('slices-on').addEventListener('change', () => {
  const on = $('slices-on').checked;
  $('slices').hidden = !on;
  document.querySelector('.view-pane').classList.toggle('with-slices', on);
  if (on) slices.refresh();
});
$('slice-clip').addEventListener('change', () => slices.setClipPlane($('slice-clip').value));

// The sticky image's height on a narrow screen, for the scroll margin of what lies under it
// (style.css --sticky-h).
new ResizeObserver(() => {
  document.documentElement.style.setProperty('--sticky-h', `${Math.ceil($('viewport').getBoundingClientRect().height)}px`);
}).observe($('viewport'));

// ---- optical model, mode, shading --------------------------------------------------------------

const SHADE_KEYS = ['ambient', 'diffuse', 'specular', 'specular_power'];
const ISO_STEPS = 1000;

function range() {
  return volEntry && volEntry.id === state.volume && volEntry.range ? volEntry.range : [0, 1];
}

// The controls of the optical model, mode and shading from the state.
function syncModel() {
  const tf = !!state.tf;
  $('model-tf').setAttribute('aria-pressed', String(tf));
  $('model-mat').setAttribute('aria-pressed', String(!tf));
  $('tf-editor').hidden = !tf;
  $('materials-editor').hidden = tf;
  $('mode').value = state.mode;
  const iso = state.mode === 'isosurface';
  $('iso-field').hidden = !iso;
  const [lo, hi] = range();
  if (iso && Number.isFinite(state.iso)) {
    setValue($('iso'), String(Math.round(((state.iso - lo) / (hi - lo || 1)) * ISO_STEPS)));
    $('iso-out').textContent = fmtValue(state.iso);
  }
  tfEditor.setIso(iso ? state.iso : null);
  editor.setIso(iso ? state.iso : null);
  $('shading').checked = !!state.shading;
  for (const k of SHADE_KEYS) {
    const inp = $('sh-' + k);
    inp.disabled = !state.shading;
    setValue(inp, fmtValue((state.shading || SHADING_DEFAULT)[k]));
  }
  // The current preset stays shown until something is edited.
  const sel = $('tf-preset');
  const has = [...sel.options].some((o) => o.value === state.preset);
  sel.value = has ? state.preset : '';
  const top = $('preset');
  top.value = presets.some((p) => p.id === state.preset) ? state.preset : '';
}

$('model-tf').addEventListener('click', () => {
  if (state.tf) return;
  const [lo, hi] = range();
  update({ tf: defaultTF(lo, hi), preset: '' });
});
$('model-mat').addEventListener('click', () => {
  if (!state.tf) return;
  const [lo, hi] = range();
  update({ tf: null, preset: '', materials: state.materials.length ? state.materials : defaultMaterials(state.volume, lo, hi) });
});

// The preset box of the editor: the library (colour and opacity, and shading; the camera stays)
// and the volume's own presets (everything they say).
function fillTfPresets() {
  const sel = $('tf-preset');
  sel.textContent = '';
  const none = document.createElement('option');
  none.value = '';
  none.textContent = '— custom —';
  sel.append(none);
  const lib = document.createElement('optgroup');
  lib.label = 'library';
  for (const p of TF_PRESETS) {
    const o = document.createElement('option');
    o.value = 'lib:' + p.id;
    o.textContent = p.name;
    lib.append(o);
  }
  sel.append(lib);
  const own = presets.filter((p) => p.volume === state.volume);
  if (own.length) {
    const g = document.createElement('optgroup');
    g.label = `${state.volume}'s presets`;
    for (const p of own) {
      const o = document.createElement('option');
      o.value = p.id;
      o.textContent = p.name || p.id;
      g.append(o);
    }
    sel.append(g);
  }
  syncModel();
}

$('tf-preset').addEventListener('change', () => {
  const v = $('tf-preset').value;
  if (v.startsWith('lib:')) {
    const p = TF_PRESETS.find((x) => 'lib:' + x.id === v);
    const [lo, hi] = range();
    const { tf, shading } = presetTF(p, lo, hi);
    update({ tf, shading, preset: v, mode: state.mode === 'isosurface' ? 'composite' : state.mode });
  } else {
    const p = presets.find((x) => x.id === v);
    if (p) applyPreset(p);
  }
});

$('mode').addEventListener('change', () => {
  const mode = $('mode').value;
  const [lo, hi] = range();
  const iso = mode === 'isosurface' && !Number.isFinite(state.iso) ? Number((lo + 0.5 * (hi - lo)).toPrecision(4)) : state.iso;
  update({ mode, iso, preset: '' });
});
function isoFromSlider() {
  const [lo, hi] = range();
  return Number((lo + (Number($('iso').value) / ISO_STEPS) * (hi - lo)).toPrecision(5));
}
$('iso').addEventListener('input', () => update({ iso: isoFromSlider() }, true));
$('iso').addEventListener('change', () => update({ iso: isoFromSlider() }));
$('iso').max = String(ISO_STEPS);

let lastShading = { ...SHADING_DEFAULT };
$('shading').addEventListener('change', () => {
  if (state.shading) lastShading = { ...state.shading };
  update({ shading: $('shading').checked ? { ...lastShading } : null, preset: '' });
});
for (const k of SHADE_KEYS)
  typedNumber($('sh-' + k), (v) => { if (state.shading) update({ shading: { ...state.shading, [k]: v }, preset: '' }); });

// ---- the Advanced toggle -----------------------------------------------------------------------

function showAdvanced(on) {
  for (const p of document.querySelectorAll('.panel.advanced')) p.hidden = !on;
  $('advanced').setAttribute('aria-expanded', String(on));
  $('advanced').textContent = on ? 'Advanced ▾' : 'Advanced ▸';
  try { localStorage.setItem('cohray.advanced', on ? '1' : '0'); } catch { /* private mode */ }
}
$('advanced').addEventListener('click', () => showAdvanced($('advanced').getAttribute('aria-expanded') !== 'true'));
try { showAdvanced(localStorage.getItem('cohray.advanced') === '1'); } catch { showAdvanced(false); }

// The world axes from the camera: each axis a as (a . right, a . up) on the screen, those
// pointing away from the viewer drawn dim and first.
function drawGizmo() {
  const c = $('gizmo');
  const dpr = window.devicePixelRatio || 1;
  const S = 64;
  if (c.width !== S * dpr) c.width = c.height = S * dpr;
  const g = c.getContext('2d');
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, S, S);
  const { e, u, r } = frame(state.camera.azimuth, state.camera.elevation, state.camera.roll);
  // A volume with patient axes: its world's L, P, S (LPS x, y, z) in the angles' patient frame
  // (x left, y superior, z anterior).
  const names = isPatient(volEntry) && volEntry.id === state.volume
                    ? [ [ 'L', [ 1, 0, 0 ] ], [ 'P', [ 0, 0, -1 ] ], [ 'S', [ 0, 1, 0 ] ] ]
                    : [ [ 'X', [ 1, 0, 0 ] ], [ 'Y', [ 0, 1, 0 ] ], [ 'Z', [ 0, 0, 1 ] ] ];
  const cols = [ '#ff6b6b', '#6bdc7b', '#5aa8ff' ];
  const axes =
      names.map(([ n, a ], i) =>
                    ({n, col : cols[i], x : vec.dot(a, r), y : vec.dot(a, u), z : vec.dot(a, e)}));
  axes.sort((a, b) => a.z - b.z);
  const o = S / 2, L = S * 0.36;
  g.lineWidth = 2;
  g.font = 'bold 10px system-ui, sans-serif';
  g.textAlign = 'center';
  g.textBaseline = 'middle';
  for (const a of axes) {
    g.globalAlpha = a.z < -0.05 ? 0.45 : 1;
    g.strokeStyle = g.fillStyle = a.col;
    g.beginPath();
    g.moveTo(o, o);
    g.lineTo(o + a.x * L, o - a.y * L);
    g.stroke();
    g.fillText(a.n, o + a.x * (L + 7), o - a.y * (L + 7));
  }
  g.globalAlpha = 1;
}

// Patient letters at the image's edges (a volume with patient axes): what lies toward the
// screen's right, left, top and bottom.
function drawLabels() {
  const on = isPatient(volEntry) && volEntry.id === state.volume;
  const l = on ? edgeLabels(state.camera) : { right: '', left: '', top: '', bottom: '' };
  for (const k of ['right', 'left', 'top', 'bottom']) {
    const x = $('ori-' + k);
    x.textContent = l[k];
    x.hidden = !l[k];
  }
}

// ---- comparing with the reference --------------------------------------------------------------

// Renders the view shown with the reference algorithm (not shown) and reports how far the
// picture on screen is from it, in 8-bit steps: what choosing coherent or fixed costs in
// accuracy, next to what it saves in time.
$('compare').addEventListener('click', () => {
  const out = $('compare-result');
  const settledNow = !renderer.inflight && renderer.shownKey === JSON.stringify(renderBody(state));
  if (!settledNow) {
    out.textContent = 'wait for the frame to be shown, then compare';
    return;
  }
  const ms = lastFrameMs;
  const c = $('view');
  const shown = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  out.textContent = 'rendering the reference…';
  renderer.extra(
    renderBody({ ...state, algorithm: 'reference' }),
    ({ bitmap, stats: rs }) => {
      const off = document.createElement('canvas');
      off.width = c.width;
      off.height = c.height;
      const g = off.getContext('2d');
      g.drawImage(bitmap, 0, 0);
      bitmap.close();
      const ref = g.getImageData(0, 0, off.width, off.height).data;
      let max = 0, differ = 0;
      for (let i = 0; i < ref.length; i += 4) {
        let d = 0;
        for (let k = 0; k < 4; k++) d = Math.max(d, Math.abs(ref[i + k] - shown[i + k]));
        if (d > max) max = d;
        if (d) differ++;
      }
      const pct = ((100 * differ) / (ref.length / 4)).toFixed(2);
      const rms = rs && rs.time_ms ? rs.time_ms.render.toFixed(1) : '?';
      out.textContent =
        `${state.algorithm} vs reference: max difference ${max} of 255 (8-bit steps), ${pct}% of pixels differ · ` +
        `render ${Number.isFinite(ms) ? ms.toFixed(1) : '?'} ms vs ${rms} ms`;
      out.dataset.max = String(max);
    },
    (err) => { out.textContent = `no comparison: ${err.message}`; },
  );
});

// ---- sharing -----------------------------------------------------------------------------------

async function copyText(text, what) {
  const note = $('copy-note');
  try {
    await navigator.clipboard.writeText(text);
    note.textContent = `${what} copied to the clipboard.`;
  } catch {
    // No clipboard (not a secure context, or refused): leave it selected to copy by hand.
    const ta = $('curl');
    if (what === 'curl command') {
      ta.focus();
      ta.select();
    }
    const where = what === 'curl command' ? 'the command is selected below, ' : '';
    note.textContent = `The clipboard is not available here: ${where}copy it with Ctrl+C.`;
  }
}

$('copy-curl').addEventListener('click', () => {
  const cmd = curlCommand(location.origin, renderBody(state));
  $('curl').value = cmd;
  copyText(cmd, 'curl command');
});
$('copy-link').addEventListener('click', () => {
  writeUrl(false);
  copyText(location.href, 'link');
});

// Things worth knowing that are not errors (no presets, URL parameters not understood).
function showNote(text) {
  $('notice').textContent = text;
}

// ---- volumes and presets -----------------------------------------------------------------------

const meanSpacing = (e) => (e && e.spacing ? (e.spacing[0] + e.spacing[1] + e.spacing[2]) / 3 : 1);

function fmtBytes(n) {
  if (!Number.isFinite(n)) return '–';
  return n >= 1 << 20 ? `${(n / (1 << 20)).toFixed(1)} MiB` : `${(n / 1024).toFixed(1)} KiB`;
}

function isPatient(e) { return !!(e && e.orientation && e.orientation.known); }

function showInfo(e, note = '') {
  const dl = $('vol-info');
  dl.textContent = '';
  const add = (k, v) => {
    const dt = document.createElement('dt');
    dt.textContent = k;
    const dd = document.createElement('dd');
    dd.textContent = v;
    dd.dataset.info = k;
    dl.append(dt, dd);
  };
  showWarnings(e && e.loaded ? e.warnings : null);
  $('views').hidden = !(e && e.loaded && isPatient(e));
  if (!e) {
    add('status', note || 'no volume');
    return;
  }
  add('id', e.id);
  if (!e.loaded) {
    add('status', note || (e.loading ? 'loading…' : 'not loaded'));
    return;
  }
  add('dims', e.dims.join(' × '));
  add('type', e.type);
  add('spacing', e.spacing.map((v) => fmtValue(v)).join(' × '));
  add('range', `${fmtValue(e.range[0])} … ${fmtValue(e.range[1])}`);
  const o = e.orientation;
  if (o) {
      // The nearest patient axes of the index axes (LPS: x left, y posterior, z superior).
      if (o.known)
          add('axes', `${o.axes} (patient, LPS mm)`);
      else
          add('axes', Array.isArray(o.index_to_world) && isPlaced(o)
                          ? 'placed, no patient axes'
                          : 'index axes (no orientation)');
      if (Array.isArray(o.index_to_world) && isPlaced(o))
          add('origin', o.index_to_world.slice(0, 3).map((r) => fmtValue(r[3])).join(', '));
  }
  add('memory', fmtBytes(e.bytes));
  if (note) add('note', note);
}

// Whether the index -> world matrix is more than the plain spacing.
function isPlaced(o) {
    const m = o.index_to_world;
    for (let r = 0; r < 3; r++)
        for (let c = 0; c < 4; c++)
            if ((r !== c && m[r][c] !== 0) || (c === 3 && m[r][3] !== 0)) return true;
    return false;
}

// The loader's warnings (a DICOM series' jitter, MONOCHROME1, ...), beside the volume's facts.
function showWarnings(list) {
    const ul = $('vol-warnings');
    ul.textContent = '';
    for (const w of Array.isArray(list) ? list : []) {
        const li = document.createElement('li');
        li.textContent = w;
        ul.append(li);
    }
    ul.hidden = !ul.childElementCount;
}

// Loads the volume on the server if needed; returns its entry. A load can take seconds (a
// large DICOM series): its progress (the entry's load_progress) shows meanwhile.
async function ensureLoaded(id, seq) {
  const e = await getVolume(id);
  if (e.loaded) return e;
  showInfo(e, 'loading…');
  let timer = 0, done = false;
  const poll = async () => {
    try {
      const p = (await getVolume(id)).load_progress;
      if (!done && seq === volSeq && p && Number.isFinite(p.fraction)) {
        showInfo({ id, loaded: false }, `loading… ${Math.round(p.fraction * 100)}%`);
        $('busy-text').textContent = `loading ${id} ${Math.round(p.fraction * 100)}%`;
        $('busy').hidden = false;
      }
    } catch {
      /* the load itself reports any error */
    }
    if (!done) timer = setTimeout(poll, PROGRESS_POLL_MS);
  };
  timer = setTimeout(poll, PROGRESS_POLL_MS);
  try {
    return await loadVolume(id);
  } finally {
    done = true;
    clearTimeout(timer);
    if (!renderer.inflight) $('busy').hidden = true;
  }
}

// Shows a volume's facts and histogram (loading it if needed). Returns its entry, or null when
// another volume was chosen meanwhile or it failed (the error is shown).
async function showVolume(id) {
  const seq = ++volSeq;
  showInfo({ id, loaded: false }, 'loading…');
  let e;
  try {
    e = await ensureLoaded(id, seq);
  } catch (err) {
    if (seq === volSeq) {
      showInfo(null, `${id}: ${err.message}`);
      showError(err);
    }
    return null;
  }
  if (seq !== volSeq) return null;
  volEntry = e;
  showInfo(e);
  editor.setVolume(null, e.range, meanSpacing(e), worldExtent(e));
  tfEditor.setVolume(null, e.range);
  slices.setVolume(e);
  $('wl-preset').value = 'full';
  $('slice-clip').value = '';
  slices.clipPlane = '';
  showWL();
  clip.set(e, state.volume === id ? state.crop : null, state.volume === id ? state.clip_planes : []);
  const [lo, hi] = e.range;
  $('iso').step = '1';
  histogram(id, 256)
    .then((h) => {
      if (seq !== volSeq) return;
      editor.setVolume(h, e.range, meanSpacing(e), worldExtent(e));
      tfEditor.setVolume(h, e.range);
    })
    .catch((err) => { if (seq === volSeq) showInfo(e, `no histogram: ${err.message}`); });
  return e;
}

function fillVolumes() {
  const sel = $('volume');
  sel.textContent = '';
  for (const v of volumes) ensureOption(sel, v.id, v.id);
  ensureOption(sel, state.volume, state.volume);
  sel.value = state.volume;
}

function fillPresets() {
  const sel = $('preset');
  sel.textContent = '';
  const none = document.createElement('option');
  none.value = '';
  none.textContent = presets.length ? 'apply a preset…' : 'none';
  sel.append(none);
  const have = new Set(volumes.map((v) => v.id));
  for (const p of presets) {
    const o = document.createElement('option');
    o.value = p.id;
    o.textContent = `${p.name || p.id}${have.has(p.volume) ? '' : ` (needs ${p.volume})`}`;
    o.disabled = !have.has(p.volume);
    sel.append(o);
  }
  sel.disabled = !presets.length;
}

// The preset's fields over the state (its camera converted to angles for the loaded box).
function presetPatch(p, entry) {
  const pc = p.camera || {};
  const tf = tfFromJSON(p.transfer_function);
  const patch = {
      volume : p.volume,
      preset : p.id,
      tf,
      mode : typeof p.mode === 'string' ? p.mode : 'composite',
      iso : typeof p.iso === 'number' ? p.iso : null,
      shading : p.shading === true ? { ...SHADING_DEFAULT } : p.shading && typeof p.shading === 'object' ? { ...SHADING_DEFAULT, ...p.shading } : null,
      clip_planes : Array.isArray(p.clip_planes) ? p.clip_planes : [],
      crop : Array.isArray(p.crop) ? p.crop : null,
      camera : {
          ...state.camera,
          ...fromPresetCamera(pc, entry && entry.loaded ? worldExtent(entry) : null,
                              isPatient(entry))
      },
      axis : !Array.isArray(pc.up) ? 'y'
                                   : nearestAxis(isPatient(entry) ? patientFrameOf(pc.up) : pc.up),
      materials : (p.materials || []).map(materialFromJSON),
  };
  for (const k of ['width', 'height', 'algorithm', 'step', 'split', 'bisect_tol', 'reuse'])
    if (p[k] !== undefined) patch[k] = p[k];
  if (Array.isArray(p.background)) patch.background = p.background;
  return patch;
}

async function applyPreset(p) {
  renderer.abort();
  const e = await showVolume(p.volume);
  if (!e) return;
  update(presetPatch(p, e));
  clip.set(e, state.crop, state.clip_planes);
  fillTfPresets();
}

// A volume chosen by hand: its first preset if it has one, else default materials and the
// home view.
async function chooseVolume(id) {
  const p = presets.find((x) => x.volume === id);
  if (p) return applyPreset(p);
  renderer.abort();
  const e = await showVolume(id);
  if (!e) return;
  // Level with the y axis up, turned a little so that the volume's depth shows at first sight.
  update({
    volume: id,
    axis: 'y',
    camera: { ...state.camera, azimuth: 30, elevation: 20, roll: 0, zoom: 1, center: null, dist: null, frame: 'world' },
    materials: defaultMaterials(id, e.range[0], e.range[1]),
    tf: null, mode: 'composite', iso: null, shading: null, clip_planes: [], crop: null, preset: '',
  });
  clip.set(e, null, []);
  fillTfPresets();
}

$('volume').addEventListener('change', () => chooseVolume($('volume').value));
$('preset').addEventListener('change', () => {
  const p = presets.find((x) => x.id === $('preset').value);
  if (p) applyPreset(p);
});

// ---- start -------------------------------------------------------------------------------------

async function start() {
  const { state: fromUrl, ignored, given } = fromHash(location.hash);
  const [vs, ps] = await Promise.all([
    listVolumes().catch((e) => { showError(e); return []; }),
    listPresets().catch((e) => { showNote(`no presets: ${e.message}`); return []; }),
  ]);
  volumes = vs;
  presets = ps;
  fillPresets();
  fillTfPresets();

  if (given.has('volume')) {
    state = fromUrl;
    fillVolumes();
    editor.set(state.materials);
    tfEditor.set(state.tf);
    fillTfPresets();
    syncControls();
    if (given.has('materials') || given.has('tf_color')) {
      update({});
      showVolume(state.volume);
    } else {
      // A link with a volume but no materials: the volume's defaults.
      const e = await showVolume(state.volume);
      update({ materials: defaultMaterials(state.volume, e ? e.range[0] : NaN, e ? e.range[1] : NaN) });
    }
  } else {
    fillVolumes();
    const have = new Set(volumes.map((v) => v.id));
    const p = presets.find((x) => have.has(x.volume));
    if (p) await applyPreset(p);
    else if (volumes.length) await chooseVolume(have.has('phantom:tangent') ? 'phantom:tangent' : volumes[0].id);
    else showInfo(null, 'the server lists no volumes');
  }
  fillVolumes();
  refit();
  if (ignored.length) showNote(`ignored URL parameters: ${ignored.join(', ')}`);
}

window.cohray = {
  get state() { return cloneState(state); },
  get counters() { return { ...counters, sent: renderer.sent, aborted: renderer.aborted }; },
  get abortedSeqs() { return [...renderer.abortedSeqs]; },
  get volume() { return volEntry; },
  get histogramDomain() { return [...editor.domain]; },
  // The exact frame of the current state is on screen and nothing is on its way.
  get settled() {
    return !renderer.inflight && !renderer.waiting && renderer.shownKey === JSON.stringify(renderBody(state));
  },
};

start();
