// camera.js - the viewer's camera math: README "Conventions" (azimuth A, elevation E, roll Q)
// as a view frame and back, orbit / roll / zoom moves, and a preset's explicit eye/center/up
// turned into angles.
//
// The server's angle camera always looks at the box centre, which is all the viewer needs; the
// state keeps only angles so the URL stays short and every move is three numbers. A move is
// done on the frame (eye direction e, up u) and converted back, which keeps it well defined
// everywhere, the poles included. Pure functions, no DOM: Node's tests import this file too.

const DEG = Math.PI / 180;

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const scale = (a, k) => [a[0] * k, a[1] * k, a[2] * k];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const len = (a) => Math.sqrt(dot(a, a));
const unit = (a) => scale(a, 1 / len(a));
const clamp = (x, lo, hi) => (x < lo ? lo : x > hi ? hi : x);

export const vec = { dot, cross, scale, add, sub, len, unit };

// Angles as the state keeps them: 0.01 degree is far below what a pixel shows, and short
// numbers keep the URL readable and make reload give the very same request.
export const roundAngle = (x) => Math.round(x * 100) / 100 + 0; // + 0 turns -0 into 0
// Into (-180, 180].
export function wrapAngle(x) {
  let y = x % 360;
  if (y > 180) y -= 360;
  if (y <= -180) y += 360;
  return y;
}

// The view frame of camera.c for angles in degrees: e points from the box centre to the eye,
// u is the image's up, r its right.
export function frame(azimuth, elevation, roll) {
  const A = azimuth * DEG, E = elevation * DEG, Q = roll * DEG;
  const e = [Math.cos(E) * Math.sin(A), Math.sin(E), Math.cos(E) * Math.cos(A)];
  const u0 = [-Math.sin(E) * Math.sin(A), Math.cos(E), -Math.sin(E) * Math.cos(A)];
  const r0 = cross(scale(e, -1), u0);
  const u = add(scale(u0, Math.cos(Q)), scale(r0, Math.sin(Q)));
  const r = sub(scale(r0, Math.cos(Q)), scale(u0, Math.sin(Q)));
  return { e, u, r };
}

// The angles of a frame (e and u unit and orthogonal). Looking straight along y the azimuth is
// free: prevAzimuth is kept, so the view does not jump, and the roll takes up the rest.
export function anglesFromFrame(e, u, prevAzimuth = 0) {
  const E = Math.asin(clamp(e[1], -1, 1));
  const horiz = Math.hypot(e[0], e[2]);
  const A = horiz > 1e-9 ? Math.atan2(e[0], e[2]) : prevAzimuth * DEG;
  const f = frame(A / DEG, E / DEG, 0); // u and r of roll 0
  const Q = Math.atan2(dot(u, f.r), dot(u, f.u));
  return {
    azimuth: roundAngle(wrapAngle(A / DEG)),
    elevation: roundAngle(E / DEG),
    roll: roundAngle(wrapAngle(Q / DEG)),
  };
}

// Rodrigues: v turned by angle (radians) about the unit axis k.
function rotate(v, k, angle) {
  const c = Math.cos(angle), s = Math.sin(angle);
  return add(add(scale(v, c), scale(cross(k, v), s)), scale(k, dot(k, v) * (1 - c)));
}

export const AXES = {
  y: [0, 1, 0], z: [0, 0, 1], x: [1, 0, 0],
  '-y': [0, -1, 0], '-z': [0, 0, -1], '-x': [-1, 0, 0],
};

export function axisVector(axis) {
  return AXES[axis] || AXES.y;
}

// The axis of AXES closest to v (for a preset's up vector).
export function nearestAxis(v) {
  let best = 'y', bd = -Infinity;
  const n = unit(v);
  for (const [k, a] of Object.entries(AXES)) {
    const d = dot(n, a);
    if (d > bd) { bd = d; best = k; }
  }
  return best;
}

// Turntable orbit: `yaw` degrees about the up axis (flipped when the view is upside down, so
// dragging right always turns the object right), then `pitch` degrees about the image's right
// vector (positive: the eye moves up). Returns new angles; the rest of cam is kept.
export function orbit(cam, axis, yaw, pitch) {
  let { e, u } = frame(cam.azimuth, cam.elevation, cam.roll);
  let k = axisVector(axis);
  if (dot(u, k) < 0) k = scale(k, -1);
  e = rotate(e, k, yaw * DEG);
  u = rotate(u, k, yaw * DEG);
  const b = pitch * DEG;
  const e2 = add(scale(e, Math.cos(b)), scale(u, Math.sin(b)));
  const u2 = sub(scale(u, Math.cos(b)), scale(e, Math.sin(b)));
  return { ...cam, ...anglesFromFrame(unit(e2), unit(u2), cam.azimuth) };
}

// Roll about the view direction; positive turns the picture clockwise on screen.
export function rollBy(cam, degrees) {
  return { ...cam, roll: roundAngle(wrapAngle(cam.roll - degrees)) };
}

