// Unit tests of web/js/status.js: merging telemetry into the status, the texts shown, and the
// commands allowed.
import test from 'node:test';
import assert from 'node:assert/strict';
import { ago, allowed, merge, missionText, progressText, waypointLabel } from '../../web/js/status.js';

const hello = {
  name: 'emu', link: 'connected', reason: null,
  mission: { state: 'running', mission_id: 'ab', count: 13, target: 3, upload: null },
  stats: { frames_in: 1 }, params: { v_r: 40 },
};

test('telemetry messages update the status without changing the old object', () => {
  const s = merge(null, { type: 'hello', robot: hello });
  assert.equal(s, hello);
  const lost = merge(s, { type: 'link', state: 'lost', reason: 'silent for 3 s' });
  assert.equal(lost.link, 'lost');
  assert.equal(s.link, 'connected');
  const stats = merge(lost, { type: 'stats', link: 'connected', reason: null, stats: { frames_in: 9 } });
  assert.equal(stats.type, undefined);
  assert.equal(stats.stats.frames_in, 9);
  assert.equal(stats.params.v_r, 40);
  const up = merge(s, { type: 'upload', state: 'uploading', acked: 1, total: 5 });
  assert.equal(up.mission.state, 'uploading');
  assert.equal(merge(s, { type: 'upload', state: 'completed' }).mission.state, 'running');
  assert.equal(merge(s, { type: 'command' }), s);
  const ready = { ...s, mission: { ...s.mission, state: 'ready' } };
  assert.equal(merge(ready, { type: 'mission', event: 'started' }).mission.state, 'running');
  assert.equal(merge(s, { type: 'mission', event: 'failsafe' }).mission.state, 'aborted');
  assert.equal(merge(s, { type: 'mission', event: 'waypoint_reached' }), s);
  assert.equal(merge(null, { type: 'stats' }), null);
});

test('during an outage the mission state is the last known one, with its age', () => {
  assert.equal(missionText(hello, 0, 8000), 'running');
  const lost = { ...hello, link: 'lost' };
  assert.equal(missionText(lost, 1000, 9000), 'last known: running, 8 s ago');
  assert.equal(ago(125000), '2 min ago');
  assert.equal(ago(3 * 3600e3 + 5 * 60e3), '3 h 5 min ago');
});

test('progress counts the targets after the start', () => {
  assert.equal(progressText(hello), 'waypoint 3 of 12');
  assert.equal(progressText({ ...hello, mission: { ...hello.mission, state: 'ready' } }), '');
});

test('buttons and keys allow the same commands, and none while the link is down', () => {
  assert.deepEqual(allowed(hello, { pathValid: true }), { upload: false, start: false, pause: true, resume: false, stop: true });
  const ready = { ...hello, mission: { ...hello.mission, state: 'ready' } };
  assert.deepEqual(allowed(ready, { pathValid: true }), { upload: true, start: true, pause: false, resume: false, stop: true });
  assert.deepEqual(allowed({ ...hello, link: 'lost' }), { upload: false, start: false, pause: false, resume: false, stop: true });
  assert.deepEqual(allowed(null).stop, false);
});

test('an added start is "start" and the operator keeps their numbers', () => {
  assert.deepEqual([0, 1, 5].map((i) => waypointLabel(i)), ['0', '1', '5']);
  assert.deepEqual([0, 1, 5].map((i) => waypointLabel(i, true)), ['start', '0', '4']);
  const running = { mission: { state: 'running', target: 2, count: 6 } };
  assert.equal(progressText(running), 'waypoint 2 of 5');
  assert.equal(progressText(running, true), 'waypoint 1 of 4');
  const stopping = { mission: { state: 'running', target: 6, count: 6 } };
  assert.equal(progressText(stopping), 'waypoint 5 of 5');
  assert.equal(progressText(stopping, true), 'waypoint 4 of 4');
});
