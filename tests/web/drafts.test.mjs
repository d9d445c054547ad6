// Unit tests of web/js/drafts.js: drafts per robot and the planner's setup kept in a storage,
// damaged or refused entries costing nothing else.
import test from 'node:test';
import assert from 'node:assert/strict';
import { DraftStore } from '../../web/js/drafts.js';

function memory() {
  const map = new Map();
  return { map, getItem: (k) => (map.has(k) ? map.get(k) : null), setItem: (k, v) => { map.set(k, String(v)); } };
}

test('each robot has its own draft', () => {
  const store = new DraftStore(memory());
  assert.deepEqual(store.draft('emu'), []);
  store.saveDraft('emu', [{ x: 1, y: 2, extra: 3 }, { x: 4, y: 5 }]);
  store.saveDraft('b', [{ x: 9, y: 9 }]);
  assert.deepEqual(store.draft('emu'), [{ x: 1, y: 2 }, { x: 4, y: 5 }]);
  assert.deepEqual(store.draft('b'), [{ x: 9, y: 9 }]);
});

test('the planner setup is kept', () => {
  const store = new DraftStore(memory());
  assert.equal(store.planner(), null);
  const setup = { obstacles: [{ circle: { x: 1, y: 2, r: 3 } }], arena: { width: 1000, height: 1600 }, margin: 5 };
  store.savePlanner(setup);
  assert.deepEqual(store.planner(), setup);
});

test('a damaged entry reads as nothing; a refusing storage answers false', () => {
  const storage = memory();
  storage.map.set('waylink.draft.emu', '{not json');
  storage.map.set('waylink.draft.b', '[{"x": 1}]');
  storage.map.set('waylink.planner', '{"obstacles": 3}');
  const store = new DraftStore(storage);
  assert.deepEqual(store.draft('emu'), []);
  assert.deepEqual(store.draft('b'), []);
  assert.equal(store.planner(), null);
  const full = new DraftStore({ getItem: () => null, setItem: () => { throw new Error('QuotaExceededError'); } });
  assert.equal(full.saveDraft('emu', [{ x: 1, y: 1 }]), false);
  assert.equal(full.savePlanner({ obstacles: [] }), false);
});
