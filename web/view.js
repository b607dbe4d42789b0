// view.js - the image and the hands on it: pointer, wheel, touch and keyboard turned into
// camera moves (camera.js), and frames drawn onto the canvas.
//
// Drag orbits (turntable about the up axis, then tilt), shift-drag rolls (the angle swept
// around the image's centre, like turning a dial), right- or middle-drag (or a two-finger drag
// on touch) pans, the wheel or a two-finger pinch zooms toward the cursor (the fingers), a
// two-finger twist rolls, double-click or double-tap resets, and with the image (or nothing)
// focused the arrow keys orbit (shift: roll), + and - zoom, 0 resets. The focus outline shows
// only after a key press: a pointer press hides it (data-pointer, style.css). Every move is reported as interactive (a preview will
// do) and the end of a gesture as final (render exactly). Pointer events cover mouse, pen and
// touch alike; touch-action: none (style.css) keeps the browser from scrolling instead.
//
// The canvas holds the frame at the state's size: an exact frame is drawn 1:1, a preview
// scaled up, so the canvas's pixels are the server's. On screen it is scaled to fit its pane,
// aspect kept (fit(): CSS alone cannot both fill the width and cap the height of a canvas
// without stretching it).

import { orbit, pan, rollBy, zoomAt, zoomBy } from './camera.js';

const KEY_DEG = 5;
const WHEEL_SETTLE_MS = 250;
const DOUBLE_TAP_MS = 300;

export class View {
  // canvas; getCamera() -> {camera, axis, world} (world: {c, R, patient} of the volume, or null
  // before it is known: no pan then); onCamera(camera, interactive); onReset().
  constructor(canvas, { getCamera, onCamera, onReset }) {
    this.canvas = canvas;
    this.getCamera = getCamera;
    this.onCamera = onCamera;
    this.onReset = onReset;
    this.pointers = new Map();
    this.gesture = null;
    this.wheelTimer = 0;
    this.keyHeld = false;
    this.lastTap = null; // the last tap's time and place, for a double tap
    this.downAt = 0;

    canvas.addEventListener('pointerdown', (e) => this.down(e));
    canvas.addEventListener('pointermove', (e) => this.move(e));
    canvas.addEventListener('pointerup', (e) => this.up(e));
    canvas.addEventListener('pointercancel', (e) => this.up(e));
    canvas.addEventListener('lostpointercapture', (e) => this.up(e));
    canvas.addEventListener('wheel', (e) => this.wheel(e), { passive: false });
    canvas.addEventListener('dblclick', (e) => { e.preventDefault(); this.onReset(); });
    canvas.addEventListener('keydown', (e) => this.key(e));
    canvas.addEventListener('keyup', (e) => this.keyUp(e));
    // Keys also work when nothing in particular has the focus (not while typing in a field).
    document.addEventListener('keydown', (e) => { if (document.activeElement === document.body) this.key(e); });
    document.addEventListener('keyup', (e) => { if (document.activeElement === document.body) this.keyUp(e); });
    canvas.addEventListener('contextmenu', (e) => e.preventDefault());
    new ResizeObserver(() => this.fit()).observe(canvas.parentElement);
    window.addEventListener('resize', () => this.fit());
  }

  // Sizes the canvas on screen: as large as the pane allows (on a narrow screen, where the pane
  // grows with the image, at most half the window's height), aspect kept.
  fit() {
    const c = this.canvas, box = c.parentElement;
    const narrow = window.matchMedia('(max-width: 900px)').matches;
    const availW = box.clientWidth;
    const availH = narrow ? window.innerHeight * 0.5 : box.clientHeight;
    if (!availW || !availH) return;
    const s = Math.min(availW / c.width, availH / c.height);
    const w = Math.floor(c.width * s), h = Math.floor(c.height * s);
    if (c.style.width !== w + 'px') c.style.width = w + 'px';
    if (c.style.height !== h + 'px') c.style.height = h + 'px';
  }

  // Degrees per CSS pixel: a drag across the shorter side of the picture turns it half way.
  degPerPx() {
    const r = this.canvas.getBoundingClientRect();
    return 180 / Math.max(100, Math.min(r.width, r.height));
  }

