// The daemon's HTTP API (docs/API.md). A `?token=` in the page's URL is passed on as a bearer
// token (and by telemetry.js on its WebSockets).

/** The page's `?token=`, or null. */
export const token = new URLSearchParams(location.search).get('token');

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
