// The telemetry WebSocket of one robot (docs/API.md, "Live telemetry"): opens it, reconnects
// with backoff, and decodes each frame into a message object. Decoding lives here alone, so a
// change of the wire encoding touches only `decode`.

import { token } from './api.js';

/** The message a telemetry frame carries (a JSON text today), or throws. */
export function decode(data) {
  return JSON.parse(data);
}

/** The telemetry stream of one robot, at most `hz` poses a second (all of them without). */
export class Telemetry {
  constructor(robot, { hz = null, message, state }) {
    Object.assign(this, { robot, hz, onMessage: message, onState: state });
    this.closed = false;
    this.delay = 500;
    this.open();
  }

  url() {
    const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
    const query = new URLSearchParams();
    if (this.hz) query.set('hz', String(this.hz));
    if (token) query.set('token', token);
    const q = query.toString();
    return `${scheme}://${location.host}/api/robots/${encodeURIComponent(this.robot)}/telemetry${q ? `?${q}` : ''}`;
  }

  open() {
    if (this.closed) return;
    this.socket = new WebSocket(this.url());
    this.socket.binaryType = 'arraybuffer';
    this.socket.onopen = () => { this.delay = 500; this.onState('live'); };
    this.socket.onmessage = (event) => {
      let message;
      try { message = decode(event.data); } catch (error) { this.onState(`bad message: ${error.message}`); return; }
      this.onMessage(message);
    };
    this.socket.onclose = () => {
      if (this.closed) return;
      this.onState(`reconnecting in ${(this.delay / 1000).toFixed(1)} s`);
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
