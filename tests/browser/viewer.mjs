// viewer.mjs BASE_URL CHROMIUM OUT_DIR - the viewer (web/) driven in headless Chromium through
// playwright-core, against a running cohray-server (tests/test_browser.sh starts it).
//
// What is checked, each a counted pass/fail, on what a user sees or what goes over the wire:
//   - the default page applies the first preset (GET /api/presets) and shows a non-blank image
//   - an image arrives and is not blank (the canvas's pixels: spread and non-background share)
//   - drag orbits: azimuth changes in the state and the URL, previews (JPEG, smaller) go out
//     during the drag, the exact PNG after, and the picture changes; keys, shift-drag (roll),
//     wheel (zoom), double-click (reset), the projection toggle
//   - at most one render request is in flight at any time; a stale slow one is aborted and the
//     server counts it as cancelled
//   - editing a material (colour in its row, range by dragging on the histogram) changes the
//     request and the image
//   - the stats panel shows the numbers of the X-Cohray-Stats header of the frame shown
//   - bad requests (fixed step 0, a range with lo > hi) show the server's error text
//   - "copy as curl", run by sh, writes the very bytes the page got, whose pixels (decoded here,
//     not by the browser) equal the canvas's exactly
//   - reload and a shared link restore the same state and the same pixels
//   - the transfer-function editor: a library preset in one click (shown until edited), a
//     point dragged, added and removed, a colour point added and coloured; shading and each
//     mode (the isosurface's value by its slider); the crop box takes the test CT's head-rest
//     away (those pixels go to the background) and the axis and view clip planes
//   - slice views: each shows exactly the slice endpoint's image (through its orientation
//     map), a press in one moves the crosshair and the other two views' slices, window / level
//     presets and right-drag, the wheel steps, the 3D view clipped at a slice
//   - navigation: right-drag pans, the wheel zooms toward the cursor, reset returns to the
//     preset's framing; patient letters at the image's edges match the volume's orientation
//   - "fit the view": the frame is the view's size times devicePixelRatio, drawn 1:1 (desktop
//     at 1, the phone at 2)
//   - a phone (390 x 844, touch): no horizontal overflow, the image on screen, pinch zooms and a
//     finger drag orbits
// Screenshots go to OUT_DIR.
import { execFileSync } from 'node:child_process';
import { createHash } from 'node:crypto';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';
import { checker } from './check.mjs';
import { decodePNG } from './png.mjs';
import { TF_PRESETS, presetTF } from '../../web/tfpresets.js';

const [BASE, CHROMIUM = '/usr/bin/chromium', OUT = 'tests/out/browser'] = process.argv.slice(2);
if (!BASE) {
  console.error('usage: node viewer.mjs BASE_URL [CHROMIUM] [OUT_DIR]');
  process.exit(2);
}
const t = checker('viewer.mjs');
const T0 = Date.now();
const WAIT = 20000; // ms for any one frame (the slowest here takes well under a second)

// The small scene most checks use: fast on two cores, asymmetric (two spheres in a cube).
const SCENE =
  '#volume=phantom:tangent:64&width=160&height=120&projection=orthographic&azimuth=30&elevation=20' +
  '&roll=0&zoom=1&fov=30&axis=y&materials=30,100,0.2,0.4,1,w0.02;100,255,1,0.9,0.6,0.18' +
  '&background=0,0,0,1&algorithm=coherent&step=0.5&split=exact&bisect_tol=0.01&reuse=false';

// ---- helpers -----------------------------------------------------------------------------------

const isRender = (r) => /\/api\/(render|volumes\/[^/]+\/render)$/.test(r.url()) && r.method() === 'POST';

// Every render request of a page, in event order: start/end sequence numbers, how it ended,
// its JSON body, status, stats header and (for answers) the body bytes.
async function watch(page) {
  const L = { seq: 0, renders: [], pageErrors: [], mono: [] };
  // The same requests' times on the browser's monotonic clock (DevTools' own Network events,
  // one clock for every request), by X-Cohray-Seq in the order they were sent: r.timing()
  // starts each request on the wall clock, and under load two requests' wall and monotonic
  // readings drift apart by milliseconds (seen 5-6 ms: a last byte "after" the next request
  // went out, which the page had only sent once it held that last byte).
  const cdp = await page.context().newCDPSession(page);
  const byId = new Map();
  cdp.on('Network.requestWillBeSent', (ev) => {
    const h = ev.request.headers || {};
    const seq = Number(h['X-Cohray-Seq'] || h['x-cohray-seq'] || 0);
    if (!seq || byId.has(ev.requestId)) return;
    const m = { seq, t0: ev.timestamp * 1000, t1: null };
    byId.set(ev.requestId, m);
    L.mono.push(m);
  });
  cdp.on('Network.loadingFinished', (ev) => {
    const m = byId.get(ev.requestId);
    if (m) m.t1 = ev.timestamp * 1000;
  });
  cdp.on('Network.loadingFailed', (ev) => {
    const m = byId.get(ev.requestId);
    if (m) m.t1 = Infinity;
  });
  await cdp.send('Network.enable');
  const find = (r) => L.renders.find((e) => e.req === r);
  page.on('request', (r) => {
    if (!isRender(r)) return;
    let body = null;
    try { body = JSON.parse(r.postData() || 'null'); } catch { body = null; }
    const seq = Number(r.headers()['x-cohray-seq'] || 0);
    L.renders.push({ req: r, body, seq, start: ++L.seq, end: 0, ok: null, t: Date.now() });
  });
  page.on('requestfinished', (r) => {
    const e = find(r);
    if (!e) return;
    e.end = ++L.seq;
    e.ok = true;
    // On the wire: when it was sent and when its last byte came (epoch ms, the browser's clock).
    const tm = r.timing();
    if (tm && tm.startTime > 0 && tm.responseEnd >= 0) e.wire = [tm.startTime, tm.startTime + tm.responseEnd];
  });
  page.on('requestfailed', (r) => {
    const e = find(r);
    if (!e) return;
    e.end = ++L.seq;
    e.ok = false;
    e.failure = r.failure() ? r.failure().errorText : '?';
    const tm = r.timing();
    if (tm && tm.startTime > 0) e.wire = [tm.startTime, Infinity];
  });
  page.on('response', (res) => {
    const e = find(res.request());
    if (!e) return;
    e.status = res.status();
    e.statsHeader = res.headers()['x-cohray-stats'] || null;
    e.bytes = res.body().catch(() => null);
  });
  page.on('pageerror', (err) => L.pageErrors.push(err.message));
  return L;
}

// Pairs of render requests that were in flight together: the older one completed (was not
// aborted) after the newer one was sent, on the wire (the browser's timings: its last byte came
// after the newer one went out). (A request whose end the browser never reported is judged by
// the other checks: the view would not settle.)
// aborted: the X-Cohray-Seq numbers of the requests the page aborted (window.cohray.abortedSeqs):
// such a request may still finish on the wire, its abort reaching the network after its last
// byte (seen under load, 4 ms after the next request went out), which is not a frame left
// running.
function overlaps(L, aborted = []) {
  const bad = [];
  const gaveUp = new Set(aborted);
  // b without timings (the browser gives none for a request it dropped before sending it):
  // against the time the test saw b's request event, which is after b went out, so a's last
  // byte after it is an overlap for sure. The events' order alone is not: the browser reports
  // a frame whose bytes had all come, aborted while it was decoded, finished after the next
  // request is sent.
  // Times on the monotonic clock where DevTools gave them (watch()); else r.timing()'s, whose
  // start is on the wall clock and end a span on the monotonic one, so that two requests' times
  // carry the jitter between the clocks. An overlap must pass WIRE_SLACK_MS to count: a frame
  // left running while another goes would overlap by the rest of its render, milliseconds.
  const WIRE_SLACK_MS = 2;
  // The monotonic times (watch()), matched to the requests in order of their X-Cohray-Seq (a
  // reload starts the numbers again).
  const queues = new Map();
  for (const m of L.mono) {
    if (!queues.has(m.seq)) queues.set(m.seq, []);
    queues.get(m.seq).push(m);
  }
  for (const e of L.renders) {
    const q = e.seq ? queues.get(e.seq) : null;
    const m = q && q.shift();
    e.mono = m && m.t1 !== null ? [m.t0, m.t1] : null;
  }
  const late = (a, b) =>
    a.mono && b.mono
      ? a.mono[1] > b.mono[0] + WIRE_SLACK_MS
      : a.wire && b.wire ? a.wire[1] > b.wire[0] + WIRE_SLACK_MS : a.wire ? a.wire[1] > b.t : a.end > b.start;
  const when = (e) =>
    e.mono
      ? `monotonic ${e.mono[0].toFixed(1)}..${e.mono[1].toFixed(1)}`
      : e.wire ? `wire ${e.wire[0].toFixed(1)}..${e.wire[1].toFixed(1)}` : `seen ${e.t}`;
  for (const a of L.renders)
    for (const b of L.renders)
      if (a !== b && a.start < b.start && a.ok === true && !gaveUp.has(a.seq) && late(a, b))
        bad.push(`#${a.start}(${a.body && a.body.width}x${a.body && a.body.height}, ${when(a)}) still open at #${b.start}(${when(b)}${b.ok === false ? ', ' + b.failure : ''})`);
  const unended = L.renders.filter((e) => e.ok === null).length;
  if (unended > 0) bad.push(`${unended} requests never ended`);
  return bad;
}

const counters = (page) => page.evaluate(() => window.cohray.counters);
const state = (page) => page.evaluate(() => window.cohray.state);

async function settled(page, what) {
  await page.waitForFunction(() => window.cohray && window.cohray.settled, null, { timeout: WAIT }).catch(() => {
    throw new Error(`${what}: the frame of the current state did not arrive in ${WAIT} ms`);
  });
}

// Waits until a full frame newer than `n` frames is shown and the view is settled.
async function nextFull(page, n, what) {
  await page.waitForFunction((n) => window.cohray && window.cohray.counters.full > n, n, { timeout: WAIT }).catch(() => {
    throw new Error(`${what}: no new exact frame in ${WAIT} ms`);
  });
  await settled(page, what);
}

