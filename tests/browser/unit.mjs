// unit.mjs - the viewer's modules that need no page, under Node: web/state.js (the URL fragment
// round trip, the request body, shell quoting of the curl command, run through a real sh),
// web/camera.js (angles <-> frame, orbit, a preset's explicit eye/center/up as angles),
// web/materials.js's colour helpers, and web/renderer.js's scheduling rules with fetch and image
// decoding stubbed (which requests go, wait or are aborted; never two in flight).
import { execFileSync } from 'node:child_process';
import { checker } from './check.mjs';
import * as S from '../../web/state.js';
import * as C from '../../web/camera.js';

const t = checker('unit.mjs');
const close = (a, b, eps = 1e-9) => Math.abs(a - b) <= eps;
const deg = Math.PI / 180;

// ---- the fragment round trip ----
{
  const s = S.defaultState();
  Object.assign(s, {
    volume: 'phantom:ml:64', width: 320, height: 200, axis: '-z',
    background: [0.1, 0.2, 0.3, 0], algorithm: 'fixed', step: 0.125, split: 'bisect', bisect_tol: 0.002, reuse: true,
  });
  s.camera = { projection: 'perspective', azimuth: -123.45, elevation: 89.99, roll: 179.5, zoom: 2.375, fov: 42, center: [1.5, -2, 3e-3], dist: 412.5, frame: 'lps' };
  Object.assign(s, {
    tf: { color: [[-1000, 0, 0, 0], [641, 0.91, 0.82, 0.55]], opacity: [[-1000, 0], [641, 0.72], [3071, 0.71]], unit_distance: 2.5 },
    mode: 'isosurface', iso: 312.5, shading: { ambient: 0.1, diffuse: 0.9, specular: 0.25, specular_power: 12 },
    clip_planes: [{ point: [1, 2, 3], normal: [0, 0, -1] }, { point: [0, 0.5, 0], normal: [0.6, 0.8, 0] }],
    crop: [-10, 10, -20.5, 20, 0, 149.5], preset: 'lib:ct-bone',
  });
  s.materials = [S.material(-0.5, 0.25, [0.1, 0.2, 1], 'opacity', 0.3), S.material(0.25, 1e-3 + 1, [1, 0.5, 0], 'extinction', 12.5)];
  const h = S.toHash(s);
  const back = S.fromHash(h);
  t.ok(JSON.stringify(back.state) === JSON.stringify(s), 'fragment round trip gives the same state', `${h} -> ${JSON.stringify(back.state)}`);
  t.ok(back.ignored.length === 0, 'fragment round trip ignores nothing', back.ignored.join());
  t.ok(/materials=-0.5,0.25,0.1,0.2,1,0.3;0.25,1.001,1,0.5,0,w12.5/.test(h), 'materials use the GET /api/render syntax', h);
  const bad = S.fromHash('#width=12px&materials=1,2,3&reuse=yes&bogus=1&volume=phantom:tangent');
  t.ok(bad.state.width === 512 && bad.state.materials.length === 0 && bad.state.reuse === false && bad.state.volume === 'phantom:tangent',
    'unreadable fragment values are not taken', JSON.stringify(bad.state));
  t.ok(['width', 'materials', 'reuse', 'bogus'].every((k) => bad.ignored.includes(k)), 'and are listed as ignored', bad.ignored.join());
}

// ---- the request body ----
{
  const s = S.defaultState();
  s.volume = 'phantom:tangent';
  s.materials = [S.material(30, 100, [0.2, 0.4, 1], 'extinction', 0.02)];
  let b = S.renderBody(s);
  t.ok(b.format === 'png' && !('step' in b) && b.split === 'exact' && !('quality' in b) && !('fov' in b.camera),
    'coherent body: png, split, no step/quality/fov', JSON.stringify(b));
  t.ok(JSON.stringify(b.materials) === '[{"range":[30,100],"color":[0.2,0.4,1],"extinction":0.02}]', 'material as the request has it', JSON.stringify(b.materials));
  s.algorithm = 'fixed';
  s.step = 0;
  s.camera.projection = 'perspective';
  b = S.renderBody(s, { width: 64, height: 32, format: 'jpeg', quality: 70 });
  t.ok(b.step === 0 && !('split' in b) && b.width === 64 && b.height === 32 && b.quality === 70 && b.camera.fov === 30,
    'fixed preview body: step (even 0, the server judges it), size, jpeg quality, fov', JSON.stringify(b));
}