export const ZOOM_MIN = 0.05, ZOOM_MAX = 50;
// Four significant digits: see roundAngle.
export const roundZoom = (z) => Number(clamp(z, ZOOM_MIN, ZOOM_MAX).toPrecision(4));

export function zoomBy(cam, factor) {
  return { ...cam, zoom: roundZoom(cam.zoom * factor) };
}

// The home view for an up axis: level, the up axis up, looking at the side that presets for
// such volumes look at (+z for a y-up volume, as azimuth = elevation = 0 does; +y for z-up).
export function homeCamera(axis, cam) {
  const k = axisVector(axis);
  const e = Math.abs(k[1]) > 0.5 ? [0, 0, 1] : [0, 1, 0];
  return { ...cam, ...anglesFromFrame(e, k, 0), zoom: 1, center: null, dist: null, frame: 'world' };
}

// The box extent [(nx-1)sx, (ny-1)sy, (nz-1)sz] of a volume entry (README "World space").
export function boxExtent(dims, spacing) {
  return [0, 1, 2].map((i) => Math.max(dims[i] - 1, 0) * spacing[i]);
}

// The extent of the box the camera frames: a placed volume's world box (/api/volumes
// orientation.world_box), else its index box.
export function worldExtent(entry) {
    const b = entry && entry.orientation && entry.orientation.world_box;
    if (Array.isArray(b) && b.length === 2) return [ 0, 1, 2 ].map((i) => b[1][i] - b[0][i]);
    return entry && entry.dims ? boxExtent(entry.dims, entry.spacing) : null;
}

// Named views of a volume with patient axes (core/camera.h): azimuth and elevation in the
// patient frame, where y is superior and A = E = 0 faces the patient.
export const VIEWS = {
    anterior : [ 0, 0 ],
    posterior : [ 180, 0 ],
    left : [ 90, 0 ],
    right : [ -90, 0 ],
    superior : [ 180, 90 ],
    inferior : [ 0, -90 ],
};

// A world (LPS) direction in the patient frame of the angles: x left, y superior, z anterior.
export function patientFrameOf(w) { return [ w[0], w[2], -w[1] ]; }

// A preset's camera as angles. A named view: its angles plus any given. Explicit eye/center/up:
// the same view direction and up, with
// its centre and eye distance kept (center, dist, frame: see explicitCamera below), so the
// picture is the preset's. `extent` is the box extent (worldExtent; unused now, kept for
// callers). `patient`: the volume has patient axes, so eye,
// center and up are patient (LPS) points and directions, up defaults to superior, and the
// angles are the patient frame's.
export function fromPresetCamera(pc, extent, patient = false) {
    const cam = {
        projection : pc.projection === 'perspective' ? 'perspective' : 'orthographic',
        azimuth : 0,
        elevation : 0,
        roll : 0,
        zoom : typeof pc.zoom === 'number' && pc.zoom > 0 ? pc.zoom : 1,
        fov : typeof pc.fov === 'number' && pc.fov > 0 && pc.fov < 180 ? pc.fov : 30,
        center : null,
        dist : null,
        frame : 'world',
    };
    if (!(pc.eye && pc.center)) {
        const v = VIEWS[pc.view] || [ 0, 0 ];
        cam.azimuth = v[0], cam.elevation = v[1];
        for (const k of ['azimuth', 'elevation', 'roll'])
            if (typeof pc[k] === 'number') cam[k] += pc[k];
        for (const k of ['azimuth', 'elevation', 'roll']) cam[k] = roundAngle(cam[k]);
        cam.zoom = roundZoom(cam.zoom);
        return cam;
    }
    const up = Array.isArray(pc.up) ? pc.up : patient ? [ 0, 0, 1 ] : [ 0, 1, 0 ];
    const d = patient ? patientFrameOf(sub(pc.eye, pc.center)) : sub(pc.eye, pc.center);
    const e = unit(d);
    const r = unit(cross(scale(e, -1), patient ? patientFrameOf(up) : up));
    const u = cross(r, scale(e, -1));
    Object.assign(cam, anglesFromFrame(e, u, 0));
    // The preset's own centre and eye distance (an orbit then turns about its centre).
    cam.center = pc.center.map(Number);
    cam.dist = Number(len(d).toPrecision(9));
    cam.frame = patient ? 'lps' : 'world';
    cam.zoom = roundZoom(cam.zoom);
    return cam;
}

// ---- a camera with its own centre (a preset's center, panning) --------------------------------
//
// The angle camera looks at the box centre. A camera with `center` (a world point) and `dist`
// (the eye's distance from it) is sent as an explicit eye / center / up (README "Conventions"):
// the eye at center + e·dist, e and up from the angles. `frame` says whose the angles are: 'lps'
// for a volume with patient axes (the patient frame x left, y superior, z anterior), 'world'
// otherwise. With center at the box centre and dist as the angle camera's (R / sin(F/2) in
// perspective; any eye outside the box orthographic) it is the same picture.

const r9 = (x) => Number(x.toPrecision(9)) + 0;

