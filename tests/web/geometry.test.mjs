// Unit tests of web/js/geometry.js: boxes, obstacles and their clearance, lengths, view fit.
import test from 'node:test';
import assert from 'node:assert/strict';
import { bounds, estimatedDuration, fitView, hitObstacle, obstacleCentre, obstacleCorners, obstacleDistance, pathLength } from '../../web/js/geometry.js';

const circle = { circle: { x: 330, y: 520, r: 110 } };
const rect = { rect: { x0: 420, y0: 760, x1: 1000, y1: 860 } };
const triangle = { polygon: { points: [{ x: 650, y: 1180 }, { x: 820, y: 1230 }, { x: 760, y: 1320 }] } };

test('bounds covers every finite point', () => {
  assert.equal(bounds([]), null);
  assert.deepEqual(bounds([{ x: 1, y: 5 }, { x: -2, y: 3 }, { x: NaN, y: 100 }]), { x0: -2, y0: 3, x1: 1, y1: 5 });
});

test('obstacle corners and centres', () => {
  assert.deepEqual(obstacleCorners(circle), [{ x: 220, y: 410 }, { x: 440, y: 630 }]);
  assert.deepEqual(obstacleCentre(rect), { x: 710, y: 810 });
  const c = obstacleCentre(triangle);
  assert.ok(Math.abs(c.x - 743.33) < 0.01 && Math.abs(c.y - 1243.33) < 0.01);
});

test('distance to an obstacle is 0 inside and grows outside', () => {
  assert.equal(obstacleDistance(circle, { x: 330, y: 520 }), 0);
  assert.equal(obstacleDistance(circle, { x: 330, y: 700 }), 70);
  assert.equal(obstacleDistance(rect, { x: 500, y: 800 }), 0);
  assert.equal(obstacleDistance(rect, { x: 400, y: 800 }), 20);
  assert.equal(obstacleDistance(triangle, { x: 740, y: 1240 }), 0);
  assert.ok(obstacleDistance(triangle, { x: 600, y: 1180 }) === 50);
});

test('a click selects the topmost obstacle within the pad', () => {
  const obstacles = [circle, rect, { circle: { x: 330, y: 520, r: 20 } }];
  assert.equal(hitObstacle(obstacles, { x: 330, y: 520 }), 2);
  assert.equal(hitObstacle(obstacles, { x: 330, y: 420 }), 0);
  assert.equal(hitObstacle(obstacles, { x: 330, y: 400 }), null);
  assert.equal(hitObstacle(obstacles, { x: 330, y: 400 }, 10), 0);
  assert.equal(hitObstacle(obstacles, { x: 300, y: 900 }), null);
  assert.equal(hitObstacle(obstacles, { x: 400, y: 800 }, 25), 1);
});

test('length and duration at v_r', () => {
  const square = [{ x: 0, y: 0 }, { x: 300, y: 0 }, { x: 300, y: 400 }];
  assert.equal(pathLength(square), 700);
  assert.equal(pathLength([]), 0);
  assert.equal(estimatedDuration(square, 40), 17.5);
  assert.equal(estimatedDuration(square, 0), null);
});

test('fitView centres the box and keeps it inside the margins', () => {
  const view = fitView({ x0: 0, y0: 0, x1: 1000, y1: 1600 }, 800, 600, { margin: 50 });
  assert.equal(view.scale, 500 / 1600);
  const screen = (p) => ({ x: view.originX + p.x * view.scale, y: view.originY - p.y * view.scale });
  assert.deepEqual(screen({ x: 500, y: 800 }), { x: 400, y: 300 });
  assert.equal(screen({ x: 0, y: 1600 }).y, 50);
  assert.equal(screen({ x: 0, y: 0 }).y, 550);
  // A single point is shown with the minimum span around it.
  assert.equal(fitView({ x0: 5, y0: 5, x1: 5, y1: 5 }, 500, 500, { margin: 50, minSpan: 200 }).scale, 2);
});