// ---- curl quoting, through a real shell ----
{
  const nasty = `it's "quoted" $HOME \`x\` \\ ;|&`;
  const out = execFileSync('sh', ['-c', 'printf %s ' + S.shellQuote(nasty)]).toString();
  t.ok(out === nasty, 'shellQuote survives sh', JSON.stringify(out));
  const s = S.defaultState();
  s.volume = "o'brien";
  s.materials = [S.material(0, 1, [1, 1, 1], 'opacity', 0.5)];
  const cmd = S.curlCommand('http://127.0.0.1:1', S.renderBody(s));
  // Replace curl by a printer of its arguments: the body argument must be the JSON exactly.
  const args = execFileSync('sh', ['-c', 'curl() { for a in "$@"; do printf "%s\\n" "$a"; done; }; ' + cmd]).toString().split('\n');
  const i = args.indexOf('--data-binary');
  t.ok(i >= 0 && args[i + 1] === JSON.stringify(S.renderBody(s)), 'curl command passes the exact JSON body', args.join(' | '));
  t.ok(args.includes('http://127.0.0.1:1/api/render') && args[args.indexOf('-o') + 1] === 'out.png', 'curl command: URL and -o out.png', args.join(' | '));
}

// ---- camera ----
{
  let worst = 0, bad = '';
  for (const A of [-170, -90, -30, 0, 45, 120, 180])
    for (const E of [-89, -45, 0, 20, 60, 89])
      for (const Q of [-150, -10, 0, 33, 179]) {
        const f = C.frame(A, E, Q);
        const a = C.anglesFromFrame(f.e, f.u, 0);
        const err = Math.max(Math.abs(C.wrapAngle(a.azimuth - A)), Math.abs(a.elevation - E), Math.abs(C.wrapAngle(a.roll - Q)));
        if (err > worst) { worst = err; bad = `${A},${E},${Q} -> ${JSON.stringify(a)}`; }
      }
  t.ok(worst <= 0.005, 'angles -> frame -> angles (to the 0.01 degree kept)', bad);

  // At the pole the azimuth is free: the previous one is kept and the frame still matches.
  const f = C.frame(70, 90, 15);
  const a = C.anglesFromFrame(f.e, f.u, 70);
  const g = C.frame(a.azimuth, a.elevation, a.roll);
  t.ok(a.azimuth === 70 && C.vec.dot(f.u, g.u) > 0.99999, 'pole: azimuth kept, same up', JSON.stringify(a));

  // README: A = E = 0 looks down -z with +x right and +y up.
  const h = C.frame(0, 0, 0);
  t.ok(close(h.e[2], 1) && close(h.r[0], 1) && close(h.u[1], 1), 'A = E = 0: eye on +z, +x right, +y up', JSON.stringify(h));

  const cam = { projection: 'orthographic', azimuth: 30, elevation: 20, roll: 0, zoom: 1, fov: 30 };
  const o = C.orbit(cam, 'y', 10, 0);
  t.ok(o.azimuth === 40 && o.elevation === 20 && o.roll === 0, 'orbit about +y: only the azimuth turns', JSON.stringify(o));
  const p = C.orbit(cam, 'y', 0, 15);
  t.ok(p.azimuth === 30 && p.elevation === 35 && p.roll === 0, 'tilt: only the elevation changes', JSON.stringify(p));
  // About +z: the eye turns about z, so its z component stays.
  const z0 = C.frame(cam.azimuth, cam.elevation, cam.roll).e[2];
  const oz = C.orbit(cam, 'z', 25, 0);
  const z1 = C.frame(oz.azimuth, oz.elevation, oz.roll).e[2];
  t.ok(Math.abs(z0 - z1) < 1e-3 && oz.azimuth !== cam.azimuth, 'orbit about +z keeps the eye height along z', `${z0} ${z1}`);
  const r = C.rollBy(cam, 30);
  t.ok(r.roll === -30 && r.azimuth === 30, 'roll changes only the roll', JSON.stringify(r));
  t.ok(C.zoomBy(cam, 1e9).zoom === C.ZOOM_MAX && C.zoomBy(cam, 1.5).zoom === 1.5, 'zoom: multiplied, clamped', '');

  // The CT preset's camera (config/presets): the same view direction and up, and the framing of
  // the centre plane kept for perspective.
  const pc = { projection: 'perspective', eye: [122, 650, 80], center: [122, 122, 80], up: [0, 0, 1], fov: 30 };
  const ext = [255 * 0.957, 255 * 0.957, 107 * 1.5];
  const pa = C.fromPresetCamera(pc, ext);
  const pf = C.frame(pa.azimuth, pa.elevation, pa.roll);
  t.ok(C.vec.dot(pf.e, [0, 1, 0]) > 0.99999 && C.vec.dot(pf.u, [0, 0, 1]) > 0.99999, 'preset eye/center/up -> the same direction and up', JSON.stringify(pa));
  // Its centre and eye distance are kept: the explicit camera sent is the preset's own.
  t.ok(JSON.stringify(pa.center) === '[122,122,80]' && pa.dist === 528 && pa.zoom === 1 && pa.frame === 'world', 'preset centre and eye distance kept', JSON.stringify(pa));
  const x = C.explicitCamera(pa);
  t.ok(x && x.eye.every((v, i) => close(v, pc.eye[i], 1e-6)) && x.up.every((v, i) => close(v, pc.up[i], 1e-6)), 'and sent back as the preset\'s eye, center and up', JSON.stringify(x));
  // Pan and zoom toward the cursor, on a world box of centre c and half diagonal R.
  const world = { c: [10, 20, 30], R: 50, patient: false };
  const o0 = { projection: 'orthographic', azimuth: 0, elevation: 0, roll: 0, zoom: 2, fov: 30, center: null, dist: null, frame: 'world' };
  const pn = C.pan(o0, 40, -20, 200, world); // view height 2R/zoom = 50 on 200 px: 0.25 per px
  t.ok(close(pn.center[0], 10 - 10, 1e-9) && close(pn.center[1], 20 - 5, 1e-9) && close(pn.center[2], 30, 1e-9) && pn.dist === 100,
    'pan: a drag right and up moves the centre left and down by the drag in world units', JSON.stringify(pn));
  const za = C.zoomAt(o0, 2, 40, 0, 200, world); // the point 10 right of the centre stays 40 px right
  t.ok(za.zoom === 4 && close(za.center[0], 15, 1e-9) && close(za.center[1], 20, 1e-9), 'zoom toward the cursor keeps the point under it', JSON.stringify(za));
  t.ok(C.zoomAt(o0, 2, 0, 0, 200, world).center === null, 'zoom at the centre stays the angle camera', '');
  const pp = { ...o0, projection: 'perspective', zoom: 1 };
  const pe = C.explicitCamera(C.pan(pp, 0, 0.0, 200, world));
  t.ok(close(C.vec.len(C.vec.sub(pe.eye, world.c)), 50 / Math.sin(15 * deg), 1e-4), 'perspective: the explicit eye sits where the angle camera\'s does (R / sin(fov/2))', JSON.stringify(pe));
  // Angles about the up axis: the frontal view of a z-up head (eye on +y, up +z) is 0, 0, 0.
  const fz = C.fromPresetCamera({ eye: [0, 100, 0], center: [0, 0, 0], up: [0, 0, 1] }, null, false);
  const az = C.anglesAbout(fz, 'z');
  t.ok(close(az.azimuth, 0, 0.006) && close(az.elevation, 0, 0.006) && close(az.roll, 0, 0.006), 'frontal view of a z-up volume reads 0, 0, 0 about +z', JSON.stringify(az));
  const oz2 = C.anglesAbout(C.orbit(fz, 'z', 30, 0), 'z');
  t.ok(close(Math.abs(oz2.azimuth), 30, 0.02) && close(oz2.elevation, 0, 0.02) && close(oz2.roll, 0, 0.02), 'an orbit about +z turns only that azimuth', JSON.stringify(oz2));
  // Edge letters: facing the patient (anterior view) the patient's left is on the right, superior up.
  const ant = C.edgeLabels({ azimuth: 0, elevation: 0, roll: 0 });
  const lft = C.edgeLabels({ azimuth: 90, elevation: 0, roll: 0 });
  t.ok(ant.right === 'L' && ant.left === 'R' && ant.top === 'S' && ant.bottom === 'I' && lft.right === 'P' && lft.left === 'A', 'edge letters of the anterior and left views', JSON.stringify([ant, lft]));
  t.ok(C.nearestAxis([0.1, -0.2, 3]) === 'z' && C.nearestAxis([0, -1, 0.2]) === '-y', 'nearest axis of an up vector');
  // Named views: their angles plus those given.
  const vl = C.fromPresetCamera({ view: 'left', elevation: 10 }, null, true);
  t.ok(vl.azimuth === 90 && vl.elevation === 10 && vl.roll === 0, 'a named view is its angles plus the given ones', JSON.stringify(vl));
  const vs = C.fromPresetCamera({ view: 'superior' }, null, true);
  t.ok(vs.azimuth === 180 && vs.elevation === 90, 'superior: from above', JSON.stringify(vs));
  // A patient preset's explicit eye (LPS): from the patient's left (+x), up omitted = superior:
  // the patient frame's azimuth 90, level.
  const pl = C.fromPresetCamera({ eye: [300, 10, 5], center: [0, 10, 5] }, [200, 200, 200], true);
  t.ok(close(pl.azimuth, 90, 1e-9) && close(pl.elevation, 0, 1e-9) && close(pl.roll, 0, 1e-9), 'patient eye/center without up: the left view', JSON.stringify(pl));
  // From the front (anterior is -y in LPS): azimuth 0.
  const pf2 = C.fromPresetCamera({ eye: [0, -300, 0], center: [0, 0, 0], up: [0, 0, 1] }, null, true);
  t.ok(close(pf2.azimuth, 0, 1e-9) && close(pf2.elevation, 0, 1e-9), 'patient eye in front: azimuth 0', JSON.stringify(pf2));
  t.ok(JSON.stringify(C.worldExtent({ orientation: { world_box: [[-1, -2, -3], [4, 5, 6]] } })) === '[5,7,9]', 'world extent from the world box');
  const home = C.homeCamera('z', cam);
  const hf = C.frame(home.azimuth, home.elevation, home.roll);
  t.ok(C.vec.dot(hf.u, [0, 0, 1]) > 0.99999 && close(C.vec.dot(hf.e, [0, 0, 1]), 0, 1e-6), 'home view for +z: level, z up', JSON.stringify(home));
}

