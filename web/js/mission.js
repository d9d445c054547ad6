// Mission control of the picked robot: the path's summary (waypoints, length, duration at v_r,
// whether it is the robot's mission or an edit not uploaded), the mission state (the last
// known one during an outage, with its age), the progress of a run, the distance from the robot
// to the mission's start with "start from the robot", and the commands, each button naming the
// robot it goes to ("Start emu"). A key does what its button does, and only when the button is
// enabled. Stop is enabled whenever a robot is picked, during an outage too: a stop the daemon
// could not deliver, or answered other than done, is said so.

import { api } from './api.js';
import { estimatedDuration, pathLength } from './geometry.js';
import { samePath, validatePath } from './path.js';
import { allowed, missionText, progressText } from './status.js';

const $ = (id) => document.getElementById(id);
const MAX_COMMAND_LOG = 5;
/** How long "start from the robot" waits for its upload, ms. */
const UPLOAD_WAIT_MS = 30000;
/** The command buttons' words, `ROBOT` standing for the picked robot's name, and their keys. */
const BUTTONS = {
  upload: ['Upload to ROBOT', 'U'], start: ['Start ROBOT', 'S'], pause: ['Pause ROBOT', 'P'],
  resume: ['Resume ROBOT', 'R'], stop: ['Stop ROBOT', 'X'],
};
const COMMAND_WORDS = { start: 'Start', pause: 'Pause', resume: 'Resume', stop: 'Stop' };

export class MissionPanel {
  constructor({ editor, board, onMission }) {
    Object.assign(this, { editor, board, onMission });
    this.robot = null;
    this.status = null;
    this.lastUpMs = null;
    this.hold(null);
    this.dropped = false; // the robot no longer holds the mission the page showed (it rebooted)
    this.reported = null; // the mission id the daemon's status last reported
    this.waiting = null; // { missionId, resolve, reject, timer } for "start from the robot"
    this.adopt = null; // the id of an upload from this page: its mission replaces the edit
    for (const name of ['start', 'pause', 'resume', 'stop']) $(name).onclick = () => this.press(name);
    $('banner-stop').onclick = () => this.press('stop');
    $('upload').onclick = () => this.press('upload');
    $('start-from-robot').onclick = () => this.startFromRobot();
    $('set-pose').onclick = () => this.run(() => api('POST', `/api/robots/${this.robot}/pose`, {
      x: Number($('pose-x').value), y: Number($('pose-y').value), theta: Number($('pose-theta').value),
    }));
  }

  setRobot(name) {
    this.robot = name;
    for (const [id, [words, key]] of Object.entries(BUTTONS)) {
      $(id).textContent = words.replace('ROBOT', name);
      $(id).title = `${words.replace('ROBOT', name)} (${key})`;
    }
    $('start-from-robot').textContent = `Start ${name} from where it is`;
    this.status = null;
    this.hold(null);
    this.reported = null; // the mission id the daemon's status last reported
    this.dropped = false;
    $('command-log').replaceChildren();
    this.loadMission();
  }

  async loadMission() {
    const robot = this.robot;
    try {
      const m = await api('GET', `/api/robots/${robot}/mission`);
      if (robot !== this.robot) return;
      this.hold(m);
      if (m.mission_id) this.dropped = false;
      const adopt = !!m.mission_id && m.mission_id === this.adopt;
      if (adopt) this.adopt = null;
      this.onMission(this.points, adopt);
    } catch (error) {
      this.board.show(`mission of ${robot}: ${error.message}`, 'command');
    }
  }

  /** Takes `report` (`GET …/mission`, or null for none) as the robot's mission: its id, its
   * points, and whether the daemon added the robot's position as its start (`startAdded`:
   * waypoint 0 is then "start" and the operator's own numbers follow), as the daemon says,
   * after a reload too. */
  hold(report) {
    const id = report?.mission_id ?? null;
    this.missionId = id;
    this.points = id ? report.waypoints || [] : [];
    this.startAdded = !!id && report.start_added === true;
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
    else this.command(name);
  }

