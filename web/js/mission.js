// Mission control of the picked robot: the path's summary (waypoints, length, duration at v_r,
// whether it is the robot's mission or an edit not uploaded), the mission state (the last
// known one during an outage, with its age), the progress of a run, the distance from the robot
// to the mission's start with "start from the robot", and the commands. A key does what its
// button does, and only when the button is enabled.

import { api } from './api.js';
import { estimatedDuration, pathLength } from './geometry.js';
import { samePath, validatePath } from './path.js';
import { allowed, missionText, progressText } from './status.js';

const $ = (id) => document.getElementById(id);
const MAX_COMMAND_LOG = 5;
/** How long "start from the robot" waits for its upload, ms. */
const UPLOAD_WAIT_MS = 30000;

export class MissionPanel {
  constructor({ editor, board, onMission }) {
    Object.assign(this, { editor, board, onMission });
    this.robot = null;
    this.status = null;
    this.lastUpMs = null;
    this.points = []; // the mission the robot holds
    this.missionId = null;
    this.waiting = null; // { missionId, resolve, reject, timer } for "start from the robot"
    this.adopt = null; // the id of an upload from this page: its mission replaces the edit
    for (const name of ['start', 'pause', 'resume', 'stop']) $(name).onclick = () => this.press(name);
    $('upload').onclick = () => this.press('upload');
    $('start-from-robot').onclick = () => this.startFromRobot();
    $('set-pose').onclick = () => this.run(() => api('POST', `/api/robots/${this.robot}/pose`, {
      x: Number($('pose-x').value), y: Number($('pose-y').value), theta: Number($('pose-theta').value),
    }));
  }

  setRobot(name) {
    this.robot = name;
    this.status = null;
    this.points = [];
    this.missionId = null;
    $('command-log').replaceChildren();
    this.loadMission();
  }

  async loadMission() {
    const robot = this.robot;
    try {
      const m = await api('GET', `/api/robots/${robot}/mission`);
      if (robot !== this.robot) return;
      this.points = m.waypoints || [];
      this.missionId = m.mission_id;
      const adopt = !!m.mission_id && m.mission_id === this.adopt;
      if (adopt) this.adopt = null;
      this.onMission(this.points, adopt);
    } catch (error) {
      this.board.show(`mission of ${robot}: ${error.message}`, 'command');
    }
  }

  /** Whether the draft is the robot's mission: `none` (no draft), `same`, `modified` (a
   * mission exists and the draft differs) or `new` (no mission yet). */
  draftState() {
    const draft = this.editor.points;
    if (!draft.length) return 'none';
    if (samePath(draft, this.points)) return 'same';
    return this.points.length ? 'modified' : 'new';
  }

  /** The commands allowed now (the buttons' and keys' rule). */
  allowed() {
    return allowed(this.status, { pathValid: !validatePath(this.editor.points, this.status?.robot?.waypoint_capacity) });
  }

  /** A button or its key: runs the command if its button is enabled. */
  press(name) {
    if ($(name).disabled) return;
    if (name === 'upload') this.upload();
    else this.run(() => api('POST', `/api/robots/${this.robot}/${name}`));
  }

  async run(action) {
    this.board.on('command');
    try {
      await action();
    } catch (error) {
      this.board.show(error.message || String(error), 'command');
    }
  }

  upload() {
    return this.run(async () => {
      const from = $('from-robot').checked ? '?from=robot' : '';
      const answer = await api('PUT', `/api/robots/${this.robot}/mission${from}`, { waypoints: this.editor.points });
      // Once uploaded, the edit becomes the robot's mission as it holds it (with the robot's
      // position first, if it was added).
      this.adopt = answer.mission_id;
    });
  }

