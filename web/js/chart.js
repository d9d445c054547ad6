// A time chart on a canvas: series of (time, value) drawn in order (the last on top), fixed
// reference lines (v_r, v_max), a time window that follows the data until the operator zooms
// (wheel, + / −) or pans (drag, ← / →), and is reset by a double click or 0; hovering shows
// every visible series' value at that time, drawn and written to `readout`. A gap in the
// samples (a pause, an outage) breaks the lines.

import { nearest, panWindow, ticks, valueRange, visibleRange, zoomWindow } from './series.js';

/** Samples further apart than this (s: a pause, an outage) are not joined by a line. */
const MAX_GAP_S = 1;

export class TimeChart {
  constructor(canvas, readout, { title, unit }) {
    Object.assign(this, { canvas, readout, title, unit });
    this.ctx = canvas.getContext('2d');
    this.series = []; // [{ name, color, width, t: [], v: [], visible }]
    this.lines = []; // [{ name, value, color, dash, below }]: reference lines, named
    this.window = null; // [t0, t1] chosen by the operator, or null to follow the data
    this.hoverT = null;
    this.playheadT = null; // the replay's time, s, drawn as a line
    this.drag = null;
    this.onChange = () => {};
    canvas.addEventListener('wheel', (e) => {
      e.preventDefault();
      this.zoom(e.deltaY < 0 ? 1.25 : 0.8, this.timeAt(e.offsetX));
    }, { passive: false });
    canvas.addEventListener('pointerdown', (e) => { canvas.setPointerCapture(e.pointerId); this.drag = { x: e.offsetX }; });
    canvas.addEventListener('pointermove', (e) => {
      if (this.drag) {
        const [t0, t1] = this.shown();
        const dt = ((this.drag.x - e.offsetX) / Math.max(1, this.plot().w)) * (t1 - t0);
        this.drag = { x: e.offsetX };
        if (dt) { this.window = panWindow([t0, t1], dt, this.limits()); }
      }
      this.hoverT = this.timeAt(e.offsetX);
      this.onChange();
    });
    canvas.addEventListener('pointerup', () => { this.drag = null; });
    canvas.addEventListener('pointerleave', () => { this.hoverT = null; this.onChange(); });
    canvas.addEventListener('dblclick', () => this.reset());
    canvas.addEventListener('keydown', (e) => {
      const [t0, t1] = this.shown();
      const keys = {
        '+': () => this.zoom(1.25, (t0 + t1) / 2), '=': () => this.zoom(1.25, (t0 + t1) / 2), '-': () => this.zoom(0.8, (t0 + t1) / 2),
        ArrowLeft: () => { this.window = panWindow([t0, t1], -(t1 - t0) / 5, this.limits()); }, ArrowRight: () => { this.window = panWindow([t0, t1], (t1 - t0) / 5, this.limits()); },
        0: () => this.reset(),
      };
      if (keys[e.key]) { e.preventDefault(); e.stopPropagation(); keys[e.key](); this.onChange(); }
    });
  }

  /** The time range of the data, from 0. */
  limits() {
    let end = 1;
    for (const s of this.series) if (s.t.length) end = Math.max(end, s.t[s.t.length - 1]);
    return [0, end];
  }

  /** The time window drawn: the operator's, or the whole data. */
  shown() {
    return this.window || this.limits();
  }

  zoom(factor, at) {
    this.window = zoomWindow(this.shown(), at, factor, this.limits());
    this.onChange();
  }

  /** Back to following the data. */
  reset() {
    this.window = null;
    this.onChange();
  }

  /** Shows `series` (each `{t, v}`) in the chart's series order. */
  setData(data) {
    data.forEach((d, i) => { if (this.series[i]) Object.assign(this.series[i], { t: d.t, v: d.v }); });
  }

  clear() {
    for (const s of this.series) { s.t = []; s.v = []; }
    this.window = null;
  }

  setVisible(index, visible) {
    this.series[index].visible = visible;
    this.onChange();
  }

  plot() {
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    const left = 44, right = 10, top = 20, bottom = 22;
    return { left, top, w: Math.max(1, w - left - right), h: Math.max(1, h - top - bottom), width: w, height: h };
  }

  timeAt(px) {
    const { left, w } = this.plot();
    const [t0, t1] = this.shown();
    return t0 + ((px - left) / w) * (t1 - t0);
  }

  /** The hovered time and each visible series' value there (nearest sample), or null. */
  hovered() {
    if (this.hoverT === null) return null;
    const values = this.series.filter((s) => s.visible && s.t.length).map((s) => {
      const i = nearest(s.t, this.hoverT);
      return { name: s.name, color: s.color, value: s.v[i] };
    });
    return { t: this.hoverT, values };
  }

