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
  return { ...cam, ...anglesFromFrame(e, k, 0), zoom: 1 };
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
// the same view direction and up, and for perspective the zoom that frames the plane through
// the centre the same way (the angle camera sits at R / sin(fov/2) from the box centre, the
// preset's eye elsewhere). `extent` is the box extent (worldExtent); without it (volume not
// loaded yet) a perspective zoom of 1 is used. `patient`: the volume has patient axes, so eye,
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
    if (cam.projection === 'perspective' && extent) {
        const R = len(extent) / 2;
        const half = (cam.fov / 2) * DEG;
        const t = (len(d) * Math.tan(half / cam.zoom)) / (R / Math.sin(half));
        cam.zoom = (cam.fov / 2) * DEG / Math.atan(t);
    }
    cam.zoom = roundZoom(cam.zoom);
    return cam;
}
