// A robot's status as the page knows it: the full status of `GET /api/robots/{name}` (the
// telemetry's `hello`), brought up to date by each telemetry message; and what the page says
// about it, such as the mission state while the link is down ("last known: running, 8 s ago").
// Pure.

/** Mission states from which a loaded mission can be started. */
export const STARTABLE = ['ready', 'completed', 'aborted', 'interrupted', 'failed', 'stalled'];

/** `status` brought up to date by telemetry message `m` (a new object; `status` itself is not
 * changed). A `hello` replaces it; messages that carry no status leave it as it is. */
export function merge(status, m) {
  switch (m.type) {
    case 'hello':
      return m.robot;
    case 'stats': {
      if (!status) return status;
      const { type, ...rest } = m;
      return { ...status, ...rest };
    }
    case 'link':
      return status && { ...status, link: m.state, reason: m.reason };
    case 'pose':
      return status && { ...status, pose: m };
    case 'mission': {
      // The events that change the state say so at once (the next `stats` confirms it).
      const state = { started: 'running', completed: 'completed', aborted: 'aborted', failsafe: 'aborted', stalled: 'stalled' }[m.event];
      return status && state ? { ...status, mission: { ...status.mission, state } } : status;
    }
    case 'upload':
      return status && {
        ...status,
        mission: { ...status.mission, upload: m, state: m.state === 'uploading' ? 'uploading' : status.mission.state },
      };
    default:
      return status;
  }
}

/** True while the robot's link is down (its last state is old news). */
export function isDown(status) {
  return !status || status.link === 'lost' || status.link === 'error';
}

/** "3 s ago", "2 min ago", "1 h 5 min ago" for `ms` milliseconds. */
export function ago(ms) {
  const s = Math.max(0, Math.round(ms / 1000));
  if (s < 60) return `${s} s ago`;
  const min = Math.floor(s / 60);
  if (min < 60) return `${min} min ago`;
  return `${Math.floor(min / 60)} h ${min % 60} min ago`;
}

/** The mission state to show: as it is while the link is up, else "last known: STATE, N s
 * ago" counted from `lastUpMs` (when the link was last up) to `nowMs`. */
export function missionText(status, lastUpMs, nowMs) {
  const state = status?.mission?.state ?? 'none';
  if (!status || !isDown(status) || lastUpMs == null) return state;
  return `last known: ${state}, ${ago(nowMs - lastUpMs)}`;
}

/** The name of the mission's waypoint `i`: its index, or, when the daemon added the robot's
 * position as the start (`startAdded`), "start" for it and the operator's own numbers for the
 * rest (waypoint 1 of the mission is the operator's 0). */
export function waypointLabel(i, startAdded = false) {
  if (!startAdded) return String(i);
  return i === 0 ? 'start' : String(i - 1);
}

/** "waypoint 3 of 12" while a mission runs or is paused (the target, counting the start as
 * waypoint 0, of the waypoints after the start; in the operator's numbering if the start was
 * added, see `waypointLabel`), else ''. The robot's last frame of a mission, sent as it stops
 * at the last waypoint, names the target past it: that is the last waypoint too. */
export function progressText(status, startAdded = false) {
  const m = status?.mission;
  if (!m || !['running', 'paused'].includes(m.state) || m.target == null || !m.count) return '';
  const target = Math.min(m.target, m.count - 1);
  return `waypoint ${waypointLabel(target, startAdded)} of ${m.count - (startAdded ? 2 : 1)}`;
}

/** Which commands the mission buttons (and their keys) allow now. Stop is allowed whenever the
 * robot is known, link down or not: the page then says whether it was delivered. */
export function allowed(status, { pathValid = false } = {}) {
  const connected = status?.link === 'connected';
  const state = status?.mission?.state;
  const busy = state === 'uploading' || state === 'running' || state === 'paused';
  return {
    upload: connected && pathValid && !busy,
    start: connected && STARTABLE.includes(state) && !!status?.mission?.mission_id,
    pause: connected && state === 'running',
    resume: connected && state === 'paused',
    stop: !!status,
  };
}
