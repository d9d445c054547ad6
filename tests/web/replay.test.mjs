// Unit tests of web/js/replay.js: samples from a track, interpolation, clamping.
import test from 'node:test';
import assert from 'node:assert/strict';
import { duration, fromTrack, poseAt, trackUpTo } from '../../web/js/replay.js';

test('a track becomes samples every 100 ms facing the next point', () => {
  const s = fromTrack([[0, 0], [10, 0], [10, 10], [10, 10]]);
  assert.deepEqual(s.t_ms, [0, 100, 200, 300]);
  assert.deepEqual(s.theta, [0, Math.PI / 2, Math.PI / 2, Math.PI / 2]);
  assert.equal(duration(s), 0.3);
  assert.equal(duration(fromTrack([[1, 1]])), 0);
});

test('the pose between two samples is interpolated, and clamped to the run', () => {
  const s = { t_ms: [1000, 1100, 1200], x: [0, 10, 10], y: [0, 0, 20], theta: [0, 0, Math.PI / 2] };
  assert.deepEqual(poseAt(s, 0.05), { x: 5, y: 0, theta: 0, index: 0 });
  const p = poseAt(s, 0.15);
  assert.equal(p.index, 1);
  assert.ok(Math.abs(p.y - 10) < 1e-9 && Math.abs(p.theta - Math.PI / 4) < 1e-9);
  assert.deepEqual(poseAt(s, -1), { x: 0, y: 0, theta: 0, index: 0 });
  assert.deepEqual(poseAt(s, 5), { x: 10, y: 20, theta: Math.PI / 2, index: 2 });
  assert.equal(poseAt({ t_ms: [], x: [], y: [], theta: [] }, 1), null);
});

test('the heading turns the short way across ±π', () => {
  const s = { t_ms: [0, 100], x: [0, 0], y: [0, 0], theta: [3.0, -3.0] };
  const mid = poseAt(s, 0.05).theta;
  assert.ok(Math.abs(Math.abs(mid) - (3.0 + (2 * Math.PI - 6.0) / 2)) < 1e-9, `${mid}`);
});

test('the replayed part of the track grows with the index', () => {
  const s = fromTrack([[0, 0], [1, 0], [2, 0]]);
  assert.deepEqual(trackUpTo(s, 1), [{ x: 0, y: 0 }, { x: 1, y: 0 }]);
  assert.equal(trackUpTo(s, 10).length, 3);
});