// ---- slice views: which index axis each plane is, and how its image is turned ----
{
  const SL = await import('../../web/slices.js');
  const lps = SL.viewLayout('LPS'), ras = SL.viewLayout('RAS'), asl = SL.viewLayout('ASL');
  t.ok(JSON.stringify(lps) === JSON.stringify({ axial: { axis: 2, map: [1, 1, false] }, coronal: { axis: 1, map: [1, -1, false] }, sagittal: { axis: 0, map: [1, -1, false] } }),
    'LPS (DICOM axial): axial as stored (L right, P down), coronal and sagittal with S up', JSON.stringify(lps));
  t.ok(ras.axial.axis === 2 && JSON.stringify(ras.axial.map) === '[-1,-1,false]' && JSON.stringify(ras.sagittal.map) === '[-1,-1,false]',
    'RAS (NIfTI): axial flipped both ways (its i runs to R, j to A)', JSON.stringify(ras));
  // i -> A, j -> S, k -> L: the axial plane is j's; its image (u = i along A, v = k along L) is
  // transposed so that L runs right and A up.
  t.ok(asl.axial.axis === 1 && JSON.stringify(asl.axial.map) === '[-1,1,true]', 'a permuted code: the axial plane found and its image transposed', JSON.stringify(asl.axial));
  // imageToView: the image's corners land on the canvas's, as the map says.
  const m = asl.axial.map, w = 5, h = 3;
  t.ok(JSON.stringify(SL.imageToView(m, w, h, 0, 0)) === '[0,4]' && JSON.stringify(SL.imageToView(m, w, h, 4, 2)) === '[2,0]',
    'imageToView: u (A) up the canvas, v (L) to the right', '');
}

