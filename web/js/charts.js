// The two charts under the arena, cross-track error and linear velocity, over run-relative
// time: live for the picked robot's current run, or a finished run's samples when one is
// shown. The measured velocity, quantised by the wheel steps, is drawn as its 100 ms average
// (raw optional); the commanded velocity is drawn on top. Each series has a toggle.

import { TimeChart } from './chart.js';
import { windowAverage } from './series.js';

/** Live samples kept at most (10 minutes at 100 Hz); the oldest go first. */
const MAX_LIVE = 60000;
/** Window of the measured velocity's average, s. */
const AVERAGE_S = 0.1;

const V_SERIES = [
  { key: 'raw', name: 'measured v (raw)', color: '#86efac', width: 1, visible: false },
  { key: 'mean', name: 'measured v (100 ms mean)', color: '#15803d', width: 1.5, visible: true },
  { key: 'cmd', name: 'commanded v', color: '#1d4ed8', width: 2, visible: true },
];

function emptyData() {
  return { t: [], cte: [], vCmd: [], vMeas: [] };
}

export class ChartPanel {
  constructor({ cte, v, legendCte, legendV, caption, onChange }) {
    this.cteChart = new TimeChart(cte.canvas, cte.readout, { title: 'cross-track error', unit: 'mm' });
    this.cteChart.series = [{ name: 'cross-track error', color: '#b91c1c', width: 1.5, visible: true, t: [], v: [] }];
    this.vChart = new TimeChart(v.canvas, v.readout, { title: 'linear velocity', unit: 'mm/s' });
    this.vChart.series = V_SERIES.map((s) => ({ ...s, t: [], v: [] }));
    this.caption = caption;
    this.live = emptyData();
    this.liveRun = null; // { id, t0Ms }
    this.run = null; // a finished run's data, when shown
    this.dirty = true;
    this.onChange = onChange;
    for (const chart of [this.cteChart, this.vChart]) chart.onChange = () => { this.dirty = true; onChange(); };
    this.legend(legendCte, this.cteChart);
    this.legend(legendV, this.vChart);
    this.renderCaption();
  }

  legend(element, chart) {
    element.replaceChildren(...chart.series.map((s, i) => {
      const label = document.createElement('label');
      const box = Object.assign(document.createElement('input'), { type: 'checkbox', checked: s.visible });
      box.dataset.series = s.key || s.name;
      box.onchange = () => chart.setVisible(i, box.checked);
      const swatch = Object.assign(document.createElement('span'), { className: 'swatch' });
      swatch.style.background = s.color;
      label.append(box, swatch, ` ${s.name}`);
      return label;
    }));
  }

  /** The reference lines of the robot's parameters. */
  setParams(params) {
    if (!params) return;
    // Apart by their dashes and by where their names sit (v_r below its line, v_max above), as
    // the two are often 1 mm/s apart.
    const lines = [
      { name: 'v_r', value: params.v_r, color: '#111827', dash: [8, 4], below: true },
      { name: 'v_max', value: params.v_max, color: '#be185d', dash: [2, 3], below: false },
    ];
    if (JSON.stringify(lines) !== JSON.stringify(this.vChart.lines)) { this.vChart.lines = lines; this.dirty = true; }
  }

  /** A pose of the picked robot during the run called `runId` (null when no run is on). */
  addLive(pose, runId) {
    if (!runId) return;
    if (this.liveRun?.id !== runId || pose.t_ms < this.liveRun.lastMs) {
      this.live = emptyData();
      this.liveRun = { id: runId, t0Ms: pose.t_ms, lastMs: pose.t_ms };
      this.cteChart.window = this.vChart.window = null;
    }
    this.liveRun.lastMs = pose.t_ms;
    const d = this.live;
    d.t.push((pose.t_ms - this.liveRun.t0Ms) / 1000);
    d.cte.push(pose.cross_track_error_mm ?? NaN);
    d.vCmd.push(pose.v_cmd);
    d.vMeas.push(pose.v_meas);
    if (d.t.length > MAX_LIVE) for (const k of Object.keys(d)) d[k].splice(0, d.t.length - MAX_LIVE);
    if (!this.run) this.dirty = true;
  }

  /** Forgets the live run (another robot was picked). */
  clearLive() {
    this.live = emptyData();
    this.liveRun = null;
    this.dirty = true;
  }

  /** Shows a finished run's samples (columns of `GET /api/runs/{id}/samples`). */
  showRun(samples, label) {
    const t0 = samples.t_ms[0] ?? 0;
    this.run = {
      label,
      t: samples.t_ms.map((t) => (t - t0) / 1000),
      cte: (samples.cross_track_error_mm || []).map((v) => v ?? NaN),
      vCmd: samples.v_cmd || [],
      vMeas: samples.v_meas || [],
    };
    this.cteChart.window = this.vChart.window = null;
    this.dirty = true;
    this.renderCaption();
  }

  /** Draws the replay's time `t` (s, or null for none) on both charts. */
  setPlayhead(t) {
    if (this.cteChart.playheadT === t) return;
    this.cteChart.playheadT = this.vChart.playheadT = t;
    this.dirty = true;
  }

  /** Back to the live run. */
  showLive() {
    this.run = null;
    this.setPlayhead(null);
    this.cteChart.window = this.vChart.window = null;
    this.dirty = true;
    this.renderCaption();
  }

  renderCaption() {
    this.caption.textContent = this.run ? `charts: ${this.run.label}` : 'charts: the current run, live';
  }

  /** What the charts show, in numbers (for the browser tests). */
  summary() {
    const d = this.data();
    return {
      run: !!this.run, samples: d.t.length, tEnd: d.t[d.t.length - 1] ?? null, vWindow: this.vChart.shown(),
      playhead: [this.cteChart.playheadT, this.vChart.playheadT],
      vSeries: this.vChart.series.map((s) => ({ name: s.name, visible: s.visible, points: s.t.length })),
    };
  }

  /** The data drawn now. */
  data() {
    return this.run || this.live;
  }

  draw(force = false) {
    if (!this.dirty && !force) return;
    this.dirty = false;
    const d = this.data();
    const mean = windowAverage(d.t, d.vMeas, AVERAGE_S);
    this.cteChart.setData([{ t: d.t, v: d.cte }]);
    this.vChart.setData([{ t: d.t, v: d.vMeas }, mean, { t: d.t, v: d.vCmd }]);
    this.cteChart.draw();
    this.vChart.draw();
  }
}