  centre() {
    const r = this.canvas.getBoundingClientRect();
    return [r.left + r.width / 2, r.top + r.height / 2];
  }

  // The angle of a point around the picture's centre, in degrees (clockwise, as y points down).
  dialAngle(x, y) {
    const [cx, cy] = this.centre();
    return (Math.atan2(y - cy, x - cx) * 180) / Math.PI;
  }

  // A point's offset from the picture's centre and the picture's height, CSS pixels.
  offset(x, y) {
    const r = this.canvas.getBoundingClientRect();
    return { dx: x - (r.left + r.width / 2), dy: y - (r.top + r.height / 2), h: r.height || 1 };
  }

  startGesture(e, button = 0) {
    const { camera } = this.getCamera();
    const pts = [...this.pointers.values()];
    if (pts.length >= 2) {
      const [a, b] = pts;
      this.gesture = {
        type: 'pinch', camera,
        dist: Math.hypot(b.x - a.x, b.y - a.y) || 1,
        angle: (Math.atan2(b.y - a.y, b.x - a.x) * 180) / Math.PI,
        mx: (a.x + b.x) / 2, my: (a.y + b.y) / 2,
      };
    } else {
      const p = pts[0];
      this.gesture = {
        type: button === 1 || button === 2 ? 'pan' : e && e.shiftKey ? 'roll' : 'orbit', camera,
        x: p.x, y: p.y, dial: this.dialAngle(p.x, p.y), moved: false,
      };
    }
  }

  down(e) {
    if (e.pointerType === 'mouse' && e.button !== 0 && e.button !== 1 && e.button !== 2) return;
    this.canvas.dataset.pointer = '1';
    this.canvas.focus({ preventScroll: true });
    // A double tap resets, as a double click does (not every browser sends dblclick for touch).
    if (e.pointerType === 'touch' && this.pointers.size === 0) {
      const last = this.lastTap;
      this.lastTap = null;
      if (last && performance.now() - last.t < DOUBLE_TAP_MS && Math.hypot(e.clientX - last.x, e.clientY - last.y) < 30) {
        this.onReset();
        e.preventDefault();
        return;
      }
    }
    this.downAt = performance.now();
    this.canvas.setPointerCapture(e.pointerId);
    this.pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
    this.startGesture(e, e.pointerType === 'mouse' ? e.button : 0);
    e.preventDefault();
  }

  move(e) {
    if (!this.pointers.has(e.pointerId) || !this.gesture) return;
    this.pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
    const g = this.gesture;
    const { axis } = this.getCamera();
    let cam;
    if (g.type === 'pinch') {
      const [a, b] = [...this.pointers.values()];
      if (!b) return;
      const dist = Math.hypot(b.x - a.x, b.y - a.y) || 1;
      const angle = (Math.atan2(b.y - a.y, b.x - a.x) * 180) / Math.PI;
      let twist = angle - g.angle;
      if (twist > 180) twist -= 360;
      if (twist < -180) twist += 360;
      // Zoom toward the fingers, then follow their midpoint (a two-finger drag pans).
      const { world } = this.getCamera();
      const o = this.offset(g.mx, g.my);
      const mx = (a.x + b.x) / 2, my = (a.y + b.y) / 2;
      if (world) {
        cam = zoomAt(g.camera, dist / g.dist, o.dx, o.dy, o.h, world);
        if (Math.hypot(mx - g.mx, my - g.my) >= 1) cam = pan(cam, mx - g.mx, my - g.my, o.h, world);
        cam = rollBy(cam, twist);
      } else {
        cam = rollBy(zoomBy(g.camera, dist / g.dist), twist);
      }
    } else {
      const dx = e.clientX - g.x, dy = e.clientY - g.y;
      if (!g.moved && Math.hypot(dx, dy) < 2) return;
      g.moved = true;
      const { world } = this.getCamera();
      if (g.type === 'pan') {
        if (!world) return;
        cam = pan(g.camera, dx, dy, this.offset(0, 0).h, world);
      } else if (g.type === 'roll') {
        let d = this.dialAngle(e.clientX, e.clientY) - g.dial;
        if (d > 180) d -= 360;
        if (d < -180) d += 360;
        const [cx, cy] = this.centre();
        // Near the centre the dial angle is erratic: use the sideways motion instead.
        if (Math.hypot(e.clientX - cx, e.clientY - cy) < 24) d = dx * this.degPerPx();
        cam = rollBy(g.camera, d);
      } else {
        const k = this.degPerPx();
        cam = orbit(g.camera, axis, -dx * k, dy * k);
      }
    }
    this.onCamera(cam, true);
  }

