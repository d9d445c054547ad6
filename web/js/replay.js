// Replaying a finished run: its samples (from `GET /api/runs/{id}/samples`, or made from the
// run report's track, a point every 100 ms of robot time) and the robot's pose at any time of
// the run, interpolated between samples. Pure.

/** Robot time between two points of a run report's track, ms. */
export const TRACK_INTERVAL_MS = 100;

/** Samples `{t_ms, x, y, theta}` (columns) made from a report's track `[[x, y], …]`: times
 * every 100 ms, headings along the track (each point facing the next). */
export function fromTrack(track) {
  const s = { t_ms: [], x: [], y: [], theta: [] };
  let theta = 0;
  track.forEach(([x, y], i) => {
    const next = track[i + 1];
    if (next && (next[0] !== x || next[1] !== y)) theta = Math.atan2(next[1] - y, next[0] - x);
    s.t_ms.push(i * TRACK_INTERVAL_MS);
    s.x.push(x);
    s.y.push(y);
    s.theta.push(theta);
  });
  return s;
}

/** Seconds from the first to the last sample (0 for fewer than two). */
export function duration(samples) {
  const t = samples.t_ms;
  return t.length > 1 ? (t[t.length - 1] - t[0]) / 1000 : 0;
}

/** The shortest signed turn from angle `a` to `b`, rad. */
function turn(a, b) {
  return Math.atan2(Math.sin(b - a), Math.cos(b - a));
}

/** The pose `{x, y, theta, index}` at `t` seconds after the first sample, interpolated
 * linearly (heading the short way round); clamped to the run; null without samples. `index`
 * is the last sample at or before `t`. */
export function poseAt(samples, t) {
  const ts = samples.t_ms;
  if (!ts.length) return null;
  const at = ts[0] + t * 1000;
  if (at <= ts[0]) return { x: samples.x[0], y: samples.y[0], theta: samples.theta[0], index: 0 };
  const last = ts.length - 1;
  if (at >= ts[last]) return { x: samples.x[last], y: samples.y[last], theta: samples.theta[last], index: last };
  let lo = 0, hi = last;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (ts[mid] <= at) lo = mid; else hi = mid;
  }
  const f = ts[hi] === ts[lo] ? 0 : (at - ts[lo]) / (ts[hi] - ts[lo]);
  return {
    x: samples.x[lo] + f * (samples.x[hi] - samples.x[lo]),
    y: samples.y[lo] + f * (samples.y[hi] - samples.y[lo]),
    theta: samples.theta[lo] + f * turn(samples.theta[lo], samples.theta[hi]),
    index: lo,
  };
}

/** The driven points up to sample `index` (for drawing the replayed part of the track). */
export function trackUpTo(samples, index) {
  const out = [];
  for (let i = 0; i <= index && i < samples.x.length; i++) out.push({ x: samples.x[i], y: samples.y[i] });
  return out;
}