  /** Sends command `name` to the picked robot and says how it ended if not done: for a stop,
   * that it was not delivered (the robot's failsafe is then what stops it). */
  command(name) {
    const robot = this.robot, words = `${COMMAND_WORDS[name]} ${robot}`;
    const failsafe = "Until it is delivered, only the robot's own failsafe acts (stop or carry on, after its timeout of silence from the ground).";
    return this.run(async () => {
      const answer = await api('POST', `/api/robots/${robot}/${name}`);
      if (answer?.result && answer.result !== 'done') {
        const said = `${words}: ${answer.result.replaceAll('_', ' ')}${answer.detail ? `: ${answer.detail}` : ''}`;
        this.board.show(name === 'stop' ? `${said}. ${failsafe}` : said, 'command');
      }
    }, (error) => {
      if (name === 'stop') return `${words} was NOT delivered: ${error.message}. ${failsafe}`;
      const far = error.detail?.distance_mm;
      if (name === 'start' && far !== undefined) {
        return `${words} refused: the robot is ${far.toFixed(0)} mm from the mission's first waypoint, farther than the ${error.detail.limit_mm} mm a start allows: move it there, set its pose, or press "Start ${robot} from where it is".`;
      }
      return `${words} refused: ${error.message}`;
    });
  }

  /** Runs `action`; an error is shown, as `words(error)` puts it. */
  async run(action, words = (error) => error.message || String(error)) {
    this.board.on('command');
    try {
      await action();
    } catch (error) {
      this.board.show(words(error), 'command');
    }
  }

  upload() {
    return this.run(async () => {
      const from = $('from-robot').checked ? '?from=robot' : '';
      const waypoints = this.editor.points;
      // Once uploaded, the edit becomes the robot's mission as it holds it (with the robot's
      // position first, if it was added).
      this.adopt = (await api('PUT', `/api/robots/${this.robot}/mission${from}`, { waypoints })).mission_id;
    });
  }

  /** The waypoints the operator gave for the robot's mission (without an added start). */
  operatorPoints() {
    return this.startAdded ? this.points.slice(1) : this.points.slice();
  }

  /** Uploads the robot's mission again beginning where the robot is, then starts it. */
  startFromRobot() {
    const waypoints = this.operatorPoints();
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
    // The daemon's status went from a mission to none (the robot rebooted): the path shown is a
    // draft again. A status that has not caught up with an upload yet (no mission so far) is not
    // taken for that.
    const reported = s?.mission ? s.mission.mission_id ?? null : undefined;
    if (status && this.reported && reported === null && this.missionId) {
      this.hold(null);
      this.dropped = true;
    }
    if (status && reported !== undefined) this.reported = reported;
    this.checkWaiting();
    const draft = this.editor.points;
    const vr = s?.params?.v_r;
    const length = pathLength(draft);
    const seconds = estimatedDuration(draft, vr);
    $('path-summary').textContent = `${draft.length} waypoint${draft.length === 1 ? '' : 's'}`
      + (draft.length > 1 ? ` · ${length.toFixed(0)} mm${seconds === null ? '' : ` · about ${seconds.toFixed(0)} s at v_r ${vr} mm/s`}` : '');
    const state = this.draftState();
    const stateText = {
      none: '', same: "the robot's mission", modified: 'modified, not uploaded',
      new: this.dropped ? `${this.robot} no longer holds it (the daemon reports no mission): upload again` : 'new, not uploaded',
    }[state];
    $('path-state').textContent = stateText;
    $('path-state').dataset.state = state;
    const problem = draft.length ? validatePath(draft, s?.robot?.waypoint_capacity) : null;
    $('path-problem').textContent = problem || '';
    $('mission-state').textContent = missionText(s, this.lastUpMs, Date.now());
    $('mission-state').dataset.state = s?.mission?.state || 'none';
    $('mission-reason').textContent = s?.mission?.reason || '';
    $('mission-progress').textContent = progressText(s, this.startAdded);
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
