// The daemon's HTTP API and the telemetry WebSocket (docs/API.md). A `?token=` in the page's
// URL is passed on as a bearer token.

const token = new URLSearchParams(location.search).get('token');

/** An API error: the daemon's `error` text and status. */
export class ApiError extends Error {
  constructor(status, message, detail) {
    super(message);
    this.status = status;
    this.detail = detail;
  }
}

/** Calls the API; resolves to the JSON body, rejects with an ApiError. */
export async function api(method, path, body, contentType = 'application/json') {
  const headers = {};
  if (token) headers.Authorization = `Bearer ${token}`;
  let payload;
  if (body !== undefined) {
    headers['Content-Type'] = contentType;
    payload = typeof body === 'string' ? body : JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, { method, headers, body: payload });
  } catch (error) {
    throw new ApiError(0, `cannot reach waylinkd: ${error.message}`);
  }
  const text = await response.text();
  let value = null;
  try { value = text ? JSON.parse(text) : null; } catch { value = { error: text }; }
  if (!response.ok) throw new ApiError(response.status, value?.error || `HTTP ${response.status}`, value?.detail);
  return value;
}

/** The telemetry stream of one robot; reconnects by itself with backoff. */
export class Telemetry {
  constructor(robot, handlers) {
    this.robot = robot;
    this.handlers = handlers; // { message(obj), state(text) }
    this.closed = false;
    this.delay = 500;
    this.open();
  }

  open() {
    if (this.closed) return;
    const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
    const query = token ? `?token=${encodeURIComponent(token)}` : '';
    this.socket = new WebSocket(`${scheme}://${location.host}/api/robots/${encodeURIComponent(this.robot)}/telemetry${query}`);
    this.socket.onopen = () => { this.delay = 500; this.handlers.state('live'); };
    this.socket.onmessage = (event) => {
      try { this.handlers.message(JSON.parse(event.data)); } catch (error) { this.handlers.state(`bad message: ${error.message}`); }
    };
    this.socket.onclose = () => {
      if (this.closed) return;
      this.handlers.state(`reconnecting in ${(this.delay / 1000).toFixed(1)} s`);
      this.timer = setTimeout(() => this.open(), this.delay);
      this.delay = Math.min(this.delay * 2, 5000);
    };
    this.socket.onerror = () => {};
  }

  close() {
    this.closed = true;
    clearTimeout(this.timer);
    this.socket?.close();
  }
}