// The world direction of a vector of the angles' frame.
export function worldOfFrame(v, lps) {
  return lps ? [v[0], -v[2], v[1]] : [...v];
}

// {eye, center, up} of a camera with a centre, or null for the angle camera.
export function explicitCamera(cam) {
  if (!Array.isArray(cam.center) || !(cam.dist > 0)) return null;
  const { e, u } = frame(cam.azimuth, cam.elevation, cam.roll);
  const lps = cam.frame === 'lps';
  const ew = worldOfFrame(e, lps), uw = worldOfFrame(u, lps);
  return { eye: cam.center.map((c, i) => r9(c + ew[i] * cam.dist)), center: [...cam.center], up: uw.map(r9) };
}

// Half the view's height at the centre plane, world units. world: {c, R, patient} of the volume.
export function viewHalfHeight(cam, world) {
  if (cam.projection !== 'perspective') return world.R / cam.zoom;
  const F = cam.fov * DEG;
  const dist = Array.isArray(cam.center) && cam.dist > 0 ? cam.dist : world.R / Math.sin(F / 2);
  return dist * Math.tan(F / (2 * cam.zoom));
}

// The camera with its centre moved by the world vector d (made explicit if it was not).
function shifted(cam, world, d) {
  const persp = cam.projection === 'perspective';
  const c0 = Array.isArray(cam.center) ? cam.center : world.c;
  const dist = Array.isArray(cam.center) && cam.dist > 0 ? cam.dist : persp ? world.R / Math.sin((cam.fov * DEG) / 2) : 2 * world.R;
  return {
    ...cam,
    center: c0.map((x, i) => Number((x + d[i]).toPrecision(7)) + 0),
    dist: Number(dist.toPrecision(7)),
    frame: Array.isArray(cam.center) ? cam.frame : world.patient ? 'lps' : 'world',
  };
}

// The screen's right and up in the world, per CSS pixel of a view cssH pixels high.
function screenAxes(cam, world, cssH) {
  const { u, r } = frame(cam.azimuth, cam.elevation, cam.roll);
  const lps = Array.isArray(cam.center) ? cam.frame === 'lps' : world.patient;
  const s = (2 * viewHalfHeight(cam, world)) / cssH;
  return { rw: worldOfFrame(r, lps), uw: worldOfFrame(u, lps), s };
}

// Pan: the picture follows a drag of (dx, dy) CSS pixels (y down) on a view cssH pixels high.
export function pan(cam, dx, dy, cssH, world) {
  const { rw, uw, s } = screenAxes(cam, world, cssH);
  return shifted(cam, world, add(scale(rw, -dx * s), scale(uw, dy * s)));
}

// Zoom by factor k keeping the world point under the cursor (dx, dy CSS pixels from the view's
// centre, y down) where it is on the screen. Near the centre (under a pixel) it is plain zoomBy.
export function zoomAt(cam, k, dx, dy, cssH, world) {
  const z = zoomBy(cam, k);
  if (!world || Math.hypot(dx, dy) < 1) return z;
  const a0 = screenAxes(cam, world, cssH), s1 = (2 * viewHalfHeight(z, world)) / cssH;
  const q = add(scale(a0.rw, dx), scale(a0.uw, -dy));
  return shifted(z, world, scale(q, a0.s - s1));
}

// The camera's angles as seen about the orbit axis: the axis taken as +y and the home view's
// eye direction (homeCamera) as +z, so a frontal view of a z-up head reads 0, 0, 0 and a turn
// about the axis changes only the azimuth. For axis y these are the angles themselves.
export function anglesAbout(cam, axis) {
  if (axis === 'y' || !AXES[axis]) return { azimuth: cam.azimuth, elevation: cam.elevation, roll: cam.roll };
  const k = axisVector(axis);
  const front = Math.abs(k[1]) > 0.5 ? [0, 0, 1] : [0, 1, 0];
  const right = cross(k, front);
  const { e, u } = frame(cam.azimuth, cam.elevation, cam.roll);
  const to = (w) => [dot(w, right), dot(w, k), dot(w, front)];
  return anglesFromFrame(to(e), to(u), 0);
}

// Patient letters (LPS: +x L, +y P, +z S) of the screen's right and up directions, for the
// labels at the image's edges: {right, left, top, bottom}, each "" when the direction is oblique
// (no patient axis within 30 degrees of it).
export function edgeLabels(cam) {
  const { u, r } = frame(cam.azimuth, cam.elevation, cam.roll);
  const letter = (w) => {
    const a = [0, 1, 2].reduce((b, i) => (Math.abs(w[i]) > Math.abs(w[b]) ? i : b), 0);
    if (Math.abs(w[a]) < Math.cos(30 * DEG)) return ['', ''];
    const pos = ['L', 'P', 'S'][a], neg = ['R', 'A', 'I'][a];
    return w[a] > 0 ? [pos, neg] : [neg, pos];
  };
  const [right, left] = letter(worldOfFrame(r, true));
  const [top, bottom] = letter(worldOfFrame(u, true));
  return { right, left, top, bottom };
}
