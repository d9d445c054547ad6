// Unit tests of web/js/path.js: validity rules, RDP simplification, CSV and JSON import/export.
import test from 'node:test';
import assert from 'node:assert/strict';
import { parseCsv, parseJson, rectangle, samePath, simplify, toCsv, toJson, validatePath } from '../../web/js/path.js';

test('a valid path has no problem; each rule names the waypoint', () => {
  assert.equal(validatePath(rectangle(), 1024), null);
  assert.match(validatePath([{ x: 0, y: 0 }], 10), /at least 2 waypoints.*got 1/);
  assert.match(validatePath(rectangle(), 4), /5 waypoints, the robot holds at most 4/);
  assert.match(validatePath([{ x: 0, y: 0 }, { x: NaN, y: 1 }], 10), /waypoint 1: coordinate is not a finite number/);
  assert.match(validatePath([{ x: 0, y: 0 }, { x: 100001, y: 1 }], 10), /waypoint 1: .* beyond ±100000 mm/);
  assert.match(validatePath([{ x: 0, y: 0 }, { x: 5, y: 5 }, { x: 5, y: 5 }], 10), /waypoint 2 repeats waypoint 1 at \(5, 5\)/);
});

test('simplify keeps the corners of a noisy square and drops points within tolerance', () => {
  const stroke = [];
  for (let i = 0; i <= 100; i++) stroke.push({ x: i * 4, y: (i % 2) * 0.5 });
  for (let i = 1; i <= 100; i++) stroke.push({ x: 400 + (i % 2) * 0.5, y: i * 4 });
  const kept = simplify(stroke, 2);
  assert.deepEqual(kept.map((p) => [Math.round(p.x), Math.round(p.y)]), [[0, 0], [400, 0], [400, 400]]);
  assert.equal(simplify(stroke, 0.1).length > 3, true);
  assert.deepEqual(simplify([{ x: 1, y: 2 }], 5), [{ x: 1, y: 2 }]);
});

test('CSV parses with its header and names the bad line', () => {
  assert.deepEqual(parseCsv('x,y\n1,2\r\n\n3.5, -4\n'), [{ x: 1, y: 2 }, { x: 3.5, y: -4 }]);
  assert.throws(() => parseCsv(''), /empty file/);
  assert.throws(() => parseCsv('a,b\n1,2'), /line 1: expected the header `x,y`/);
  assert.throws(() => parseCsv('x,y\n1,2\n500,abc'), /line 3: `500,abc` is not two numbers/);
  assert.throws(() => parseCsv('x,y\n1,2,3'), /line 2: expected 2 fields/);
});

test('JSON parses the API body and refuses other shapes', () => {
  assert.deepEqual(parseJson('{"waypoints":[{"x":1,"y":2}]}'), [{ x: 1, y: 2 }]);
  assert.throws(() => parseJson('{"points":[]}'), /expected \{"waypoints"/);
  assert.throws(() => parseJson('{"waypoints":[{"x":"1","y":2}]}'), /waypoint 0: expected numbers/);
});

test('export round-trips through import', () => {
  const path = rectangle();
  assert.deepEqual(parseCsv(toCsv(path)), path);
  assert.deepEqual(parseJson(toJson(path)), path);
});

test('samePath compares to 0.001 mm', () => {
  assert.equal(samePath(rectangle(), rectangle()), true);
  assert.equal(samePath(rectangle(), rectangle().slice(1)), false);
  const moved = rectangle();
  moved[2] = { x: 600.01, y: 500 };
  assert.equal(samePath(rectangle(), moved), false);
  moved[2] = { x: 600.0004, y: 500 };
  assert.equal(samePath(rectangle(), moved), true);
});
