// Unit tests of web/js/trail.js: segments broken across gaps, bounded length.
import test from 'node:test';
import assert from 'node:assert/strict';
import { Trail } from '../../web/js/trail.js';

test('a steady drive is one segment; tiny steps are merged', () => {
  const trail = new Trail();
  for (let i = 0; i < 10; i++) trail.add(i * 2, 0, i * 10, i * 10);
  trail.add(18.1, 0, 100, 100);
  assert.equal(trail.segments.length, 1);
  assert.equal(trail.count, 10);
});

test('an outage, a reboot, a jump or a break starts a new segment', () => {
  const trail = new Trail({ maxSilenceMs: 1000, maxJumpMm: 100 });
  trail.add(0, 0, 0, 0);
  trail.add(5, 0, 10, 10);
  trail.add(10, 0, 20, 2000); // silence of 1990 ms
  trail.add(15, 0, 5, 2010); // robot time went back: a reboot
  trail.add(500, 0, 15, 2020); // a jump of 485 mm
  trail.breakHere();
  trail.add(505, 0, 25, 2030);
  assert.deepEqual(trail.segments.map((s) => s.length), [2, 1, 1, 1, 1]);
});

test('the oldest points go first past the limit', () => {
  const trail = new Trail({ maxPoints: 3 });
  trail.add(0, 0, 0, 0);
  trail.breakHere();
  for (let i = 1; i <= 3; i++) trail.add(i * 10, 0, i, i);
  assert.equal(trail.count, 3);
  assert.deepEqual(trail.segments, [[{ x: 10, y: 0 }, { x: 20, y: 0 }, { x: 30, y: 0 }]]);
  trail.clear();
  assert.equal(trail.count, 0);
  assert.deepEqual(trail.segments, []);
});
