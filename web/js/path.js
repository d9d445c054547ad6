// Waypoint paths in the browser: the same validity rules as the API (docs/API.md),
// Ramer–Douglas–Peucker simplification of freehand strokes, CSV and JSON import/export. Pure.

import { segmentDistance } from './geometry.js';

export const MAX_COORDINATE_MM = 100000;

/** Returns null if `points` is a valid mission for a robot of `capacity`, else the reason. */
export function validatePath(points, capacity) {
  if (points.length < 2) return `a path needs at least 2 waypoints (the start and a target), got ${points.length}`;
  if (capacity && points.length > capacity) return `the path has ${points.length} waypoints, the robot holds at most ${capacity}`;
  for (let i = 0; i < points.length; i++) {
    const p = points[i];
    if (!Number.isFinite(p.x) || !Number.isFinite(p.y)) return `waypoint ${i}: coordinate is not a finite number`;
    if (Math.abs(p.x) > MAX_COORDINATE_MM || Math.abs(p.y) > MAX_COORDINATE_MM) return `waypoint ${i}: (${p.x}, ${p.y}) is beyond ±${MAX_COORDINATE_MM} mm`;
    if (i > 0 && points[i - 1].x === p.x && points[i - 1].y === p.y) return `waypoint ${i} repeats waypoint ${i - 1} at (${p.x}, ${p.y})`;
  }
  return null;
}

/** Ramer–Douglas–Peucker: the fewest points within `tolerance` mm of the stroke. */
export function simplify(points, tolerance) {
  if (points.length < 3) return points.slice();
  const keep = new Array(points.length).fill(false);
  keep[0] = keep[points.length - 1] = true;
  const stack = [[0, points.length - 1]];
  while (stack.length) {
    const [first, last] = stack.pop();
    let worst = -1, index = -1;
    for (let i = first + 1; i < last; i++) {
      const d = segmentDistance(points[i], points[first], points[last]);
      if (d > worst) { worst = d; index = i; }
    }
    if (worst > tolerance) {
      keep[index] = true;
      stack.push([first, index], [index, last]);
    }
  }
  return points.filter((_, i) => keep[i]);
}

/** Parses CSV with an `x,y` header. Throws an Error naming the line on bad input. */
export function parseCsv(text) {
  const lines = text.split(/\r?\n/).map((l, i) => [i + 1, l.trim()]).filter(([, l]) => l);
  if (!lines.length) throw new Error('empty file: expected the header `x,y`');
  const header = lines[0][1].split(',').map((s) => s.trim());
  if (header.length !== 2 || header[0] !== 'x' || header[1] !== 'y') throw new Error(`line ${lines[0][0]}: expected the header \`x,y\``);
  return lines.slice(1).map(([n, line]) => {
    const fields = line.split(',').map((s) => s.trim());
    if (fields.length !== 2) throw new Error(`line ${n}: expected 2 fields \`x,y\`, found ${fields.length}`);
    const [x, y] = fields.map(Number);
    if (fields.some((f) => f === '' || Number.isNaN(Number(f)) && f !== 'NaN')) throw new Error(`line ${n}: \`${line}\` is not two numbers`);
    return { x, y };
  });
}

/** Parses `{"waypoints":[{"x":..,"y":..},..]}`. */
export function parseJson(text) {
  const value = JSON.parse(text);
  if (!value || !Array.isArray(value.waypoints)) throw new Error('expected {"waypoints":[{"x":..,"y":..},..]}');
  return value.waypoints.map((p, i) => {
    if (typeof p?.x !== 'number' || typeof p?.y !== 'number') throw new Error(`waypoint ${i}: expected numbers x and y`);
    return { x: p.x, y: p.y };
  });
}

/** True if paths `a` and `b` have the same waypoints (to 0.001 mm, the editor's rounding is
 * 0.1 mm and the wire's f32 keeps that). */
export function samePath(a, b) {
  return a.length === b.length && a.every((p, i) => Math.abs(p.x - b[i].x) < 1e-3 && Math.abs(p.y - b[i].y) < 1e-3);
}

/** The path as CSV with an `x,y` header. */
export function toCsv(points) {
  return 'x,y\n' + points.map((p) => `${p.x},${p.y}`).join('\n') + '\n';
}

/** The path as the API's JSON mission body. */
export function toJson(points) {
  return JSON.stringify({ waypoints: points.map((p) => ({ x: p.x, y: p.y })) }, null, 1);
}

/** The paper's closed rectangle. */
export function rectangle() {
  return [{ x: 200, y: 200 }, { x: 600, y: 200 }, { x: 600, y: 500 }, { x: 200, y: 500 }, { x: 200, y: 200 }];
}