// The canvas's pixels (RGBA bytes) as the page shows them.
async function pixels(page) {
  const r = await page.evaluate(() => {
    const c = document.getElementById('view');
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let s = '';
    for (let i = 0; i < d.length; i += 8192) s += String.fromCharCode.apply(null, d.subarray(i, i + 8192));
    return { w: c.width, h: c.height, b64: btoa(s) };
  });
  return { w: r.w, h: r.h, data: new Uint8Array(Buffer.from(r.b64, 'base64')) };
}

// Spread of the luminance and the share of pixels away from the background colour.
function content(px, bg = [0, 0, 0]) {
  const n = px.w * px.h;
  let s = 0, s2 = 0, away = 0;
  for (let i = 0; i < n; i++) {
    const [r, g, b] = px.data.subarray(i * 4, i * 4 + 3);
    const y = 0.299 * r + 0.587 * g + 0.114 * b;
    s += y;
    s2 += y * y;
    if (Math.abs(r - bg[0]) + Math.abs(g - bg[1]) + Math.abs(b - bg[2]) > 24) away++;
  }
  const mean = s / n;
  return { std: Math.sqrt(Math.max(0, s2 / n - mean * mean)), away: away / n };
}

// Mean absolute difference per channel (RGB), and the largest one.
function diff(a, b) {
  if (a.w !== b.w || a.h !== b.h) return { mean: Infinity, max: Infinity };
  let s = 0, max = 0;
  for (let i = 0; i < a.data.length; i++) {
    if (i % 4 === 3) continue;
    const d = Math.abs(a.data[i] - b.data[i]);
    s += d;
    if (d > max) max = d;
  }
  return { mean: s / ((a.data.length / 4) * 3), max };
}

// Centroid (x, y) of the pixels away from black, and their count.
function centroid(px) {
  let sx = 0, sy = 0, n = 0;
  for (let y = 0; y < px.h; y++)
    for (let x = 0; x < px.w; x++) {
      const i = (y * px.w + x) * 4;
      if (px.data[i] + px.data[i + 1] + px.data[i + 2] > 30) { sx += x; sy += y; n++; }
    }
  return n ? [sx / n, sy / n, n] : [NaN, NaN, 0];
}

const lastOk = (L) => [...L.renders].reverse().find((e) => e.ok && e.status === 200);
const hashParam = (url, k) => new URLSearchParams(new URL(url).hash.slice(1)).get(k);

// Runs one group of checks; an exception in it is one failure, and the run goes on.
async function step(name, fn) {
  try {
    await fn();
  } catch (e) {
    t.broken(name, e);
  }
}

// ---- the run -----------------------------------------------------------------------------------

const browser = await chromium.launch({
  executablePath: CHROMIUM,
  headless: true,
  args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update', '--no-first-run'],
});
const origin = new URL(BASE).origin;
const ctx = await browser.newContext({ viewport: { width: 1280, height: 800 } });
await ctx.grantPermissions(['clipboard-read', 'clipboard-write'], { origin });
const page = await ctx.newPage();
const L = await watch(page);
let sharedUrl = '', sharedPixels = null;