  draw() {
    const ratio = window.devicePixelRatio || 1;
    const { left, top, w: pw, h: ph, width, height } = this.plot();
    if (this.canvas.width !== Math.round(width * ratio) || this.canvas.height !== Math.round(height * ratio)) {
      this.canvas.width = Math.round(width * ratio); this.canvas.height = Math.round(height * ratio);
    }
    const ctx = this.ctx;
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    ctx.clearRect(0, 0, width, height);
    const [t0, t1] = this.shown();
    const ranges = this.series.map((s) => visibleRange(s.t, t0, t1));
    const [lo, hi] = valueRange(this.series.flatMap((s, i) => (s.visible ? [[s.v, ...ranges[i]]] : [])), this.lines.map((l) => l.value));
    const x = (t) => left + ((t - t0) / Math.max(1e-9, t1 - t0)) * pw;
    const y = (v) => top + ph - ((v - lo) / (hi - lo)) * ph;
    ctx.font = '11px system-ui, sans-serif';
    ctx.fillStyle = '#1f2430';
    ctx.fillText(`${this.title} (${this.unit})${this.window ? ' · zoomed (double-click: all)' : ''}`, left, 13);
    ctx.strokeStyle = '#eceef2'; ctx.lineWidth = 1; ctx.fillStyle = '#4b5563';
    for (const v of ticks(lo, hi, Math.max(2, Math.floor(ph / 28)))) {
      ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(left + pw, y(v)); ctx.stroke();
      ctx.fillText(`${+v.toFixed(2)}`, 4, y(v) + 4);
    }
    for (const t of ticks(t0, t1, Math.max(2, Math.floor(pw / 70)))) {
      ctx.beginPath(); ctx.moveTo(x(t), top); ctx.lineTo(x(t), top + ph); ctx.stroke();
      ctx.fillText(`${+t.toFixed(2)} s`, x(t) - 10, height - 6);
    }
    ctx.save();
    ctx.beginPath(); ctx.rect(left, top, pw, ph); ctx.clip();
    this.lines.forEach((line, k) => {
      ctx.strokeStyle = line.color; ctx.setLineDash(line.dash || [5, 4]); ctx.lineWidth = 1.5;
      ctx.beginPath(); ctx.moveTo(left, y(line.value)); ctx.lineTo(left + pw, y(line.value)); ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = line.color;
      ctx.fillText(`${line.name} ${line.value}`, k % 2 ? left + pw - 70 : left + 4, y(line.value) + (line.below ? 12 : -3));
    });
    this.series.forEach((s, k) => {
      if (!s.visible) return;
      const [i0, i1] = ranges[k];
      ctx.strokeStyle = s.color; ctx.lineWidth = s.width || 1.5;
      ctx.beginPath();
      let started = false;
      for (let i = i0; i < i1; i++) {
        const v = s.v[i];
        if (!Number.isFinite(v)) { started = false; continue; }
        if (i > 0 && s.t[i] - s.t[i - 1] > MAX_GAP_S) started = false;
        if (started) ctx.lineTo(x(s.t[i]), y(v)); else { ctx.moveTo(x(s.t[i]), y(v)); started = true; }
      }
      ctx.stroke();
    });
    if (this.playheadT !== null && this.playheadT >= t0 && this.playheadT <= t1) {
      ctx.strokeStyle = '#7c3aed'; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(x(this.playheadT), top); ctx.lineTo(x(this.playheadT), top + ph); ctx.stroke();
    }
    const hover = this.hovered();
    let text = '';
    if (hover && hover.t >= t0 && hover.t <= t1) {
      ctx.strokeStyle = '#1f2430'; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.moveTo(x(hover.t), top); ctx.lineTo(x(hover.t), top + ph); ctx.stroke();
      text = [`t ${hover.t.toFixed(2)} s`, ...hover.values.map((v) => `${v.name} ${Number.isFinite(v.value) ? v.value.toFixed(1) : '—'}`)].join(' · ');
      const boxW = Math.min(pw, ctx.measureText(text).width + 10);
      const bx = Math.min(left + pw - boxW, Math.max(left, x(hover.t) + 6));
      ctx.fillStyle = 'rgba(255,255,255,.92)'; ctx.fillRect(bx, top + 2, boxW, 16);
      ctx.fillStyle = '#1f2430'; ctx.fillText(text, bx + 5, top + 14);
    }
    ctx.restore();
    if (this.readout.textContent !== text) this.readout.textContent = text;
  }
}
