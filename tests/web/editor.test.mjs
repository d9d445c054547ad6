// Unit tests of web/js/editor.js: every edit an undo step that tells the page it was an edit;
// loading the robot's mission is not one.
import test from 'node:test';
import assert from 'node:assert/strict';
import { PathEditor } from '../../web/js/editor.js';

function editor() {
  const calls = [];
  const e = new PathEditor((userEdit) => calls.push(userEdit));
  return { e, calls };
}

test('edits are undo steps and say so; load is neither', () => {
  const { e, calls } = editor();
  e.load([{ x: 0, y: 0 }, { x: 100, y: 0 }]);
  assert.deepEqual(calls, [false]);
  assert.equal(e.canUndo, false);
  e.setPoint(1, { x: 120, y: 5 });
  e.insertAfter(0);
  assert.deepEqual(e.points, [{ x: 0, y: 0 }, { x: 60, y: 2.5 }, { x: 120, y: 5 }]);
  assert.equal(e.selected, 1);
  e.reorder(1, 1);
  assert.deepEqual(e.points.map((p) => p.x), [0, 120, 60]);
  e.remove(0);
  assert.deepEqual(e.points.map((p) => p.x), [120, 60]);
  assert.deepEqual(calls, [false, true, true, true, true]);
  e.undo();
  e.undo();
  assert.deepEqual(e.points.map((p) => p.x), [0, 60, 120]);
  e.redo();
  assert.deepEqual(e.points.map((p) => p.x), [0, 120, 60]);
});

test('insert past the last waypoint goes 50 mm on; out-of-range edits do nothing', () => {
  const { e } = editor();
  e.set([{ x: 0, y: 0 }, { x: 100, y: 0 }]);
  e.insertAfter(1);
  assert.deepEqual(e.points[2], { x: 150, y: 0 });
  const steps = e.undoStack.length;
  e.reorder(0, -1);
  e.remove(9);
  e.setPoint(9, { x: 1, y: 1 });
  assert.equal(e.undoStack.length, steps);
});

test('a click on a waypoint selects it without an undo step; a drag is one step', () => {
  const { e } = editor();
  e.set([{ x: 0, y: 0 }, { x: 100, y: 0 }]);
  const steps = e.undoStack.length;
  e.beginMove(1);
  e.endMove(1, false);
  assert.equal(e.selected, 1);
  assert.equal(e.undoStack.length, steps);
  e.beginMove(0);
  e.moveTo(0, { x: 5, y: 5 });
  e.moveTo(0, { x: 10, y: 10 });
  e.endMove(0, true);
  assert.equal(e.undoStack.length, steps + 1);
  e.undo();
  assert.deepEqual(e.points[0], { x: 0, y: 0 });
});
