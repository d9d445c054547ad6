// Chart data: averaging a noisy series over fixed time windows, finding the samples a time
// window shows, the sample nearest a time, value ranges with their ticks, and zooming and
// panning a time window. Times are seconds, values numbers (NaN where there is none). Pure.

/** Averages `(ts, vs)` over consecutive windows of `window` s (`[k·window, (k+1)·window)`):
 * one point per window with samples, at the mean of their times; NaN values are left out. */
export function windowAverage(ts, vs, window) {
  const out = { t: [], v: [] };
  if (!ts.length || !(window > 0)) return out;
  let bucket = Math.floor(ts[0] / window), sumT = 0, sumV = 0, n = 0;
  const flush = () => { if (n) { out.t.push(sumT / n); out.v.push(sumV / n); } sumT = sumV = n = 0; };
  for (let i = 0; i < ts.length; i++) {
    const k = Math.floor(ts[i] / window);
    if (k !== bucket) { flush(); bucket = k; }
    if (Number.isFinite(vs[i])) { sumT += ts[i]; sumV += vs[i]; n++; }
  }
  flush();
  return out;
}

/** Index of the first time in sorted `ts` that is >= `t` (ts.length if none). */
export function lowerBound(ts, t) {
  let lo = 0, hi = ts.length;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (ts[mid] < t) lo = mid + 1; else hi = mid;
  }
  return lo;
}

/** The index range `[i0, i1)` of sorted `ts` drawn for the window `[t0, t1]`: the samples in
 * it and one on each side, so lines reach the edges. */
export function visibleRange(ts, t0, t1) {
  return [Math.max(0, lowerBound(ts, t0) - 1), Math.min(ts.length, lowerBound(ts, t1) + 1)];
}

/** Index of the sample of sorted `ts` nearest `t`, or -1 for none. */
export function nearest(ts, t) {
  if (!ts.length) return -1;
  const i = lowerBound(ts, t);
  if (i === 0) return 0;
  if (i === ts.length) return ts.length - 1;
  return t - ts[i - 1] <= ts[i] - t ? i - 1 : i;
}

/** The value range `[lo, hi]` to draw `arrays` (each `[values, i0, i1]`) and `lines` (fixed
 * values): from 0 (or below it, for negative values), padded 10 % above; at least `[0, 1]`. */
export function valueRange(arrays, lines = []) {
  let lo = 0, hi = 1;
  for (const [values, i0 = 0, i1 = values.length] of arrays) {
    for (let i = i0; i < i1; i++) if (Number.isFinite(values[i])) { lo = Math.min(lo, values[i]); hi = Math.max(hi, values[i]); }
  }
  for (const v of lines) if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  const pad = (hi - lo) * 0.1;
  return [lo < 0 ? lo - pad : lo, hi + pad];
}

/** About `count` round tick values (1, 2 or 5 × 10ⁿ apart) covering `[lo, hi]`. */
export function ticks(lo, hi, count = 5) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / count;
  const pow = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * pow).find((s) => s >= raw);
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : +v.toPrecision(12));
  return out;
}

/** The window `[t0, t1]` zoomed by `factor` (> 1 zooms in) around time `at`, kept within
 * `[min, max]` and no narrower than `minSpan`. */
export function zoomWindow([t0, t1], at, factor, [min, max], minSpan = 0.5) {
  const span = Math.min(max - min, Math.max(minSpan, (t1 - t0) / factor));
  const ratio = t1 > t0 ? (at - t0) / (t1 - t0) : 0.5;
  return clampWindow([at - ratio * span, at - ratio * span + span], [min, max]);
}

/** The window `[t0, t1]` moved by `dt`, kept within `[min, max]`. */
export function panWindow([t0, t1], dt, limits) {
  return clampWindow([t0 + dt, t1 + dt], limits);
}

function clampWindow([t0, t1], [min, max]) {
  const span = Math.min(t1 - t0, max - min);
  const start = Math.min(Math.max(t0, min), max - span);
  return [start, start + span];
}
