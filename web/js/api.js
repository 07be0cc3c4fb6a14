// The REST client: every call with the key, every error as an ApiError carrying the server's
// problem+json words (title, detail, field), never swallowed.

export class ApiError extends Error {
  constructor(status, title, detail, field) {
    super(detail || title || `HTTP ${status}`);
    this.status = status;
    this.title = title || `HTTP ${status}`;
    this.detail = detail || '';
    this.field = field || '';
  }
  /// What an operator reads: "Unprocessable Entity: the goal is inside an obstacle (goal)".
  describe() {
    const what = this.detail ? `${this.title}: ${this.detail}` : this.title;
    return this.field ? `${what} (${this.field})` : what;
  }
}

/// Turns a failed response into an ApiError; problem+json when the server sent one.
export async function errorFrom(response) {
  let title = response.statusText, detail = '', field = '';
  try {
    const text = await response.text();
    try {
      const p = JSON.parse(text);
      title = p.title || title;
      detail = p.detail || '';
      field = p.field || '';
    } catch {
      detail = text.slice(0, 200);
    }
  } catch {
    // no body
  }
  return new ApiError(response.status, title, detail, field);
}

export class Api {
  constructor(key, base = '') {
    this.key = key;
    this.base = base;
  }

  async request(method, path, body, headers = {}) {
    const init = { method, headers: { Authorization: `Bearer ${this.key}`, ...headers } };
    if (body !== undefined) {
      init.headers['Content-Type'] = 'application/json';
      init.body = JSON.stringify(body);
    }
    let response;
    try {
      response = await fetch(this.base + path, init);
    } catch (e) {
      throw new ApiError(0, 'agvd is not reachable', String(e.message || e), '');
    }
    if (!response.ok) throw await errorFrom(response);
    const type = response.headers.get('Content-Type') || '';
    return type.includes('json') ? response.json() : response.text();
  }

  session() { return this.request('GET', '/api/v1/session'); }
  vehicles() { return this.request('GET', '/api/v1/vehicles'); }
  stations() { return this.request('GET', '/api/v1/stations'); }
  mission(id) { return this.request('GET', `/api/v1/missions/${encodeURIComponent(id)}`); }
  missions({ state, vehicleId, limit = 20, cursor } = {}) {
    const q = new URLSearchParams();
    if (state) q.set('state', state);
    if (vehicleId) q.set('vehicleId', vehicleId);
    if (cursor) q.set('cursor', cursor);
    q.set('limit', String(limit));
    return this.request('GET', `/api/v1/missions?${q}`);
  }
  createMission(body) {
    const key = (globalThis.crypto && crypto.randomUUID) ? crypto.randomUUID() : `ui-${Date.now()}-${Math.random()}`;
    return this.request('POST', '/api/v1/missions', body, { 'Idempotency-Key': key });
  }
  cancelMission(id) { return this.request('POST', `/api/v1/missions/${encodeURIComponent(id)}/cancel`); }
  vehicleAction(id, action) { return this.request('POST', `/api/v1/vehicles/${encodeURIComponent(id)}/actions`, { action }); }
  dropBox(x, y, size) { return this.request('POST', '/api/v1/sim/obstacles', { type: 'box', x, y, size }); }
  addWalker(waypoints, speed = 0.6, radius = 0.25) {
    return this.request('POST', '/api/v1/sim/obstacles', { type: 'moving', waypoints, speed, radius });
  }
}
