// The runs of the picked robot: the table (a button per run, so the keyboard reaches it), and
// the run shown: its track over the dimmed live trail, its charts, its metrics (the robot's
// own and the ground-scored ones), and a replay with a time scrubber, from its recording's
// samples or, without a recording, its track.

import { api } from './api.js';
import { duration, fromTrack, poseAt, trackUpTo } from './replay.js';

const $ = (id) => document.getElementById(id);
const SCRUB_STEPS = 1000;

/** A table row of `cells`, each a text, a node, or `[text, columns spanned]`; the first one
 * is the row's header if `header`. */
function tableRow(cells, header = false) {
  const tr = document.createElement('tr');
  cells.forEach((c, i) => {
    const [content, span = 1] = Array.isArray(c) ? c : [c];
    const cell = document.createElement(header && i === 0 ? 'th' : 'td');
    if (content instanceof Node) cell.append(content); else cell.textContent = content;
    cell.colSpan = span;
    if (cell.tagName === 'TH') cell.scope = 'row';
    tr.append(cell);
  });
  return tr;
}

const fixed = (v, digits = 2) => (Number.isFinite(v) ? v.toFixed(digits) : '—');

export class RunsPanel {
  constructor({ board, charts, onChange }) {
    Object.assign(this, { board, charts, onChange });
    this.robot = null;
    this.shown = null; // { id, report, track, samples, source, replayT, playing }
    this.lastFrame = null;
    $('run-clear').onclick = () => this.clear();
    $('replay-scrubber').oninput = () => this.seek((Number($('replay-scrubber').value) / SCRUB_STEPS) * this.length());
    $('replay-play').onclick = () => this.toggle();
  }

  setRobot(name) {
    this.robot = name;
    this.clear();
    this.load();
  }

  async load() {
    const robot = this.robot;
    try {
      const runs = await api('GET', `/api/robots/${robot}/runs`);
      if (robot !== this.robot) return;
      $('runs-table').tBodies[0].replaceChildren(...runs.slice().reverse().flatMap((r) => this.rows(r)));
      this.markSelected();
    } catch (error) {
      this.board.show(`runs of ${robot}: ${error.message}`, 'command');
    }
  }

  /** The rows of run summary `r`: its own, and under it, when the robot sent the metrics it
   * computed over every control period, a row of those in the same columns. */
  rows(r) {
    const ended = r.ended_at_ms == null ? '?' : new Date(r.ended_at_ms).toLocaleTimeString();
    let first = ended;
    if (!r.damaged) {
      first = Object.assign(document.createElement('button'), { className: 'link', textContent: ended, type: 'button' });
      first.setAttribute('aria-label', `show the run that ended at ${ended} (${r.outcome})`);
      first.setAttribute('aria-pressed', 'false');
      first.dataset.run = r.id;
      first.onclick = () => this.toggleRun(r.id);
    }
    const tr = tableRow(r.damaged ? [ended, '—', '—', '—', '—', 'damaged'] : [
      first, `${r.waypoints_reached} of ${r.waypoints - 1}`, fixed(r.metrics.avg_cross_track_error_mm),
      fixed(r.metrics.avg_velocity_error_mm_s), fixed(r.duration_s, 1),
      r.saved === false ? `${r.outcome} (not saved)` : r.outcome,
    ]);
    tr.title = r.damaged || r.not_saved || r.reason || r.outcome;
    const rows = [tr];
    const own = !r.damaged && r.robot_metrics;
    if (own) {
      const sub = tableRow([
        ["robot's own", 2], fixed(own.avg_cross_track_error_mm),
        fixed(own.avg_velocity_error_mm_s), [`${own.samples} periods`, 2],
      ], true);
      sub.className = 'robot-metrics';
      sub.title = `the metrics the robot computed over every control period (${own.samples}); the row above: scored by the ground station over ${r.metrics.samples} telemetry samples`;
      rows.push(sub);
    }
    for (const row of rows) row.dataset.run = r.id;
    return rows;
  }

  markSelected() {
    const id = this.shown?.id;
    for (const tr of $('runs-table').tBodies[0].rows) tr.classList.toggle('selected', tr.dataset.run === id);
    for (const b of $('runs-table').querySelectorAll('button[data-run]')) b.setAttribute('aria-pressed', String(b.dataset.run === id));
  }

  toggleRun(id) {
    if (this.shown?.id === id) this.clear(); else this.show(id);
  }