// ---- colours: every 8-bit level survives picker -> request -> picker ----
{
  // materials.js touches the DOM only in its class; its helpers are plain.
  const { colorHex, hexColor } = await import('../../web/materials.js');
  let bad = -1;
  for (let k = 0; k < 256; k++) {
    const h = '#' + k.toString(16).padStart(2, '0').repeat(3);
    const c = hexColor(h);
    if (colorHex(c) !== h || Math.round(c[0] * 255) !== k) { bad = k; break; }
  }
  t.ok(bad < 0, 'colour picker levels round trip exactly', String(bad));
}

// ---- the renderer's scheduling, with fetch and image decoding stubbed ----
{
  const open = []; // requests in flight: {body, signal, resolve, reject}
  let maxOpen = 0, sent = 0;
  globalThis.createImageBitmap = async () => ({ close() {} });
  globalThis.fetch = (url, opts) => new Promise((resolve, reject) => {
    const r = { body: JSON.parse(opts.body), signal: opts.signal, resolve, reject };
    sent++;
    open.push(r);
    maxOpen = Math.max(maxOpen, open.length);
    opts.signal.addEventListener('abort', () => {
      open.splice(open.indexOf(r), 1);
      reject(new DOMException('aborted', 'AbortError'));
    });
  });
  const answer = (r) => {
    open.splice(open.indexOf(r), 1);
    r.resolve({ ok: true, status: 200, headers: { get: (k) => (k === 'X-Cohray-Stats' ? '{"time_ms":{"total":5}}' : 'image/png') }, arrayBuffer: async () => new ArrayBuffer(4) });
  };
  const tick = () => new Promise((r) => setTimeout(r, 0));
  const { Renderer } = await import('../../web/renderer.js');
  const frames = [];
  const R = new Renderer({ onFrame: (f) => frames.push(f), onError: (e) => frames.push({ error: e }) });
  const st = (az) => {
    const s = S.defaultState();
    s.volume = 'phantom:tangent';
    s.materials = [S.material(30, 100, [1, 1, 1], 'extinction', 0.1)];
    s.camera.azimuth = az;
    return s;
  };
  R.want(st(1), 'preview');
  R.want(st(2), 'preview');
  R.want(st(3), 'preview');
  t.ok(sent === 1 && open[0].body.format === 'jpeg' && open[0].body.camera.azimuth === 1, 'previews: the first goes, later ones wait', `sent ${sent}`);
  answer(open[0]);
  await tick(); await tick(); await tick();
  t.ok(frames.length === 1 && sent === 2 && open.length === 1 && open[0].body.camera.azimuth === 3, 'when it lands only the newest waiting one goes', `sent ${sent}, frames ${frames.length}, open ${open.map((r) => r.body.camera.azimuth)}`);
  const stale = open[0];
  R.want(st(4), 'full');
  t.ok(stale.signal.aborted && sent === 3 && open.length === 1 && open[0].body.format === 'png' && open[0].body.camera.azimuth === 4, 'a full frame aborts the preview in flight and goes at once', `sent ${sent}`);
  answer(open[0]);
  await tick(); await tick(); await tick();
  t.ok(frames.length === 2 && frames[1].kind === 'full' && frames[1].body.camera.azimuth === 4, 'the full frame is shown', JSON.stringify(frames.map((f) => f.kind)));
  R.want(st(4), 'full');
  t.ok(sent === 3, 'wanting what is shown sends nothing', `sent ${sent}`);
  R.want(st(5), 'full');
  R.want(st(4), 'full');
  t.ok(sent === 4 && open.length === 0, 'going back to what is shown aborts the stale request', `sent ${sent}, open ${open.length}`);
  R.want(st(6), 'full');
  const slow = open[0];
  R.want(st(7), 'preview');
  t.ok(slow.signal.aborted && open.length === 1 && open[0].body.format === 'jpeg', 'a drag does not wait behind a slow full frame', '');
  t.ok(maxOpen === 1, 'never more than one request in flight', `max ${maxOpen}`);
}

process.exitCode = t.summary() ? 1 : 0;