  up(e) {
    if (!this.pointers.has(e.pointerId)) return;
    this.pointers.delete(e.pointerId);
    const g = this.gesture;
    if (this.pointers.size > 0) {
      // One finger of a pinch left: go on from here (an orbit), and the end of it renders
      // exactly, even if that finger does not move.
      this.startGesture(e);
      this.gesture.moved = true;
      return;
    }
    this.gesture = null;
    // A tap (one finger, short, not moved) may be the first of a double tap.
    const tap = e.pointerType === 'touch' && g && g.type === 'orbit' && !g.moved && performance.now() - this.downAt < 250;
    this.lastTap = tap ? { t: performance.now(), x: e.clientX, y: e.clientY } : null;
    if (g && (g.type === 'pinch' || g.moved)) this.onCamera(this.getCamera().camera, false);
  }

  wheel(e) {
    e.preventDefault();
    let px = e.deltaMode === 1 ? e.deltaY * 33 : e.deltaMode === 2 ? e.deltaY * 400 : e.deltaY;
    // A trackpad pinch comes as a wheel with ctrlKey and small deltas.
    if (e.ctrlKey) px *= 8;
    const { camera, world } = this.getCamera();
    const o = this.offset(e.clientX, e.clientY);
    this.onCamera(world ? zoomAt(camera, Math.exp(-px * 0.0015), o.dx, o.dy, o.h, world) : zoomBy(camera, Math.exp(-px * 0.0015)), true);
    clearTimeout(this.wheelTimer);
    this.wheelTimer = setTimeout(() => this.onCamera(this.getCamera().camera, false), WHEEL_SETTLE_MS);
  }

  key(e) {
    delete this.canvas.dataset.pointer; // a keyboard user: the focus outline is theirs
    const { camera, axis } = this.getCamera();
    let cam = null;
    const k = e.altKey ? 1 : KEY_DEG;
    switch (e.key) {
      case 'ArrowLeft': cam = e.shiftKey ? rollBy(camera, -k) : orbit(camera, axis, k, 0); break;
      case 'ArrowRight': cam = e.shiftKey ? rollBy(camera, k) : orbit(camera, axis, -k, 0); break;
      case 'ArrowUp': cam = orbit(camera, axis, 0, -k); break;
      case 'ArrowDown': cam = orbit(camera, axis, 0, k); break;
      case '+': case '=': cam = zoomBy(camera, 1.1); break;
      case '-': case '_': cam = zoomBy(camera, 1 / 1.1); break;
      case '0': case 'Home': e.preventDefault(); this.onReset(); return;
      default: return;
    }
    e.preventDefault();
    // A held key repeats: previews until it is let go.
    this.keyHeld = e.repeat;
    this.onCamera(cam, e.repeat);
  }

  keyUp() {
    if (!this.keyHeld) return;
    this.keyHeld = false;
    this.onCamera(this.getCamera().camera, false);
  }

  // The frame's size (the state's). The picture there is kept, stretched, until the frame of
  // the new size comes: better than a blank.
  setSize(width, height) {
    const c = this.canvas;
    if (c.width !== width || c.height !== height) {
      const old = document.createElement('canvas');
      old.width = c.width;
      old.height = c.height;
      old.getContext('2d').drawImage(c, 0, 0);
      c.width = width;
      c.height = height;
      c.getContext('2d').drawImage(old, 0, 0, width, height);
    }
    this.fit();
  }

  // Draws a frame: exact frames 1:1, previews scaled up to the state's size.
  draw(bitmap, width, height) {
    const c = this.canvas;
    this.setSize(width, height);
    const g = c.getContext('2d');
    g.clearRect(0, 0, width, height);
    g.imageSmoothingEnabled = true;
    g.imageSmoothingQuality = 'high';
    g.drawImage(bitmap, 0, 0, width, height);
  }
}