  async show(id) {
    try {
      const report = await api('GET', `/api/runs/${id}`);
      let samples = null, source = 'recording';
      if (report.recording) {
        try { samples = await api('GET', `/api/runs/${id}/samples`); } catch { samples = null; }
      }
      if (!samples || samples.t_ms.length < 2) { samples = fromTrack(report.track); source = 'track'; }
      const track = report.track.map(([x, y]) => ({ x, y }));
      this.shown = { id, report, track, samples, source, replayT: null, playing: false };
      const label = `run ended ${new Date(report.ended_at_ms).toLocaleTimeString()} (${report.outcome})`;
      if (source === 'recording') this.charts.showRun(samples, label);
      else this.charts.showLive();
      this.renderView();
      this.markSelected();
      this.onChange();
    } catch (error) {
      this.board.show(`run ${id}: ${error.message}`, 'command');
    }
  }

  clear() {
    if (!this.shown) return;
    this.shown = null;
    this.charts.showLive();
    $('run-view').hidden = true;
    $('replay-bar').hidden = true;
    this.markSelected();
    this.onChange();
  }

  length() {
    return this.shown ? duration(this.shown.samples) : 0;
  }

  seek(t) {
    if (!this.shown) return;
    this.shown.replayT = Math.max(0, Math.min(this.length(), t));
    this.renderReplay();
    this.onChange();
  }

  toggle() {
    if (!this.shown) return;
    const s = this.shown;
    s.playing = !s.playing;
    if (s.playing && (s.replayT === null || s.replayT >= this.length())) s.replayT = 0;
    this.lastFrame = null;
    this.renderReplay();
    this.onChange();
  }

  /** Advances a playing replay to wall time `nowMs`; answers true if it moved. */
  tick(nowMs) {
    const s = this.shown;
    if (!s?.playing) { this.lastFrame = null; return false; }
    const dt = this.lastFrame === null ? 0 : (nowMs - this.lastFrame) / 1000;
    this.lastFrame = nowMs;
    const speed = Number($('replay-speed').value) || 1;
    s.replayT = Math.min(this.length(), (s.replayT || 0) + dt * speed);
    if (s.replayT >= this.length()) s.playing = false;
    this.renderReplay();
    return true;
  }

  renderView() {
    const { report, source } = this.shown;
    $('run-view').hidden = false;
    $('replay-bar').hidden = false;
    $('run-title').textContent = `Run ${report.id}: ${report.outcome}, ${fixed(report.duration_s, 1)} s, ${report.waypoints_reached} of ${report.waypoints - 1} waypoints${report.reason ? ` (${report.reason})` : ''}`;
    const g = report.metrics, r = report.robot_metrics;
    const rows = [
      ['avg cross-track error, mm', g?.avg_cross_track_error_mm, r?.avg_cross_track_error_mm],
      ['max cross-track error, mm', g?.max_cross_track_error_mm, r?.max_cross_track_error_mm],
      ['avg velocity error, mm/s', g?.avg_velocity_error_mm_s, r?.avg_velocity_error_mm_s],
      ['avg measured velocity error, mm/s', g?.avg_measured_velocity_error_mm_s, r?.avg_measured_velocity_error_mm_s],
      ['avg distance to the path, mm', g?.avg_path_distance_mm, undefined],
      ['samples', g?.samples, r?.samples],
    ];
    const head = document.createElement('thead');
    head.append(tableRow(['metric', "robot's own", 'ground-scored']));
    for (const th of head.querySelectorAll('td')) { const h = document.createElement('th'); h.scope = 'col'; h.textContent = th.textContent; th.replaceWith(h); }
    const body = document.createElement('tbody');
    for (const [name, ground, own] of rows) {
      const digits = name === 'samples' ? 0 : 2;
      body.append(tableRow([name, r ? fixed(own, digits) : '—', fixed(ground, digits)], true));
    }
    $('run-metrics').replaceChildren(head, body);
    $('run-source').textContent = source === 'recording'
      ? `replayed from its recording (${this.shown.samples.t_ms.length} samples)`
      : 'replayed from its track (no recording: no charts)';
    this.renderReplay();
  }

  renderReplay() {
    const s = this.shown;
    if (!s) return;
    if (s.source === 'recording') this.charts.setPlayhead(s.replayT);
    const total = this.length();
    $('replay-scrubber').value = String(s.replayT === null ? 0 : Math.round((s.replayT / Math.max(total, 1e-9)) * SCRUB_STEPS));
    $('replay-scrubber').setAttribute('aria-valuetext', `${(s.replayT || 0).toFixed(1)} of ${total.toFixed(1)} s`);
    $('replay-time').textContent = `${(s.replayT || 0).toFixed(1)} / ${total.toFixed(1)} s`;
    $('replay-play').textContent = s.playing ? 'Pause replay' : 'Play replay';
  }

  /** What the arena draws of the run shown, or null. */
  overlay() {
    const s = this.shown;
    if (!s) return null;
    let replay = null;
    if (s.replayT !== null) {
      const pose = poseAt(s.samples, s.replayT);
      if (pose) replay = { pose, t: s.replayT, done: trackUpTo(s.samples, pose.index).concat([pose]) };
    }
    return { mission: s.report.mission, track: s.track, replay };
  }
}
