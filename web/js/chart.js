// A time-series chart on a canvas: a rolling window of samples, with horizontal reference
// lines (v_r, v_max) and a legend, redrawn on demand.

export class TimeChart {
  constructor(canvas, { title, unit, series, windowS = 60 }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.title = title;
    this.unit = unit;
    this.series = series; // [{ name, color }]
    this.windowS = windowS;
    this.samples = []; // [t, ...values]
    this.lines = []; // [{ name, value, color }]
  }

  add(t, values) {
    const last = this.samples[this.samples.length - 1];
    if (last && t < last[0]) this.samples = []; // robot clock restarted
    this.samples.push([t, ...values]);
    const cutoff = t - this.windowS;
    let drop = 0;
    while (drop < this.samples.length && this.samples[drop][0] < cutoff) drop++;
    if (drop) this.samples.splice(0, drop);
  }

  clear() {
    this.samples = [];
  }

  draw() {
    const rect = this.canvas.getBoundingClientRect();
    const ratio = window.devicePixelRatio || 1;
    const w = rect.width, h = rect.height;
    if (this.canvas.width !== Math.round(w * ratio) || this.canvas.height !== Math.round(h * ratio)) {
      this.canvas.width = Math.round(w * ratio); this.canvas.height = Math.round(h * ratio);
    }
    const ctx = this.ctx;
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const left = 48, right = 10, top = 22, bottom = 24;
    const pw = w - left - right, ph = h - top - bottom;
    const t1 = this.samples.length ? this.samples[this.samples.length - 1][0] : this.windowS;
    const t0 = Math.max(0, t1 - this.windowS);
    let vmax = Math.max(1, ...this.lines.map((l) => l.value));
    for (const s of this.samples) for (let i = 1; i < s.length; i++) if (Number.isFinite(s[i])) vmax = Math.max(vmax, s[i]);
    vmax *= 1.15;
    const x = (t) => left + ((t - t0) / Math.max(1e-6, t1 - t0)) * pw;
    const y = (v) => top + ph - (v / vmax) * ph;
    ctx.font = '11px system-ui, sans-serif';
    ctx.fillStyle = '#1f2430';
    ctx.fillText(`${this.title} (${this.unit})`, left, 14);
    ctx.strokeStyle = '#eceef2'; ctx.lineWidth = 1; ctx.fillStyle = '#6b7280';
    for (let i = 0; i <= 4; i++) {
      const v = (vmax / 4) * i;
      ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(left + pw, y(v)); ctx.stroke();
      ctx.fillText(v.toFixed(v < 10 ? 1 : 0), 4, y(v) + 4);
    }
    for (let i = 0; i <= 5; i++) {
      const t = t0 + ((t1 - t0) / 5) * i;
      ctx.fillText(`${t.toFixed(0)} s`, x(t) - 10, h - 6);
    }
    this.lines.forEach((line, k) => {
      ctx.strokeStyle = line.color; ctx.setLineDash([5, 4]);
      ctx.beginPath(); ctx.moveTo(left, y(line.value)); ctx.lineTo(left + pw, y(line.value)); ctx.stroke();
      ctx.setLineDash([]);
      // Labels alternate ends so lines close together (v_r, v_max) stay readable.
      ctx.fillStyle = line.color;
      ctx.fillText(`${line.name} ${line.value}`, k % 2 ? left + pw - 70 : left + 4, y(line.value) - 3);
    });
    this.series.forEach((series, k) => {
      ctx.strokeStyle = series.color; ctx.lineWidth = 1.5;
      ctx.beginPath();
      let started = false;
      for (const s of this.samples) {
        const v = s[k + 1];
        if (!Number.isFinite(v)) { started = false; continue; }
        if (started) ctx.lineTo(x(s[0]), y(v)); else { ctx.moveTo(x(s[0]), y(v)); started = true; }
      }
      ctx.stroke();
      ctx.fillStyle = series.color;
      ctx.fillText(series.name, left + 150 + k * 110, 14);
    });
  }
}
