// Unit tests of web/js/series.js: window averages, visible ranges, ticks, zoom and pan.
import test from 'node:test';
import assert from 'node:assert/strict';
import { lowerBound, nearest, panWindow, ticks, valueRange, visibleRange, windowAverage, zoomWindow } from '../../web/js/series.js';

test('a quantised measured velocity averages to the commanded one over 100 ms', () => {
  // Measured over 5 ms periods the velocity is 0 or 13 mm/s steps; its mean over each 100 ms is 40.
  const ts = [], vs = [];
  for (let i = 0; i < 200; i++) { ts.push(i * 0.005 + 0.0025); vs.push([26, 39, 52, 39, 39, 52, 26, 39, 52, 26][i % 10]); }
  const { t, v } = windowAverage(ts, vs, 0.1);
  assert.equal(t.length, 10);
  for (const x of v) assert.ok(Math.abs(x - 39) < 1e-9, `${x}`);
  assert.ok(Math.abs(t[1] - t[0] - 0.1) < 1e-9);
});

test('window averages skip NaN and empty windows', () => {
  const { t, v } = windowAverage([0, 0.05, 0.5, 0.55], [1, NaN, 3, 5], 0.1);
  assert.deepEqual(v, [1, 4]);
  assert.deepEqual(t, [0, 0.525]);
  assert.deepEqual(windowAverage([], [], 0.1), { t: [], v: [] });
});

test('lowerBound, nearest and visibleRange on sorted times', () => {
  const ts = [0, 1, 2, 3, 4];
  assert.equal(lowerBound(ts, 2.5), 3);
  assert.equal(lowerBound(ts, -1), 0);
  assert.equal(lowerBound(ts, 9), 5);
  assert.equal(nearest(ts, 2.4), 2);
  assert.equal(nearest(ts, 2.6), 3);
  assert.equal(nearest(ts, 99), 4);
  assert.equal(nearest([], 1), -1);
  assert.deepEqual(visibleRange(ts, 1.5, 2.5), [1, 4]);
  assert.deepEqual(visibleRange(ts, -5, 10), [0, 5]);
});

test('value ranges start at zero, include reference lines and pad the top', () => {
  assert.deepEqual(valueRange([[[1, 2, 3]]], [40]), [0, 44]);
  const [lo, hi] = valueRange([[[-5, 5]]]);
  assert.equal(lo, -6);
  assert.equal(hi, 6);
  assert.deepEqual(valueRange([[[NaN]]]), [0, 1.1]);
  assert.deepEqual(valueRange([[[1, 100, 2], 0, 1]]), [0, 1.1], 'only the visible range counts');
});

test('ticks are round numbers', () => {
  assert.deepEqual(ticks(0, 44, 4), [0, 20, 40]);
  assert.deepEqual(ticks(0, 44, 8), [0, 10, 20, 30, 40]);
  assert.deepEqual(ticks(0, 1, 5), [0, 0.2, 0.4, 0.6, 0.8, 1]);
  assert.deepEqual(ticks(-6, 6, 4), [-5, 0, 5]);
});

test('zoom keeps the time under the cursor and the limits; pan stays inside', () => {
  assert.deepEqual(zoomWindow([0, 40], 10, 2, [0, 40]), [5, 25]);
  assert.deepEqual(zoomWindow([5, 25], 10, 0.1, [0, 40]), [0, 40]);
  assert.deepEqual(zoomWindow([0, 40], 40, 1000, [0, 40], 1), [39, 40]);
  assert.deepEqual(panWindow([5, 25], 30, [0, 40]), [20, 40]);
  assert.deepEqual(panWindow([5, 25], -30, [0, 40]), [0, 20]);
});