  /** Uploads the robot's mission again beginning where the robot is, then starts it. */
  startFromRobot() {
    const waypoints = this.points.slice();
    return this.run(async () => {
      const answer = await api('PUT', `/api/robots/${this.robot}/mission?from=robot`, { waypoints });
      this.adopt = answer.mission_id;
      await new Promise((resolve, reject) => {
        const timer = setTimeout(() => { this.waiting = null; reject(new Error('the upload did not finish within 30 s')); }, UPLOAD_WAIT_MS);
        this.waiting = { missionId: answer.mission_id, resolve, reject, timer };
        this.checkWaiting();
      });
      await api('POST', `/api/robots/${this.robot}/start`);
    });
  }

  checkWaiting() {
    const w = this.waiting, m = this.status?.mission;
    if (!w || !m || m.mission_id !== w.missionId) return;
    if (m.state === 'ready') { clearTimeout(w.timer); this.waiting = null; w.resolve(); }
    if (m.state === 'failed') { clearTimeout(w.timer); this.waiting = null; w.reject(new Error(`the upload failed: ${m.upload?.error || m.reason}`)); }
  }

  /** The robot's distance to the mission's first waypoint, mm, or null. */
  startDistance() {
    const pose = this.status?.pose, first = this.points[0];
    return pose && first ? Math.hypot(pose.x - first.x, pose.y - first.y) : null;
  }

  /** Shows `status` (and the path), once per status message or edit. */
  render(status, lastUpMs) {
    if (status) this.status = status;
    if (lastUpMs !== undefined) this.lastUpMs = lastUpMs;
    const s = this.status;
    if (s?.mission?.mission_id && s.mission.mission_id !== this.missionId && s.mission.state !== 'uploading') {
      this.missionId = s.mission.mission_id;
      this.loadMission();
    }
    this.checkWaiting();
    const draft = this.editor.points;
    const vr = s?.params?.v_r;
    const length = pathLength(draft);
    const seconds = estimatedDuration(draft, vr);
    $('path-summary').textContent = `${draft.length} waypoint${draft.length === 1 ? '' : 's'}`
      + (draft.length > 1 ? ` · ${length.toFixed(0)} mm${seconds === null ? '' : ` · about ${seconds.toFixed(0)} s at v_r ${vr} mm/s`}` : '');
    const state = this.draftState();
    const stateText = { none: '', same: "the robot's mission", modified: 'modified, not uploaded', new: 'new, not uploaded' }[state];
    $('path-state').textContent = stateText;
    $('path-state').dataset.state = state;
    const problem = draft.length ? validatePath(draft, s?.robot?.waypoint_capacity) : null;
    $('path-problem').textContent = problem || '';
    $('mission-state').textContent = missionText(s, this.lastUpMs, Date.now());
    $('mission-state').dataset.state = s?.mission?.state || 'none';
    $('mission-reason').textContent = s?.mission?.reason || '';
    $('mission-progress').textContent = progressText(s);
    const upload = s?.mission?.upload;
    $('upload-progress').value = upload ? (upload.total ? upload.acked / upload.total : 0) : 0;
    $('upload-text').textContent = upload
      ? upload.state === 'completed' ? `uploaded in ${upload.elapsed_ms} ms` : upload.state === 'failed' ? `failed: ${upload.error}` : `${upload.acked}/${upload.total}`
      : '';
    const can = this.allowed();
    for (const name of ['upload', 'start', 'pause', 'resume', 'stop']) $(name).disabled = !can[name];
    const distance = this.startDistance();
    const limit = s?.params?.d_t;
    const far = distance !== null && limit && distance > limit && can.start;
    $('start-distance').hidden = !far;
    $('start-distance-text').textContent = far ? `The robot is ${distance.toFixed(0)} mm from waypoint 0; a start allows d_T (${limit} mm).` : '';
  }

  /** Shows how a command ended (whoever sent it), newest first. */
  logCommand(m) {
    const item = document.createElement('li');
    item.className = m.result;
    item.textContent = `${new Date().toLocaleTimeString()} ${m.command} ${m.result.replace('_', ' ')}${m.detail ? `: ${m.detail}` : ''}`;
    const log = $('command-log');
    log.prepend(item);
    while (log.children.length > MAX_COMMAND_LOG) log.lastElementChild.remove();
  }
}
