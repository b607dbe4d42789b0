// renderer.js - progressive frames from POST /api/volumes/{id}/render: at most one request in flight, the
// newest wish wins, stale requests are aborted (the server then skips the job's remaining
// tiles: it checks the connection before each tile).
//
// Two kinds of frame: "preview" (while the user drags: a reduced size as JPEG, drawn scaled up)
// and "full" (the state's size as PNG, exact). The rules:
//   - A wish equal to what is shown or on its way costs nothing.
//   - A preview wished while a preview is in flight waits (only the newest waiting one is
//     kept): aborting would mean that a steady drag never sees a frame. When the one in flight
//     lands, the waiting one goes.
//   - Anything else aborts the request in flight and goes at once: a full frame on release must
//     not wait behind a preview, and a drag must not wait behind a slow full frame.
// The preview size adapts so that a preview takes about PREVIEW_TARGET_MS. A third kind,
// "extra", is a frame for comparison that is not shown; it too is the one request in flight.
//
// The response is the image itself with the stats JSON in X-Cohray-Stats (README "HTTP API").

import { ApiError, errorOf, request } from './api.js';
import { renderBody } from './state.js';

// About 10 previews a second: sharper pictures beat more of them (a preview's time is mostly
// its pixels, plus a fixed cost for the round trip and decoding).
const PREVIEW_TARGET_MS = 100;
const PREVIEW_MIN_SCALE = 1 / 8;
const PREVIEW_QUALITY = 80;
const PREVIEW_MIN_LONG = 192;

export class Renderer {
  // onFrame({bitmap, body, stats, kind, clientMs, bytes, blob}), onError(ApiError, body, kind),
  // onBusy(null | {body, kind, t0}) when a request starts or none is in flight any more.
  constructor({ onFrame, onError, onBusy }) {
    this.onFrame = onFrame;
    this.onError = onError;
    this.onBusy = onBusy || (() => {});
    this.inflight = null; // {key, kind, ctrl, body, t0}
    this.waiting = null; // a preview wish: {state, kind}
    this.shownKey = '';
    this.previewScale = 0.5;
    this.sent = 0; // requests sent, for the tests and the stats panel
    this.aborted = 0;
    // The numbers (X-Cohray-Seq, 1 for the first request sent) of the last requests aborted:
    // the browser tests tell by them a frame the page gave up from one it left running, as an
    // abort can reach the network only after the last byte came.
    this.abortedSeqs = [];
  }

  bodyFor(state, kind) {
    if (kind !== 'preview') return renderBody(state);
    // At least PREVIEW_MIN_LONG pixels on the long side (a smaller picture says too little).
    const k = Math.max(this.previewScale, PREVIEW_MIN_LONG / Math.max(state.width, state.height));
    const w = Math.max(16, Math.round(state.width * k));
    const h = Math.max(16, Math.round(state.height * k));
    // A preview at (nearly) full size is no preview: then it might as well be the exact frame.
    if (w >= state.width && h >= state.height) return renderBody(state);
    return renderBody(state, { width: w, height: h, format: 'jpeg', quality: PREVIEW_QUALITY });
  }

  // The frame for `state` is wanted; kind "preview" or "full".
  want(state, kind = 'full') {
    const body = this.bodyFor(state, kind);
    const key = JSON.stringify(body);
    if (this.inflight && this.inflight.key === key) {
      this.waiting = null;
      return;
    }
    if (key === this.shownKey) {
      // What is wanted is on screen: anything on its way is stale (a comparison may go on).
      this.waiting = null;
      if (this.inflight && this.inflight.kind !== 'extra') this.abort();
      return;
    }
    if (this.inflight) {
      if (kind === 'preview' && this.inflight.kind === 'preview') {
        this.waiting = { state, kind };
        return;
      }
      this.abort();
    }
    this.waiting = null;
    this.send(body, key, kind);
  }

  // Forgets what is shown, so the next wish renders even if it equals it (a retry).
  invalidate() {
    this.shownKey = '';
  }

  abort() {
    if (!this.inflight) return;
    this.inflight.ctrl.abort();
    this.aborted++;
    this.abortedSeqs.push(this.inflight.seq);
    if (this.abortedSeqs.length > 1024) this.abortedSeqs.shift();
    this.inflight = null;
  }

  // A one-off frame that is not shown: onDone({bitmap, stats, clientMs}) or onFail(ApiError).
  // It waits for the view to be idle and counts as the one request in flight, so any wish
  // aborts it.
  extra(body, onDone, onFail) {
    if (this.inflight) {
      onFail(new ApiError('a frame is still on its way: try again when it is shown'));
      return;
    }
    this.send(body, 'extra:' + JSON.stringify(body), 'extra', { onDone, onFail });
  }

  async send(body, key, kind, sink = null) {
    const ctrl = new AbortController();
    this.sent++;
    const me = { key, kind, ctrl, body, t0: performance.now(), seq: this.sent };
    this.inflight = me;
    this.onBusy(me);
    try {
      // The volume in the path: a balancer in front (make cluster) sends each volume to one node.
      const res = await request(`/api/volumes/${encodeURIComponent(body.volume)}/render`, {
        method: 'POST',
        headers: { 'Content-Type': 'application/json', 'X-Cohray-Seq': String(me.seq) },
        body: JSON.stringify(body),
        signal: ctrl.signal,
      });
      if (!res.ok) throw await errorOf(res);
      // arrayBuffer, not blob(): Chromium's devtools (and so the browser tests) cannot see a
      // body the page took as a blob.
      const blob = new Blob([await res.arrayBuffer()], { type: res.headers.get('Content-Type') || '' });
      let stats = null;
      const h = res.headers.get('X-Cohray-Stats');
      try {
        stats = h ? JSON.parse(h) : null;
      } catch {
        stats = null;
      }
      const bitmap = await createImageBitmap(blob);
      if (this.inflight !== me) {
        bitmap.close();
        return; // superseded while it was decoded
      }
      const clientMs = performance.now() - me.t0;
      this.inflight = null;
      if (sink) {
        sink.onDone({ bitmap, stats, clientMs });
        return;
      }
      this.shownKey = key;
      if (kind === 'preview') this.adapt(clientMs);
      this.onFrame({ bitmap, body, stats, kind: body.format === 'jpeg' ? 'preview' : 'full', clientMs, bytes: blob.size, blob });
    } catch (e) {
      if (e && e.name === 'AbortError') {
        if (sink) sink.onFail(new ApiError('cancelled: the view changed'));
        return; // superseded: nothing to report
      }
      if (this.inflight !== me) return;
      this.inflight = null;
      const err = e instanceof ApiError ? e : new ApiError(`cannot show the image: ${e && e.message ? e.message : e}`);
      if (sink) {
        sink.onFail(err);
        return;
      }
      this.shownKey = '';
      this.onError(err, body, kind);
    } finally {
      if (!this.inflight) {
        this.onBusy(null);
        const w = this.waiting;
        this.waiting = null;
        if (w) this.want(w.state, w.kind);
      }
    }
  }

  // Steers the preview size toward PREVIEW_TARGET_MS per frame, as the user waits for it
  // (round trip and decoding included; the time goes with the area, the square of the scale).
  adapt(clientMs) {
    const ms = clientMs;
    let k = this.previewScale;
    if (ms > PREVIEW_TARGET_MS * 1.3) k *= Math.max(0.5, Math.sqrt(PREVIEW_TARGET_MS / ms));
    else if (ms < PREVIEW_TARGET_MS * 0.6) k *= 1.15;
    this.previewScale = Math.min(1, Math.max(PREVIEW_MIN_SCALE, k));
  }
}
