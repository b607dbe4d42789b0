// api.js - the few calls the viewer makes to cohray-server's public API (README "HTTP API"),
// with every failure turned into an ApiError that carries the server's own words.
//
// The server answers every error as JSON {"error", "field"}; that text is what the user sees,
// never a generic "request failed". Network failures and non-JSON answers get a message of
// ours that says what happened.

export class ApiError extends Error {
  // status: HTTP status (0: no answer), field: the request field at fault ("" if none).
  constructor(message, status = 0, field = '') {
    super(message);
    this.name = 'ApiError';
    this.status = status;
    this.field = field;
  }
}

// The ApiError of a non-2xx response.
export async function errorOf(res) {
  let text = '';
  try {
    text = await res.text();
  } catch {
    /* the body was cut: the status still says something */
  }
  try {
    const j = JSON.parse(text);
    if (j && typeof j.error === 'string') return new ApiError(j.error, res.status, j.field || '');
  } catch {
    /* not JSON: fall through */
  }
  const t = text.trim().slice(0, 200);
  return new ApiError(`${res.status} ${res.statusText}${t ? ': ' + t : ''}`, res.status, '');
}

// fetch, with a network failure as an ApiError (an abort is passed on as it is).
export async function request(url, opts = {}) {
  try {
    return await fetch(url, opts);
  } catch (e) {
    if (e && e.name === 'AbortError') throw e;
    throw new ApiError(`cannot reach the server (${url}): ${e && e.message ? e.message : e}`, 0, '');
  }
}

export async function getJSON(url, opts = {}) {
  const res = await request(url, opts);
  if (!res.ok) throw await errorOf(res);
  return res.json();
}

const volPath = (id) => '/api/volumes/' + encodeURIComponent(id);

export const listVolumes = () => getJSON('/api/volumes').then((j) => j.volumes || []);
export const getVolume = (id) => getJSON(volPath(id));
export const loadVolume = (id) => getJSON(volPath(id) + '/load', { method: 'POST' });
export const serverStats = (signal) => getJSON('/api/stats', { signal });

// The presets, or [] with the reason when the server has none to give.
export async function listPresets() {
  const j = await getJSON('/api/presets');
  return Array.isArray(j.presets) ? j.presets : [];
}

// {lo, hi, bins, counts, ...} of a volume (loads it on the server if needed).
export function histogram(id, bins = 256) {
  return getJSON(volPath(id) + '/histogram?bins=' + bins);
}