try {
  await step('default page applies the first preset', async () => {
    const presets = await fetch(BASE + '/api/presets').then((r) => (r.ok ? r.json() : null)).catch(() => null);
    t.ok(presets && Array.isArray(presets.presets) && presets.presets.length > 0, 'GET /api/presets lists presets', JSON.stringify(presets));
    await page.goto(BASE + '/');
    await page.waitForFunction(() => window.cohray && window.cohray.counters.full >= 1, null, { timeout: WAIT });
    await settled(page, 'default page');
    const s = await state(page);
    const p = presets && presets.presets.find((x) => x.volume === 'ct-head');
    t.ok(p && s.volume === 'ct-head', 'default page shows the ct-head preset', `volume ${s.volume}`);
    if (p) {
      const want = JSON.stringify(p.materials.map((m) => [m.range, m.color, m.extinction ?? m.opacity]));
      const got = JSON.stringify(s.materials.map((m) => [[m.lo, m.hi], m.color, m.value]));
      t.ok(want === got, 'the preset\'s materials are in the state', `${got} vs ${want}`);
    }
    const c = content(await pixels(page));
    t.ok(c.std > 8 && c.away > 0.03, 'the preset\'s image is not blank', JSON.stringify(c));
    const info = await page.locator('#vol-info').innerText();
    t.ok(/48 × 48 × 24/.test(info) && /i16/.test(info) && /5 × 5 × 6\.5/.test(info), 'volume panel: dims, type, spacing', info.replace(/\n/g, ' '));
    // The histogram is there when the readout counts voxels under the pointer.
    await page.waitForFunction(() => !document.querySelector('#vol-info').innerText.includes('no histogram') && window.cohray.volume, null, { timeout: 3000 }).catch(() => {});
    const hb = await page.locator('#histogram').boundingBox();
    await page.mouse.move(hb.x + hb.width * 0.02, hb.y + hb.height / 2);
    const ro = await page.locator('#hist-readout').innerText();
    t.ok(/voxels/.test(ro), 'histogram shown (the readout counts voxels)', ro);
    await page.screenshot({ path: join(OUT, 'desktop-preset.png') });
    // The algorithm, stats and curl panels are behind "Advanced" (remembered by the page).
    t.ok(await page.locator('#panel-algorithm').isHidden() && await page.locator('#panel-stats').isHidden(), 'algorithm and stats panels start behind Advanced', '');
    await page.click('#advanced');
    t.ok(await page.locator('#panel-algorithm').isVisible() && await page.locator('#panel-share').isVisible(), 'Advanced shows them', '');
  });

  await step('image arrives and is not blank', async () => {
    const n = (await counters(page)).full;
    await page.goto(BASE + '/' + SCENE);
    await page.waitForFunction((n) => window.cohray && window.cohray.counters.full >= 1, n, { timeout: WAIT });
    await settled(page, 'scene');
    const px = await pixels(page);
    const c = content(px);
    t.ok(px.w === 160 && px.h === 120, 'canvas holds the frame at its size', `${px.w}x${px.h}`);
    t.ok(c.std > 12 && c.away > 0.1, 'image is not blank (luminance std > 12, > 10% off the background)', JSON.stringify(c));
    const e = lastOk(L);
    t.ok(e && e.body.format === 'png' && e.body.width === 160 && e.body.volume === 'phantom:tangent:64', 'exact frame is a PNG of the state', JSON.stringify(e && e.body));
  });

  await step('drag orbits', async () => {
    // Previews keep at least 192 px on the long side: a larger frame for this check.
    let n0 = (await counters(page)).full;
    await page.selectOption('#size', '384x384');
    await nextFull(page, n0, 'size 384');
    const before = await state(page);
    const px0 = await pixels(page);
    const n = (await counters(page)).full;
    const first = L.renders.length;
    const bb = await page.locator('#view').boundingBox();
    const cx = bb.x + bb.width / 2, cy = bb.y + bb.height / 2;
    await page.mouse.move(cx, cy);
    await page.mouse.down();
    for (let i = 1; i <= 12; i++) {
      await page.mouse.move(cx + i * 10, cy + i * 2);
      await page.waitForTimeout(25);
    }
    await page.mouse.up();
    await nextFull(page, n, 'drag');
    const after = await state(page);
    const dragReqs = L.renders.slice(first);
    t.ok(Math.abs(after.camera.azimuth - before.camera.azimuth) > 10, 'drag changes the azimuth', `${before.camera.azimuth} -> ${after.camera.azimuth}`);
    t.ok(Number(hashParam(page.url(), 'azimuth')) === after.camera.azimuth, 'URL holds the new azimuth', page.url());
    const prev = dragReqs.filter((e) => e.body.format === 'jpeg');
    t.ok(prev.length && prev.every((e) => e.body.width < 384 && Math.max(e.body.width, e.body.height) >= 192), 'previews during the drag: smaller JPEGs, at least 192 px on the long side',
      dragReqs.map((e) => `${e.body.width}x${e.body.height} ${e.body.format}`).join(', '));
    const last = dragReqs[dragReqs.length - 1];
    t.ok(last && last.body.format === 'png' && last.body.width === 384 && last.body.camera.azimuth === after.camera.azimuth,
      'after release: the exact PNG of the new view', JSON.stringify(last && last.body.camera));
    const d = diff(px0, await pixels(page));
    t.ok(d.mean > 2, 'the new image differs', JSON.stringify(d));
    n0 = (await counters(page)).full;
    await page.selectOption('#size', '160x120');
    await nextFull(page, n0, 'size back');
  });

  await step('keys, shift-drag, wheel, double-click, projection', async () => {
    let s0 = await state(page);
    let n = (await counters(page)).full;
    await page.locator('#view').focus();
    await page.keyboard.press('ArrowLeft');
    await nextFull(page, n, 'key');
    let s1 = await state(page);
    t.ok(Math.abs(s1.camera.azimuth - s0.camera.azimuth - 5) < 0.02 && s1.camera.elevation === s0.camera.elevation,
      'ArrowLeft turns 5 degrees about the up axis', `${s0.camera.azimuth} -> ${s1.camera.azimuth}`);

    // Shift-drag: a quarter circle around the centre rolls the picture, the view direction stays.
    const bb = await page.locator('#view').boundingBox();
    const cx = bb.x + bb.width / 2, cy = bb.y + bb.height / 2, r = Math.min(bb.width, bb.height) * 0.35;
    n = (await counters(page)).full;
    await page.keyboard.down('Shift');
    await page.mouse.move(cx + r, cy);
    await page.mouse.down();
    for (let i = 1; i <= 6; i++) {
      const a = (i / 6) * (Math.PI / 2);
      await page.mouse.move(cx + r * Math.cos(a), cy + r * Math.sin(a));
      await page.waitForTimeout(20);
    }
    await page.mouse.up();
    await page.keyboard.up('Shift');
    await nextFull(page, n, 'roll');
    const s2 = await state(page);
    t.ok(Math.abs(Math.abs(s2.camera.roll - s1.camera.roll) - 90) < 3 && s2.camera.azimuth === s1.camera.azimuth,
      'shift-drag a quarter turn rolls 90 degrees, azimuth kept', `${s1.camera.roll} -> ${s2.camera.roll}`);

    // Wheel: zoom in, several events in a burst.
    n = (await counters(page)).full;
    await page.mouse.move(cx, cy);
    for (let i = 0; i < 6; i++) {
      await page.mouse.wheel(0, -100);
      await page.waitForTimeout(15);
    }
    await nextFull(page, n, 'wheel');
    const s3 = await state(page);
    t.ok(s3.camera.zoom > 1.5 * s2.camera.zoom, 'wheel up zooms in', `${s2.camera.zoom} -> ${s3.camera.zoom}`);

    n = (await counters(page)).full;
    await page.locator('#view').dblclick();
    await nextFull(page, n, 'reset');
    const s4 = await state(page);
    t.ok(s4.camera.azimuth === 0 && s4.camera.elevation === 0 && s4.camera.roll === 0 && s4.camera.zoom === 1, 'double-click resets the camera', JSON.stringify(s4.camera));

    const px0 = await pixels(page);
    n = (await counters(page)).full;
    await page.click('#proj-persp');
    await nextFull(page, n, 'perspective');
    const s5 = await state(page);
    const e = lastOk(L);
    t.ok(s5.camera.projection === 'perspective' && e.body.camera.projection === 'perspective' && e.body.camera.fov === 30,
      'projection toggle asks for perspective (with its fov)', JSON.stringify(e.body.camera));
    t.ok(diff(px0, await pixels(page)).mean > 0.5, 'and the image changes', '');
    // Back to the scene's view for the rest.
    n = (await counters(page)).full;
    await page.evaluate((h) => { location.hash = h; }, SCENE.slice(1));
    await nextFull(page, n, 'hash edit');
    s0 = await state(page);
    t.ok(s0.camera.projection === 'orthographic' && s0.camera.azimuth === 30, 'editing the URL by hand applies it', JSON.stringify(s0.camera));
  });

  await step('stale slow request is aborted, the server cancels it', async () => {
    const st0 = await fetch(BASE + '/api/stats').then((r) => r.json());
    const first = L.renders.length;
    await page.selectOption('#algorithm', 'reference');
    await settled(page, 'reference');
    await page.selectOption('#size', '1024x1024');
    await page.waitForFunction(() => window.cohray.counters.sent > 0 && document.getElementById('busy').hidden === false, null, { timeout: WAIT });
    await page.waitForTimeout(300);
    await page.selectOption('#algorithm', 'coherent');
    await settled(page, 'back to coherent');
    const big = L.renders.slice(first).find((e) => e.body.width === 1024 && e.body.algorithm === 'reference');
    t.ok(big && big.ok === false && /ABORT/i.test(big.failure || ''), 'the slow reference frame was aborted by the new one', big ? `${big.ok} ${big.failure}` : 'not sent');
    const fin = L.renders.slice(first).pop();
    t.ok(fin.ok && fin.body.width === 1024 && fin.body.algorithm === 'coherent', 'the new frame arrived', JSON.stringify(fin.body).slice(0, 120));
    let cancelled = 0;
    for (let i = 0; i < 40 && cancelled <= st0.renders.cancelled; i++) {
      cancelled = (await fetch(BASE + '/api/stats').then((r) => r.json())).renders.cancelled;
      if (cancelled <= st0.renders.cancelled) await new Promise((r) => setTimeout(r, 100));
    }
    t.ok(cancelled > st0.renders.cancelled, 'the server counts the aborted render as cancelled', `${st0.renders.cancelled} -> ${cancelled}`);
    await page.selectOption('#size', '160x120');
    await settled(page, 'small again');
  });

  await step('editing a material', async () => {
    const px0 = await pixels(page);
    let n = (await counters(page)).full;
    await page.locator('#materials .mat[data-index="0"] .mat-color').fill('#ff0000');
    await nextFull(page, n, 'colour');
    let e = lastOk(L);
    t.ok(JSON.stringify(e.body.materials[0].color) === '[1,0,0]', 'colour picker -> request colour [1,0,0]', JSON.stringify(e.body.materials[0]));
    const px1 = await pixels(page);
    t.ok(diff(px0, px1).mean > 1, 'new colour changes the image', JSON.stringify(diff(px0, px1)));

    // Drag material 1's lower edge (value 30) on the histogram up to about 66, past the cube's
    // value (60): the cube leaves material 1.
    const s0 = await state(page);
    await page.locator('#histogram').scrollIntoViewIfNeeded();
    const hb = await page.locator('#histogram').boundingBox();
    const dom = await page.evaluate(() => window.cohray.histogramDomain);
    const x = (v) => hb.x + ((v - dom[0]) / (dom[1] - dom[0])) * hb.width;
    n = (await counters(page)).full;
    await page.mouse.move(x(30), hb.y + hb.height * 0.5);
    await page.mouse.down();
    for (let i = 1; i <= 6; i++) {
      await page.mouse.move(x(30 + 6 * i), hb.y + hb.height * 0.5);
      await page.waitForTimeout(20);
    }
    await page.mouse.up();
    await nextFull(page, n, 'histogram drag');
    const s1 = await state(page);
    const m0 = s1.materials[0];
    t.ok(m0.lo > 62 && m0.lo < 70 && m0.hi === s0.materials[0].hi, 'histogram drag moves the range edge', JSON.stringify(s1.materials.map((m) => [m.lo, m.hi])));
    const rowLo = await page.locator('#materials .mat[data-index="0"] .mat-lo').inputValue();
    t.ok(Number(rowLo) === m0.lo, 'the row shows the dragged value', rowLo);
    e = lastOk(L);
    t.ok(e.body.materials[0].range[0] === m0.lo, 'the request has the dragged range', JSON.stringify(e.body.materials[0].range));
    const d = diff(px1, await pixels(page));
    t.ok(d.mean > 3, 'the image changes (the cube is no longer drawn)', JSON.stringify(d));

    // Add (in the widest free stretch), then remove: back to the very same picture.
    const px2 = await pixels(page);
    n = (await counters(page)).full;
    await page.click('#mat-add');
    await nextFull(page, n, 'add');
    const s2 = await state(page);
    const ai = s2.materials.findIndex((m) => !s1.materials.some((o) => o.lo === m.lo && o.hi === m.hi));
    const added = s2.materials[ai];
    t.ok(s2.materials.length === 3 && lastOk(L).body.materials.length === 3 && added && added.lo >= dom[0] && added.hi <= s1.materials[0].lo,
      '"Add material" adds a range in the free stretch below the others', JSON.stringify(s2.materials.map((m) => [m.lo, m.hi])));
    n = (await counters(page)).full;
    await page.click(`#materials .mat[data-index="${ai}"] .mat-del`);
    await nextFull(page, n, 'remove');
    t.ok((await state(page)).materials.length === 2 && diff(px2, await pixels(page)).max === 0, 'removing it gives back the same picture', '');
    // Drag on empty histogram space: a new range there.
    n = (await counters(page)).full;
    await page.mouse.move(x(10), hb.y + hb.height * 0.5);
    await page.mouse.down();
    for (let i = 1; i <= 4; i++) {
      await page.mouse.move(x(10 + 10 * i), hb.y + hb.height * 0.5);
      await page.waitForTimeout(20);
    }
    await page.mouse.up();
    await nextFull(page, n, 'drag-create');
    const s3 = await state(page);
    const ci = s3.materials.findIndex((m) => Math.abs(m.lo - 10) < 3);
    const m2 = s3.materials[ci];
    t.ok(s3.materials.length === 3 && m2 && Math.abs(m2.lo - 10) < 3 && Math.abs(m2.hi - 50) < 3, 'dragging on empty histogram space adds that range', JSON.stringify(s3.materials.map((m) => [m.lo, m.hi])));
    n = (await counters(page)).full;
    await page.click(`#materials .mat[data-index="${ci}"] .mat-del`);
    await nextFull(page, n, 'remove 2');
  });

  await step('stats panel shows the frame\'s stats', async () => {
    await settled(page, 'stats');
    const e = lastOk(L);
    const stats = JSON.parse(e.statsHeader);
    const cells = await page.$$eval('[data-stat]', (els) => els.map((x) => [x.dataset.stat, x.dataset.kind, x.textContent]));
    const get = (o, p) => p.split('.').reduce((v, k) => (v == null ? undefined : v[k]), o);
    const bad = [];
    for (const [path, kind, text] of cells) {
      const want = get(stats, path);
      const shown = Number(text.replace(/,/g, ''));
      const okv = typeof want === 'number' && (kind === 'ms' ? Math.abs(shown - want) <= 0.005 + 1e-9 : shown === want);
      if (!okv) bad.push(`${path}: shown ${text}, header ${want}`);
    }
    t.ok(cells.length >= 20 && bad.length === 0, `all ${cells.length} figures equal the X-Cohray-Stats header`, bad.join('; '));
    t.ok(stats.rays === 160 * 120, 'and they are this frame\'s (rays = 160 x 120)', String(stats.rays));
    const missing = ['time_ms.queue', 'time_ms.render', 'time_ms.encode', 'time_ms.total', 'cells.blank', 'cells.voxel',
      'cells.complex', 'splits.reused', 'tiles.count'].filter((p) => !cells.some((c) => c[0] === p));
    t.ok(missing.length === 0, 'queue, render, encode, total, cells by class, splits reused, tiles are shown', missing.join(', '));
    const head = await page.locator('#stats-head').innerText();
    t.ok(/160×120 PNG/.test(head), 'stats head names the frame', head);
    const chartInk = await page.evaluate(() => {
      const c = document.getElementById('chart');
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      let blue = 0;
      for (let i = 0; i < d.length; i += 4) if (d[i + 2] > 200 && d[i] < 120) blue++;
      return blue;
    });
    t.ok(chartInk > 20, 'frame-time chart has render bars', String(chartInk));
  });

  await step('server errors are shown', async () => {
    let n = (await counters(page)).full;
    await page.selectOption('#algorithm', 'fixed');
    await nextFull(page, n, 'fixed');
    let resP = page.waitForResponse((r) => isRender(r.request()) && r.status() === 400, { timeout: WAIT });
    await page.locator('#step').fill('0');
    let res = await resP;
    let j = await res.json();
    await page.waitForSelector('#error:not([hidden])', { timeout: 5000 });
    let msg = await page.locator('#error').innerText();
    t.ok(j.field === 'step' && msg.includes(j.error) && msg.includes('400'), 'fixed step 0: the server\'s message is shown', `${msg} / ${JSON.stringify(j)}`);
    t.ok(await page.locator('#step').evaluate((x) => x.classList.contains('invalid')), 'and the step field is marked');
    await page.screenshot({ path: join(OUT, 'desktop-error.png') });
    n = (await counters(page)).full;
    await page.locator('#step').fill('0.5');
    await nextFull(page, n, 'step 0.5');
    t.ok(await page.locator('#error').isHidden(), 'a good frame clears the message');

    resP = page.waitForResponse((r) => isRender(r.request()) && r.status() === 400, { timeout: WAIT });
    const lo0 = await page.locator('#materials .mat[data-index="0"] .mat-lo').inputValue();
    await page.locator('#materials .mat[data-index="0"] .mat-lo').fill('200');
    res = await resP;
    j = await res.json();
    await page.waitForSelector('#error:not([hidden])', { timeout: 5000 });
    msg = await page.locator('#error').innerText();
    t.ok(j.field === 'materials[0].range' && /lo < hi/.test(j.error) && msg.includes(j.error), 'range lo > hi: the server\'s message is shown', `${msg} / ${JSON.stringify(j)}`);
    t.ok(await page.locator('#materials .mat[data-index="0"]').evaluate((x) => x.classList.contains('invalid')), 'and the material is marked');
    n = (await counters(page)).full;
    await page.locator('#materials .mat[data-index="0"] .mat-lo').fill(lo0);
    await nextFull(page, n, 'range restored');
    n = (await counters(page)).full;
    await page.selectOption('#algorithm', 'coherent');
    await nextFull(page, n, 'coherent');
  });

  await step('copy as curl renders the same image', async () => {
    await settled(page, 'curl');
    await page.click('#copy-curl');
    await page.waitForFunction(() => /copied|clipboard/.test(document.getElementById('copy-note').textContent), null, { timeout: 5000 });
    const clip = await page.evaluate(() => navigator.clipboard.readText());
    const shown = await page.locator('#curl').inputValue();
    t.ok(clip === shown && clip.startsWith('curl '), 'clipboard holds the command shown', clip.slice(0, 80));
    // Its arguments, through sh with curl replaced by a printer: the exact JSON body and URL.
    const args = execFileSync('sh', ['-c', 'curl() { for a in "$@"; do printf "%s\\n" "$a"; done; }; ' + clip]).toString().split('\n');
    const e = lastOk(L);
    const body = args[args.indexOf('--data-binary') + 1];
    t.ok(body === e.req.postData(), 'its body is the request of the frame shown', `${body} vs ${e.req.postData()}`);
    t.ok(args.includes(origin + '/api/render') && args[args.indexOf('-o') + 1] === 'out.png', 'absolute URL and -o out.png', args.join(' '));
    const dir = mkdtempSync(join(tmpdir(), 'cohray-curl-'));
    try {
      execFileSync('sh', ['-c', clip], { cwd: dir, timeout: 30000 });
      const png = readFileSync(join(dir, 'out.png'));
      const got = await e.bytes;
      const sha = (b) => createHash('sha256').update(b).digest('hex');
      t.ok(got && sha(png) === sha(got), 'curl writes the very bytes the page received', `${png.length} vs ${got && got.length} bytes`);
      const img = decodePNG(png);
      const px = await pixels(page);
      const d = diff({ w: img.width, h: img.height, data: img.data }, px);
      let alphaOk = true;
      for (let i = 3; i < img.data.length; i += 4) if (img.data[i] !== px.data[i]) { alphaOk = false; break; }
      t.ok(d.max === 0 && alphaOk, 'its pixels (decoded in Node) equal the canvas exactly', JSON.stringify(d));
    } finally {
      rmSync(dir, { recursive: true, force: true });
    }
  });

  await step('URL round trip', async () => {
    await settled(page, 'url');
    const url = page.url();
    const s0 = await state(page);
    const px0 = await pixels(page);
    await page.reload();
    await page.waitForFunction(() => window.cohray && window.cohray.counters.full >= 1, null, { timeout: WAIT });
    await settled(page, 'reload');
    t.ok(page.url() === url, 'reload keeps the URL', page.url());
    t.ok(JSON.stringify(await state(page)) === JSON.stringify(s0), 'reload restores the state', '');
    const d = diff(px0, await pixels(page));
    t.ok(d.max === 0, 'reload shows the same pixels', JSON.stringify(d));
    sharedUrl = url;
    sharedPixels = px0;
    const p2 = await ctx.newPage();
    await p2.goto(url);
    await p2.waitForFunction(() => window.cohray && window.cohray.counters.full >= 1, null, { timeout: WAIT });
    await settled(p2, 'shared link');
    t.ok(diff(px0, await pixels(p2)).max === 0, 'the link in another tab shows the same pixels', '');
    await p2.close();
    await page.screenshot({ path: join(OUT, 'desktop.png') });
  });

  await step('a volume in patient space: axes, warnings, named views', async () => {
    await page.goto(BASE + '/');
    await page.waitForFunction(() => window.cohray && window.cohray.counters.full >= 1, null, { timeout: WAIT });
    await settled(page, 'default page');
    await page.selectOption('#volume', 'patient');
    await page.waitForFunction(() => window.cohray.volume && window.cohray.volume.id === 'patient', null, { timeout: WAIT });
    await settled(page, 'patient volume');
    const info = await page.locator('#vol-info').innerText();
    t.ok(/RAS \(patient/.test(info) && /origin/.test(info), 'volume panel: patient axes and origin', info.replace(/\n/g, ' '));
    const warn = await page.locator('#vol-warnings').innerText().catch(() => '');
    t.ok(await page.locator('#vol-warnings').isVisible() && /AnatomicalOrientation RAI disagrees/.test(warn), 'the loader\'s warning is shown beside the volume', warn);
    t.ok(await page.locator('#views').isVisible(), 'named view buttons shown for a patient volume', '');
    const n = (await counters(page)).full;
    await page.click('#views button[data-view="left"]');
    await page.waitForFunction((n) => window.cohray.counters.full > n, n, { timeout: WAIT });
    await settled(page, 'left view');
    const s = await state(page);
    t.ok(s.camera.azimuth === 90 && s.camera.elevation === 0 && s.camera.roll === 0 && s.axis === 'y', 'L: the patient\'s left view (azimuth 90, level, superior up)', JSON.stringify(s.camera));
    const e = lastOk(L);
    // The angle camera, or (the volume's preset has its own centre) an explicit eye: from the
    // patient's left, +x in LPS.
    const ec = e && e.body.camera;
    const fromLeft = ec && (ec.azimuth === 90 || (ec.eye && (ec.eye[0] - ec.center[0]) / Math.hypot(...ec.eye.map((v, i) => v - ec.center[i])) > 0.9999));
    t.ok(e && e.body.volume === 'patient' && fromLeft, 'the left view is rendered', JSON.stringify(ec));
    const c = content(await pixels(page));
    t.ok(c.std > 4, 'the left view is not blank', JSON.stringify(c));
    await page.screenshot({ path: join(OUT, 'desktop-patient-left.png') });
    // Back on a volume without orientation, the buttons go.
    await page.selectOption('#volume', 'ct-head');
    await page.waitForFunction(() => window.cohray.volume && window.cohray.volume.id === 'ct-head', null, { timeout: WAIT });
    t.ok(!(await page.locator('#views').isVisible()) && !(await page.locator('#vol-warnings').isVisible()), 'no named views or warnings for ct-head', '');
  });

  await step('compare with reference', async () => {
    await settled(page, 'compare');
    const px = await pixels(page);
    await page.click('#compare');
    await page.waitForFunction(() => document.getElementById('compare-result').dataset.max !== undefined ||
      /no comparison/.test(document.getElementById('compare-result').textContent), null, { timeout: WAIT });
    const text = await page.locator('#compare-result').innerText();
    // The same comparison here: the reference image through the API, decoded in Node.
    const body = { ...JSON.parse(lastOk(L).req.postData()), algorithm: 'reference' };
    delete body.split;
    const res = await fetch(BASE + '/api/render', { method: 'POST', body: JSON.stringify(body) });
    const ref = decodePNG(Buffer.from(await res.arrayBuffer()));
    let max = 0;
    for (let i = 0; i < ref.data.length; i++) max = Math.max(max, Math.abs(ref.data[i] - px.data[i]));
    const m = /max difference (\d+) of 255/.exec(text);
    t.ok(m && Number(m[1]) === max, 'compare reports the max difference to the reference', `${text} / measured ${max}`);
    t.ok(await settled(page, 'after compare').then(() => true), 'the view is unchanged by the comparison', '');
    t.ok(diff(px, await pixels(page)).max === 0, 'and shows the same pixels', '');
  });

  // Mouse helpers for range sliders: a click on the track at fraction f of its width.
  const clickSlider = async (sel, f) => {
    await page.locator(sel).scrollIntoViewIfNeeded();
    const b = await page.locator(sel).boundingBox();
    await page.mouse.click(b.x + 8 + f * (b.width - 16), b.y + b.height / 2);
  };
  const defaultPage = async (what) => {
    await page.goto(BASE + '/');
    await page.waitForFunction(() => window.cohray && window.cohray.counters.full >= 1, null, { timeout: WAIT });
    await settled(page, what);
  };

  await step('transfer-function editor and presets', async () => {
    await defaultPage('tf: default page');
    const range = (await page.evaluate(() => window.cohray.volume.range));
    let n = (await counters(page)).full;
    await page.selectOption('#tf-preset', 'lib:ct-bone');
    await nextFull(page, n, 'ct-bone preset');
    let s = await state(page);
    let e = lastOk(L);
    const want = presetTF(TF_PRESETS.find((p) => p.id === 'ct-bone'), range[0], range[1]);
    t.ok(JSON.stringify(e.body.transfer_function) === JSON.stringify(want.tf) && !('materials' in e.body) && JSON.stringify(e.body.shading) === JSON.stringify(want.shading),
      'library preset "CT bone" in one click: its transfer function and shading are sent', JSON.stringify(e.body).slice(0, 300));
    const shown = async () => page.$eval('#tf-preset', (x) => x.options[x.selectedIndex].textContent);
    t.ok(s.preset === 'lib:ct-bone' && (await shown()) === 'CT bone', 'and it is shown as the current preset', `${s.preset} / ${await shown()}`);
    t.ok(await page.locator('#tf-canvas').isVisible() && await page.locator('#materials').isHidden(), 'the transfer-function editor replaces the materials list', '');
    const px0 = await pixels(page);

    // Drag the point (641, 0.72) down to opacity 0.1 (the curve's y is sqrt(opacity)).
    await page.locator('#tf-canvas').scrollIntoViewIfNeeded();
    const cb = await page.locator('#tf-canvas').boundingBox();
    const dom = await page.evaluate(() => window.cohray.histogramDomain);
    const X = (v) => cb.x + ((v - dom[0]) / (dom[1] - dom[0])) * cb.width;
    const Y = (a) => cb.y + 6 + (cb.height - 22) * (1 - Math.sqrt(a));
    n = (await counters(page)).full;
    await page.mouse.move(X(641), Y(0.72));
    await page.mouse.down();
    for (let i = 1; i <= 6; i++) {
      await page.mouse.move(X(641), Y(0.72 + (0.1 - 0.72) * (i / 6)));
      await page.waitForTimeout(20);
    }
    await page.mouse.up();
    await nextFull(page, n, 'tf point drag');
    s = await state(page);
    const p2 = s.tf.opacity[2];
    const vtol = (dom[1] - dom[0]) / 100;
    t.ok(Math.abs(p2[1] - 0.1) < 0.03 && Math.abs(p2[0] - 641) < vtol, 'dragging an opacity point moves it (opacity 0.72 -> 0.1)', JSON.stringify(s.tf.opacity));
    t.ok(JSON.stringify(lastOk(L).body.transfer_function.opacity) === JSON.stringify(s.tf.opacity), 'the request has the edited curve', '');
    t.ok(s.preset === '' && (await shown()) === '— custom —', 'an edit ends "current preset"', `${s.preset} / ${await shown()}`);
    const px1 = await pixels(page);
    t.ok(diff(px0, px1).mean > 1, 'the edited curve changes the image', JSON.stringify(diff(px0, px1)));
    await page.screenshot({ path: join(OUT, 'desktop-tf.png') });

    // Press on empty space: a point there, in value order; double-click it: gone.
    n = (await counters(page)).full;
    const vAdd = Number((dom[0] + 0.85 * (dom[1] - dom[0])).toPrecision(4));
    await page.mouse.click(X(vAdd), Y(0.5));
    await nextFull(page, n, 'tf add point');
    s = await state(page);
    const vs = s.tf.opacity.map((q) => q[0]);
    const added = s.tf.opacity.find((q) => Math.abs(q[0] - vAdd) < vtol && Math.abs(q[1] - 0.5) < 0.05);
    t.ok(s.tf.opacity.length === 5 && added && vs.every((v, i) => i === 0 || v >= vs[i - 1]), 'pressing on empty space adds a point there, in value order', JSON.stringify(s.tf.opacity));
    n = (await counters(page)).full;
    await page.mouse.dblclick(X(vAdd), Y(0.5));
    await nextFull(page, n, 'tf delete point');
    s = await state(page);
    t.ok(s.tf.opacity.length === 4 && !s.tf.opacity.some((q) => Math.abs(q[0] - vAdd) < vtol), 'double-clicking a point removes it', JSON.stringify(s.tf.opacity));

    // The colour bar: a press adds a colour point; the colour input colours it.
    const bb = await page.locator('#tf-bar').boundingBox();
    n = (await counters(page)).full;
    await page.mouse.click(bb.x + 0.9 * bb.width, bb.y + bb.height / 2);
    const vCol = dom[0] + 0.9 * (dom[1] - dom[0]);
    await nextFull(page, n, 'tf colour point');
    s = await state(page);
    t.ok(s.tf.color.length === 5, 'a press on the colour bar adds a colour point', JSON.stringify(s.tf.color));
    n = (await counters(page)).full;
    await page.locator('#tf-color').fill('#00ff00');
    await nextFull(page, n, 'tf colour');
    e = lastOk(L);
    const cp = e.body.transfer_function.color.find((q) => Math.abs(q[0] - vCol) < vtol);
    t.ok(cp && cp[1] === 0 && cp[2] === 1 && cp[3] === 0, 'the colour input sets the picked point\'s colour in the request', JSON.stringify(e.body.transfer_function.color));
  });

  await step('shading and modes', async () => {
    await settled(page, 'modes');
    const px0 = await pixels(page);
    let n = (await counters(page)).full;
    await page.click('#shading');
    await nextFull(page, n, 'shading off');
    t.ok(!('shading' in lastOk(L).body) && diff(px0, await pixels(page)).mean > 0.5, 'shading off: not sent, and the image changes', JSON.stringify(diff(px0, await pixels(page))));
    n = (await counters(page)).full;
    await page.click('#shading');
    await nextFull(page, n, 'shading on');
    t.ok(lastOk(L).body.shading && diff(px0, await pixels(page)).max === 0, 'shading on again: the same image as before', '');
    n = (await counters(page)).full;
    await page.locator('#sh-specular').fill('0.9');
    await nextFull(page, n, 'specular');
    t.ok(lastOk(L).body.shading.specular === 0.9 && diff(px0, await pixels(page)).mean > 0.2, 'a shading coefficient is sent and changes the image', JSON.stringify(lastOk(L).body.shading));
    for (const m of ['mip', 'minip', 'average', 'isosurface']) {
      n = (await counters(page)).full;
      await page.selectOption('#mode', m);
      await nextFull(page, n, m);
      const b = lastOk(L).body;
      const d = diff(px0, await pixels(page));
      t.ok(b.mode === m && d.mean > 1 && (m !== 'isosurface' || Number.isFinite(b.iso)), `mode ${m}: sent, and the image differs from composite`, `${JSON.stringify({ mode: b.mode, iso: b.iso })} ${JSON.stringify(d)}`);
      if (m === 'isosurface') {
        await page.screenshot({ path: join(OUT, 'desktop-iso.png') });
        const pi = await pixels(page);
        const iso0 = b.iso;
        n = (await counters(page)).full;
        await clickSlider('#iso', 0.3);
        await nextFull(page, n, 'iso slider');
        const b2 = lastOk(L).body;
        t.ok(b2.iso !== iso0 && Math.abs((await state(page)).iso - b2.iso) < 1e-9 && diff(pi, await pixels(page)).mean > 0.5, 'the iso slider moves the surface', `${iso0} -> ${b2.iso}`);
      }
    }
    n = (await counters(page)).full;
    await page.selectOption('#mode', 'composite');
    await nextFull(page, n, 'composite');
    t.ok(!('mode' in lastOk(L).body) && !('iso' in lastOk(L).body), 'composite: mode and iso left out', '');
  });

  await step('crop box and clip planes', async () => {
    await defaultPage('crop: default page');
    // Strips left and right of the head, rows in the middle: there the test CT's head-rest
    // (wider than the head, behind it) is all there is (desktop-preset.png).
    const side = (px) => {
      let lit = 0, all = 0;
      for (let y = Math.floor(px.h * 0.35); y < px.h * 0.65; y++)
        for (const [f0, f1] of [[0.16, 0.22], [0.79, 0.84]])
          for (let x = Math.floor(px.w * f0); x < px.w * f1; x++) {
            const i = (y * px.w + x) * 4;
            all++;
            if (px.data[i] + px.data[i + 1] + px.data[i + 2] > 24) lit++;
          }
      return lit / all;
    };
    const px0 = await pixels(page);
    const before = side(px0);
    let n = (await counters(page)).full;
    await clickSlider('#crop-jlo', 0.15);
    await nextFull(page, n, 'crop');
    const e = lastOk(L);
    const after = side(await pixels(page));
    t.ok(Array.isArray(e.body.crop) && e.body.crop[2] > 12 && e.body.crop[3] === 235, 'the crop slider sends a crop box (y from the slider, in world mm)', JSON.stringify(e.body.crop));
    t.ok(before > 0.5 && after < 0.002, 'cropping takes the head-rest away: its pixels go to the background', `lit share of the side strips ${before.toFixed(3)} -> ${after.toFixed(4)}`);
    await page.screenshot({ path: join(OUT, 'desktop-crop.png') });
    n = (await counters(page)).full;
    await page.click('#crop-on');
    await nextFull(page, n, 'crop off');
    t.ok(!('crop' in lastOk(L).body) && diff(px0, await pixels(page)).max === 0, 'crop off: the picture as before', '');

    const pxa = await pixels(page);
    n = (await counters(page)).full;
    await page.click('#clip-k-on');
    await nextFull(page, n, 'k plane');
    let b = lastOk(L).body;
    t.ok(b.clip_planes && b.clip_planes.length === 1 && JSON.stringify(b.clip_planes[0].normal) === '[0,0,1]' && b.clip_planes[0].point[2] === 74.75,
      'the k plane: an index plane at the middle, keeping the upper side', JSON.stringify(b.clip_planes));
    t.ok(diff(pxa, await pixels(page)).mean > 1, 'and it cuts the image', '');
    n = (await counters(page)).full;
    await page.click('#clip-k-flip');
    await nextFull(page, n, 'k flip');
    b = lastOk(L).body;
    t.ok(JSON.stringify(b.clip_planes[0].normal) === '[0,0,-1]', 'flip keeps the other side', JSON.stringify(b.clip_planes));
    n = (await counters(page)).full;
    await page.click('#clip-k-on');
    await nextFull(page, n, 'k off');
    n = (await counters(page)).full;
    await clickSlider('#clip-view', 0.65);
    await nextFull(page, n, 'view plane');
    b = lastOk(L).body;
    // The preset looks from +y: the plane's normal points away from the eye, -y.
    t.ok(b.clip_planes && b.clip_planes.length === 1 && b.clip_planes[0].normal[1] < -0.999, 'the view plane: across the view direction, keeping the far side', JSON.stringify(b.clip_planes));
    t.ok(diff(pxa, await pixels(page)).mean > 1, 'and it cuts the image', '');
    const s = await state(page);
    await page.reload();
    await page.waitForFunction(() => window.cohray && window.cohray.counters.full >= 1, null, { timeout: WAIT });
    await settled(page, 'reload with planes');
    // Looking along -j, the view plane is an index plane of j: the panel shows it as that.
    t.ok(JSON.stringify((await state(page)).clip_planes) === JSON.stringify(s.clip_planes) && await page.locator('#clip-j-on').isChecked() &&
      !(await page.locator('#clip-view-on').isChecked()), 'planes survive a reload (URL) and the panel shows them (this one as the j plane)', '');
    n = (await counters(page)).full;
    await page.click('#clip-j-on');
    await nextFull(page, n, 'view plane off');
  });

  await step('slice views', async () => {
    await defaultPage('slices');
    await page.check('#slices-on');
    await page.waitForFunction(() => ['axial', 'coronal', 'sagittal'].every((n) => Number(document.getElementById('slice-' + n).dataset.loaded || 0) >= 1), null, { timeout: WAIT });
    // Each view's canvas against the endpoint's PNG, decoded here and mapped the same way.
    const viewPx = (name) => page.evaluate((name) => {
      const c = document.getElementById('slice-' + name);
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      return { w: c.width, h: c.height, src: c.dataset.src, map: JSON.parse(c.dataset.map), index: Number(c.dataset.index), data: Array.from(d) };
    }, name);
    const matches = async (name) => {
      const v = await viewPx(name);
      const png = decodePNG(Buffer.from(await (await fetch(BASE + v.src)).arrayBuffer()));
      const [sx, sy, tr] = v.map;
      let bad = 0;
      for (let y = 0; y < png.height; y++)
        for (let x = 0; x < png.width; x++) {
          const a = sx > 0 ? x : png.width - 1 - x, b = sy > 0 ? y : png.height - 1 - y;
          const [X, Y] = tr ? [b, a] : [a, b];
          if (v.data[(Y * v.w + X) * 4] !== png.data[(y * png.width + x) * 4]) bad++;
        }
      return { v, png, bad };
    };
    for (const name of ['axial', 'coronal', 'sagittal']) {
      const { v, png, bad } = await matches(name);
      t.ok(bad === 0 && png.width * png.height > 100, `slice view ${name}: the endpoint's slice exactly (${png.width}x${png.height}, ${v.src.split('?')[1]})`, `${bad} pixels differ`);
    }
    await page.screenshot({ path: join(OUT, 'desktop-slices.png') });
    // A press in the axial view at (25%, 70%) of it: the coronal and sagittal views go there.
    const before = await Promise.all(['axial', 'coronal', 'sagittal'].map(viewPx));
    const ab = await page.locator('#slice-axial').boundingBox();
    const loads = await page.evaluate(() => [Number(document.getElementById('slice-coronal').dataset.loaded), Number(document.getElementById('slice-sagittal').dataset.loaded)]);
    await page.mouse.click(ab.x + ab.width * 0.25, ab.y + ab.height * 0.7);
    await page.waitForFunction((n) => Number(document.getElementById('slice-coronal').dataset.loaded) > n[0] && Number(document.getElementById('slice-sagittal').dataset.loaded) > n[1], loads, { timeout: WAIT });
    const after = await Promise.all(['axial', 'coronal', 'sagittal'].map(viewPx));
    // The axial view of the test CT (no patient axes) shows i to the right and j down, 48 x 48.
    const wantI = 0.25 * 48 - 0.5, wantJ = 0.7 * 48 - 0.5;
    t.ok(Math.abs(after[2].index - wantI) < 0.6 && Math.abs(after[1].index - wantJ) < 0.6 && after[0].index === before[0].index,
      'a press in the axial view moves the sagittal (i) and coronal (j) slices to it, the axial stays', `i ${before[2].index} -> ${after[2].index} (want ${wantI}), j ${before[1].index} -> ${after[1].index} (want ${wantJ})`);
    for (const name of ['coronal', 'sagittal']) {
      const { bad } = await matches(name);
      t.ok(bad === 0, `and the ${name} view shows its new slice`, `${bad} pixels differ`);
    }
    const cross = await page.evaluate(() => {
      const o = document.querySelector('#slice-axial + .slice-over');
      const d = o.getContext('2d').getImageData(0, 0, o.width, o.height).data;
      let n = 0;
      for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++;
      return n;
    });
    t.ok(cross > 50, 'the crosshair is drawn', String(cross));
    // Window / level: a preset, then a right-drag.
    await page.selectOption('#wl-preset', 'brain');
    await page.waitForFunction(() => /window=80&level=40/.test(document.getElementById('slice-axial').dataset.src || ''), null, { timeout: WAIT });
    t.ok(await page.locator('#wl-window').inputValue() === '80' && await page.locator('#wl-level').inputValue() === '40', 'window preset CT brain: 80 / 40', '');
    const w0 = Number(await page.locator('#wl-window').inputValue());
    await page.mouse.move(ab.x + ab.width * 0.5, ab.y + ab.height * 0.5);
    await page.mouse.down({ button: 'right' });
    for (let i = 1; i <= 5; i++) { await page.mouse.move(ab.x + ab.width * 0.5 + 12 * i, ab.y + ab.height * 0.5); await page.waitForTimeout(20); }
    await page.mouse.up({ button: 'right' });
    const w1 = Number(await page.locator('#wl-window').inputValue());
    t.ok(w1 > w0 + 100, 'right-drag to the right widens the window', `${w0} -> ${w1}`);
    // The wheel steps the axial slice.
    const k0 = (await viewPx('axial')).index;
    await page.mouse.move(ab.x + ab.width * 0.5, ab.y + ab.height * 0.5);
    await page.mouse.wheel(0, -100);
    await page.waitForFunction((k0) => Number(document.getElementById('slice-axial').dataset.index) !== k0, k0, { timeout: WAIT });
    const k1 = (await viewPx('axial')).index;
    t.ok(Math.abs(k1 - Math.round(k0) - 1) < 1e-9, 'the wheel steps the axial slice by one', `${k0} -> ${k1}`);
    // The 3D view clipped at the axial slice: a k plane through the point.
    const n = (await counters(page)).full;
    await page.selectOption('#slice-clip', 'axial');
    await nextFull(page, n, 'clip at slice');
    const b = lastOk(L).body;
    t.ok(b.clip_planes && b.clip_planes.length === 1 && JSON.stringify(b.clip_planes[0].normal) === '[0,0,1]' && Math.abs(b.clip_planes[0].point[2] - k1 * 6.5) < 0.01,
      '"clip 3D at axial": a k plane at the axial slice', JSON.stringify(b.clip_planes));
    await page.screenshot({ path: join(OUT, 'desktop-slices-clip.png') });
    await page.selectOption('#slice-clip', '');
    await page.uncheck('#slices-on');
  });

  await step('pan, zoom toward the cursor, reset to the preset, orientation letters', async () => {
    await defaultPage('navigation');
    const sp = await state(page);
    // Orthographic: a pan moves every depth alike, so the centroid follows exactly.
    let n = (await counters(page)).full;
    await page.click('#proj-ortho');
    await nextFull(page, n, 'ortho');
    const bb = await page.locator('#view').boundingBox();
    const k = 512 / bb.width; // canvas pixels per CSS pixel
    // Zoom out with the cursor on the picture's centroid, off the image's centre: everything
    // stays in the picture, scaled about the cursor, so the centroid stays under it.
    const z0 = await state(page);
    const cz = centroid(await pixels(page));
    n = (await counters(page)).full;
    await page.mouse.move(bb.x + bb.width * 0.3, bb.y + bb.height * 0.3);
    await page.mouse.move(bb.x + (cz[0] + 0.5) / k, bb.y + (cz[1] + 0.5) / k);
    await page.mouse.wheel(0, 100);
    await page.waitForTimeout(30);
    await page.mouse.wheel(0, 100);
    await nextFull(page, n, 'zoom at cursor');
    const z1 = await state(page);
    const cz1 = centroid(await pixels(page));
    t.ok(z1.camera.zoom < z0.camera.zoom / 1.2 && Math.hypot(cz1[0] - cz[0], cz1[1] - cz[1]) < 1.5 && Array.isArray(z1.camera.center), 'the wheel zooms toward the cursor (the point under it stays)',
      `zoom ${z0.camera.zoom} -> ${z1.camera.zoom}, centroid ${cz.slice(0, 2).map((x) => x.toFixed(1))} -> ${cz1.slice(0, 2).map((x) => x.toFixed(1))}`);
    const s0 = await state(page);
    const c0 = centroid(await pixels(page));
    n = (await counters(page)).full;
    await page.mouse.move(bb.x + bb.width / 2, bb.y + bb.height / 2);
    await page.mouse.down({ button: 'right' });
    for (let i = 1; i <= 6; i++) { await page.mouse.move(bb.x + bb.width / 2 + 10 * i, bb.y + bb.height / 2 + 5 * i); await page.waitForTimeout(20); }
    await page.mouse.up({ button: 'right' });
    await nextFull(page, n, 'pan');
    const s1 = await state(page);
    const c1 = centroid(await pixels(page));
    t.ok(s1.camera.azimuth === s0.camera.azimuth && Math.abs(c1[0] - c0[0] - 60 * k) < 3 && Math.abs(c1[1] - c0[1] - 30 * k) < 3,
      'right-drag pans: the picture follows the pointer (60, 30 CSS px), the view direction stays', `centroid ${c0.slice(0, 2).map((x) => x.toFixed(1))} -> ${c1.slice(0, 2).map((x) => x.toFixed(1))}, want +${(60 * k).toFixed(1)}, +${(30 * k).toFixed(1)}`);
    n = (await counters(page)).full;
    await page.locator('#view').dblclick();
    await nextFull(page, n, 'reset');
    const s3 = await state(page);
    t.ok(JSON.stringify(s3.camera) === JSON.stringify(sp.camera), 'double-click resets to the preset\'s framing (not zoom 1 at the box centre)', `${JSON.stringify(s3.camera)} vs ${JSON.stringify(sp.camera)}`);
    // Patient letters: the patient volume from the front and from its left.
    await page.selectOption('#volume', 'patient');
    await page.waitForFunction(() => window.cohray.volume && window.cohray.volume.id === 'patient', null, { timeout: WAIT });
    await settled(page, 'patient');
    const letters = () => page.evaluate(() => ['left', 'right', 'top', 'bottom'].map((k) => document.getElementById('ori-' + k).textContent).join(''));
    n = (await counters(page)).full;
    await page.click('#views button[data-view="left"]');
    await nextFull(page, n, 'left');
    t.ok((await letters()) === 'APSI', 'left view: A left, P right, S top, I bottom', await letters());
    await page.screenshot({ path: join(OUT, 'desktop-patient-letters.png') });
    n = (await counters(page)).full;
    await page.click('#views button[data-view="anterior"]');
    await nextFull(page, n, 'anterior');
    t.ok((await letters()) === 'RLSI', 'anterior view: R left, L right, S top, I bottom (the patient faces us)', await letters());
    await page.selectOption('#volume', 'ct-head');
    await page.waitForFunction(() => window.cohray.volume && window.cohray.volume.id === 'ct-head', null, { timeout: WAIT });
    t.ok((await letters()) === '', 'no letters for a volume without patient axes', await letters());
  });

  // The frame fits the view in device pixels: the request's size is the canvas's CSS size
  // times devicePixelRatio (within a pixel of rounding), the long side at most 2048.
  const fitCheck = async (p, what) => {
    const n = (await counters(p)).full;
    await p.selectOption('#size', 'fit');
    await nextFull(p, n, what + ' fit');
    const s = await state(p);
    const r = await p.evaluate(() => {
      const c = document.getElementById('view').getBoundingClientRect();
      return { w: c.width, h: c.height, dpr: devicePixelRatio, box: document.getElementById('viewport').clientWidth };
    });
    t.ok(s.fit && Math.abs(s.width - r.w * r.dpr) <= 1.5 && Math.abs(s.height - r.h * r.dpr) <= 1.5 && Math.abs(r.w - r.box) <= 2,
      `${what}: "fit the view" renders at the view's size times devicePixelRatio ${r.dpr} (drawn 1:1)`, `${s.width}x${s.height} for ${r.w.toFixed(1)}x${r.h.toFixed(1)} CSS px`);
    return s;
  };
  await step('fit the view (devicePixelRatio 1)', async () => {
    await defaultPage('fit');
    await fitCheck(page, 'desktop');
    await page.screenshot({ path: join(OUT, 'desktop-fit.png') });
  });

  // ---- issue 11's bugs, each with the check that failed before its fix ----

  await step('bug 1: a preset\'s center is kept', async () => {
    await defaultPage('bug 1');
    const presets = (await fetch(BASE + '/api/presets').then((r) => r.json())).presets;
    const p = presets.find((x) => x.id === 'patient-offset');
    const n = (await counters(page)).full;
    await page.selectOption('#preset', 'patient-offset');
    await nextFull(page, n, 'patient-offset preset');
    const s = await state(page);
    const body = { ...p, width: s.width, height: s.height, format: 'png' };
    delete body.name;
    delete body.id;
    const api = decodePNG(Buffer.from(await (await fetch(BASE + '/api/render', { method: 'POST', body: JSON.stringify(body) })).arrayBuffer()));
    const a = centroid({ w: api.width, h: api.height, data: api.data }), v = centroid(await pixels(page));
    // Tolerance 1.5 px: the viewer keeps angles to 0.01 degree (its eye is recomputed from them).
    t.ok(a[2] > 1000 && Math.hypot(a[0] - v[0], a[1] - v[1]) < 1.5, 'bug 1: the off-centre preset is where the API renders it (centroids within 1.5 px)',
      `API ${a.map((x) => x.toFixed(1))} viewer ${v.map((x) => x.toFixed(1))}`);
    const d = diff({ w: api.width, h: api.height, data: api.data }, await pixels(page));
    t.ok(d.mean < 1, 'bug 1: and the pictures agree (mean difference < 1 of 255)', JSON.stringify(d));
  });

  await step('bug 2: the preset box shows the preset applied', async () => {
    await defaultPage('bug 2');
    const txt = () => page.$eval('#preset', (x) => x.options[x.selectedIndex].textContent);
    t.ok((await txt()) === 'CT head: bone', 'bug 2: after the default preset the box reads its name', await txt());
    const n = (await counters(page)).full;
    await page.selectOption('#preset', 'ct-head-skin');
    await nextFull(page, n, 'skin preset');
    t.ok((await txt()) === 'CT head: skin' && (await state(page)).preset === 'ct-head-skin', 'bug 2: a preset chosen in the box stays shown', await txt());
  });

  await step('bug 3: camera angles relative to the volume\'s up axis', async () => {
    await defaultPage('bug 3');
    const line = () => page.locator('#camera-line').innerText();
    t.ok(/azimuth 0\.00° · elevation 0\.00° · roll 0\.00°/.test(await line()), 'bug 3: the frontal view of the z-up head reads azimuth 0, elevation 0, roll 0', await line());
    const bb = await page.locator('#view').boundingBox();
    const n = (await counters(page)).full;
    await page.mouse.move(bb.x + bb.width / 2, bb.y + bb.height / 2);
    await page.mouse.down();
    for (let i = 1; i <= 8; i++) { await page.mouse.move(bb.x + bb.width / 2 + 12 * i, bb.y + bb.height / 2); await page.waitForTimeout(20); }
    await page.mouse.up();
    await nextFull(page, n, 'bug 3 drag');
    const m = /azimuth (-?[\d.]+)° · elevation (-?[\d.]+)° · roll (-?[\d.]+)°/.exec(await line());
    t.ok(m && Math.abs(Number(m[1])) > 10 && Math.abs(Number(m[2])) < 0.02 && Math.abs(Number(m[3])) < 0.02, 'bug 3: a sideways drag turns only the azimuth (elevation and roll stay 0)', await line());
  });

  await step('bug 4, 5, 8: material bands', async () => {
    await defaultPage('bugs 4 5 8');
    const range = await page.evaluate(() => window.cohray.volume.range);
    await page.locator('#histogram').scrollIntoViewIfNeeded();
    const hb = await page.locator('#histogram').boundingBox();
    const dom = await page.evaluate(() => window.cohray.histogramDomain);
    const x = (v) => hb.x + ((v - dom[0]) / (dom[1] - dom[0])) * hb.width;
    // Drag material 1's lower edge (-500) far left, past the canvas: it stops at the minimum.
    let n = (await counters(page)).full;
    await page.mouse.move(x(-500), hb.y + hb.height * 0.5);
    await page.mouse.down();
    for (let i = 1; i <= 6; i++) { await page.mouse.move(x(-500) - 40 * i, hb.y + hb.height * 0.5); await page.waitForTimeout(20); }
    await page.mouse.up();
    await nextFull(page, n, 'edge past the range');
    let s = await state(page);
    t.ok(s.materials[0].lo >= range[0] && s.materials[0].lo < -900, 'bug 4: an edge dragged past the data range stops at its end', `lo ${s.materials[0].lo}, range ${range}`);
    // Drag material 2's band (250 .. 3100, past the maximum already) to the right: it must not grow further out.
    const hi0 = s.materials[1].hi;
    n = (await counters(page)).full;
    await page.mouse.move(x(700), hb.y + hb.height * 0.5);
    await page.mouse.down();
    for (let i = 1; i <= 6; i++) { await page.mouse.move(x(700) + 30 * i, hb.y + hb.height * 0.5); await page.waitForTimeout(20); }
    await page.mouse.up();
    await page.waitForTimeout(400);
    await settled(page, 'band right');
    s = await state(page);
    t.ok(s.materials[1].hi <= Math.max(range[1], hi0) && s.materials[1].lo <= range[1], 'bug 4: a band dragged right does not leave the data range', `${s.materials[1].lo}..${s.materials[1].hi}, range ${range}`);
    // Drag-create a band over the soft tissue (0..100): listed in value order, not fog.
    n = (await counters(page)).full;
    await page.mouse.move(x(0), hb.y + hb.height * 0.5);
    await page.mouse.down();
    for (let i = 1; i <= 5; i++) { await page.mouse.move(x(20 * i), hb.y + hb.height * 0.5); await page.waitForTimeout(20); }
    await page.mouse.up();
    await nextFull(page, n, 'soft tissue band');
    s = await state(page);
    const los = s.materials.map((m) => m.lo);
    const nb = s.materials.find((m) => m.lo > -100 && m.lo < 50);
    t.ok(s.materials.length === 3 && los.every((v, i) => i === 0 || v >= los[i - 1]), 'bug 5: a new material is listed in value order', JSON.stringify(s.materials.map((m) => [m.lo, m.hi])));
    const rows = await page.$$eval('#materials .mat .mat-lo', (els) => els.map((e) => Number(e.value)));
    t.ok(JSON.stringify(rows) === JSON.stringify(los), 'bug 5: and so are the rows', JSON.stringify(rows));
    // Optical depth along half the box diagonal through the new band: below 2 (not fog).
    const vol = await page.evaluate(() => window.cohray.volume);
    const ext = vol.dims.map((d, i) => (d - 1) * vol.spacing[i]);
    const half = Math.hypot(...ext) / 2;
    const w = nb && (nb.kind === 'extinction' ? nb.value : -Math.log(1 - nb.value));
    t.ok(nb && w * half < 2, 'bug 8: a new soft-tissue band\'s default density is the volume\'s, not fog (optical depth over half the diagonal < 2)', `${JSON.stringify(nb)} depth ${(w * half).toFixed(2)}`);
    const c = content(await pixels(page));
    await page.screenshot({ path: join(OUT, 'desktop-soft-band.png') });
    t.ok(c.std > 20, 'bug 8: the picture keeps its contrast (luminance std > 20)', JSON.stringify(c));
  });

  await step('bug 7: no focus outline after a drag', async () => {
    await settled(page, 'bug 7');
    await page.locator('#view').scrollIntoViewIfNeeded();
    await page.locator('#view').focus();
    await page.keyboard.press('ArrowLeft'); // a keyboard user: the outline is theirs
    await settled(page, 'key');
    const bb = await page.locator('#view').boundingBox();
    const n = (await counters(page)).full;
    await page.mouse.move(bb.x + bb.width / 2, bb.y + bb.height / 2);
    await page.mouse.down();
    for (let i = 1; i <= 5; i++) { await page.mouse.move(bb.x + bb.width / 2 + 10 * i, bb.y + bb.height / 2); await page.waitForTimeout(20); }
    await page.mouse.up();
    await nextFull(page, n, 'bug 7 drag');
    const o = await page.$eval('#view', (c) => ({ style: getComputedStyle(c).outlineStyle, width: getComputedStyle(c).outlineWidth, focused: document.activeElement === c }));
    t.ok(o.focused && (o.style === 'none' || o.width === '0px'), 'bug 7: after a drag the image shows no focus outline', JSON.stringify(o));
    await page.keyboard.press('ArrowRight');
    await settled(page, 'key again');
    const k = await page.$eval('#view', (c) => getComputedStyle(c).outlineStyle);
    t.ok(k !== 'none', 'bug 7: a key press shows it again (keyboard users keep it)', k);
  });

  const bad = overlaps(L, await page.evaluate(() => window.cohray.abortedSeqs));
  t.ok(bad.length === 0, `at most one render request in flight (${L.renders.length} sent, ${L.renders.filter((e) => e.ok === false).length} aborted)`, bad.slice(0, 5).join('; '));
  t.ok(L.pageErrors.length === 0, 'no uncaught errors in the page', L.pageErrors.join(' | '));

  await step('phone', async () => {
    const phone = await browser.newContext({ viewport: { width: 390, height: 844 }, deviceScaleFactor: 2, isMobile: true, hasTouch: true });
    const p = await phone.newPage();
    const PL = await watch(p);
    await p.goto(sharedUrl || BASE + '/' + SCENE);
    await p.waitForFunction(() => window.cohray && window.cohray.counters.full >= 1, null, { timeout: WAIT });
    await settled(p, 'phone');
    const lay = await p.evaluate(() => {
      const W = document.documentElement.clientWidth;
      const wide = [...document.querySelectorAll('body *')]
        .filter((e) => e.getClientRects().length && e.getBoundingClientRect().right > W + 0.5)
        .map((e) => `${e.tagName.toLowerCase()}${e.id ? '#' + e.id : ''}${e.className ? '.' + String(e.className).split(' ')[0] : ''} ${Math.round(e.getBoundingClientRect().right)}`);
      const r = document.getElementById('view').getBoundingClientRect();
      return { W, scrollW: document.documentElement.scrollWidth, wide: wide.slice(0, 6), view: { x: r.x, y: r.y, w: r.width, h: r.height }, H: innerHeight };
    });
    t.ok(lay.scrollW <= lay.W && lay.wide.length === 0, 'phone: no horizontal overflow', JSON.stringify(lay));
    const v = lay.view;
    t.ok(v.x >= 0 && v.x + v.w <= lay.W + 0.5 && v.y >= 0 && v.y + v.h <= lay.H && v.w >= 300 && v.h >= 150, 'phone: the image is on screen, nearly full width', JSON.stringify(v));
    t.ok(Math.abs(v.w / v.h - 160 / 120) < 0.02, 'phone: the image keeps its aspect', `${v.w} x ${v.h}`);
    if (sharedPixels) t.ok(diff(sharedPixels, await pixels(p)).max === 0, 'phone: the shared link shows the same pixels', '');
    await p.screenshot({ path: join(OUT, 'phone.png') });
    // Editing the materials on a phone: the image stays in view (it sticks to the top).
    await p.locator('#panel-materials').scrollIntoViewIfNeeded();
    await p.locator('#materials .mat[data-index="1"]').scrollIntoViewIfNeeded();
    const st = await p.evaluate(() => {
      const r = document.getElementById('view').getBoundingClientRect();
      const m = document.querySelector('#materials .mat[data-index="1"]').getBoundingClientRect();
      return { scrollY, view: [r.top, r.bottom], row: [m.top, m.bottom], H: innerHeight };
    });
    t.ok(st.scrollY > 200 && st.view[0] >= 0 && st.view[1] <= st.row[0] + 1 && st.row[1] <= st.H,
      'phone: scrolled to the materials, the image is still on screen above them', JSON.stringify(st));
    await p.screenshot({ path: join(OUT, 'phone-materials.png') });
    // Bug 6: a script scroll to the histogram must not leave it under the sticky image, and a
    // touch there edits (a new range) instead of orbiting.
    await p.evaluate(() => scrollTo(0, 0));
    await p.evaluate(() => document.getElementById('histogram').scrollIntoView());
    await p.waitForTimeout(200);
    const hv = await p.evaluate(() => {
      const h = document.getElementById('histogram').getBoundingClientRect();
      const v = document.getElementById('viewport').getBoundingClientRect();
      return { hist: [h.top, h.bottom], view: [v.top, v.bottom], H: innerHeight };
    });
    t.ok(hv.hist[0] >= hv.view[1] - 0.5 && hv.hist[1] <= hv.H, 'bug 6: scrolled to by script, the histogram is below the sticky image, on screen', JSON.stringify(hv));
    {
      const cdp6 = await phone.newCDPSession(p);
      const hb = await p.locator('#histogram').boundingBox();
      const s0 = await state(p);
      const n = (await counters(p)).full;
      const y = hb.y + hb.height * 0.5;
      await cdp6.send('Input.dispatchTouchEvent', { type: 'touchStart', touchPoints: [{ x: hb.x + hb.width * 0.03, y, id: 1 }] });
      for (let i = 1; i <= 5; i++) {
        await cdp6.send('Input.dispatchTouchEvent', { type: 'touchMove', touchPoints: [{ x: hb.x + hb.width * (0.03 + 0.015 * i), y, id: 1 }] });
        await p.waitForTimeout(20);
      }
      await cdp6.send('Input.dispatchTouchEvent', { type: 'touchEnd', touchPoints: [] });
      await nextFull(p, n, 'bug 6 touch');
      const s1 = await state(p);
      t.ok(s1.materials.length === s0.materials.length + 1 && s1.camera.azimuth === s0.camera.azimuth, 'bug 6: a touch-drag on the histogram adds a range and does not orbit',
        `${s0.materials.length} -> ${s1.materials.length} materials, azimuth ${s0.camera.azimuth} -> ${s1.camera.azimuth}`);
      const n2 = (await counters(p)).full;
      const last = s1.materials.findIndex((m) => !s0.materials.some((o) => o.lo === m.lo && o.hi === m.hi));
      await p.locator(`#materials .mat[data-index="${last}"] .mat-del`).click();
      await nextFull(p, n2, 'bug 6 remove');
    }
    await p.evaluate(() => scrollTo(0, 0));

    // Touch, as the browser reports real fingers (CDP touch events become pointer events).
    const cdp = await phone.newCDPSession(p);
    const cx = v.x + v.w / 2, cy = v.y + v.h / 2;
    const touch = (type, pts) => cdp.send('Input.dispatchTouchEvent', { type, touchPoints: pts.map(([x, y], id) => ({ x, y, id })) });
    let s0 = await state(p);
    let n = (await counters(p)).full;
    await touch('touchStart', [[cx - 30, cy], [cx + 30, cy]]);
    for (let i = 1; i <= 5; i++) {
      await touch('touchMove', [[cx - 30 - 10 * i, cy], [cx + 30 + 10 * i, cy]]);
      await p.waitForTimeout(20);
    }
    await touch('touchEnd', []);
    await nextFull(p, n, 'pinch');
    let s1 = await state(p);
    t.ok(Math.abs(s1.camera.zoom / s0.camera.zoom - 160 / 60) < 0.05, 'phone: pinch zooms by the spread ratio', `${s0.camera.zoom} -> ${s1.camera.zoom}`);
    s0 = s1;
    n = (await counters(p)).full;
    await touch('touchStart', [[cx, cy]]);
    for (let i = 1; i <= 6; i++) {
      await touch('touchMove', [[cx - 12 * i, cy]]);
      await p.waitForTimeout(20);
    }
    await touch('touchEnd', []);
    await nextFull(p, n, 'finger drag');
    s1 = await state(p);
    t.ok(Math.abs(s1.camera.azimuth - s0.camera.azimuth) > 5 && s1.camera.zoom === s0.camera.zoom, 'phone: a finger drag orbits', `${s0.camera.azimuth} -> ${s1.camera.azimuth}`);
    n = (await counters(p)).full;
    for (let i = 0; i < 2; i++) {
      await touch('touchStart', [[cx + 5, cy + 5]]);
      await touch('touchEnd', []);
      await p.waitForTimeout(60);
    }
    await nextFull(p, n, 'double tap');
    const s2 = await state(p);
    t.ok(s2.camera.azimuth === 0 && s2.camera.elevation === 0 && s2.camera.zoom === 1, 'phone: a double tap resets the view', JSON.stringify(s2.camera));
    t.ok(PL.pageErrors.length === 0, 'phone: no page errors', PL.pageErrors.join(' | '));
    const pbad = overlaps(PL, await p.evaluate(() => window.cohray.abortedSeqs));
    t.ok(pbad.length === 0, 'phone: one render request at a time', pbad.join('; '));
    await p.screenshot({ path: join(OUT, 'phone-after-touch.png') });
    await fitCheck(p, 'phone');
    await p.screenshot({ path: join(OUT, 'phone-fit.png') });
    await phone.close();
  });
} finally {
  await browser.close();
}
console.log(`viewer.mjs: took ${((Date.now() - T0) / 1000).toFixed(1)} s`);
process.exitCode = t.summary() ? 1 : 0;
