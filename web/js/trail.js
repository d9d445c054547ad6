// A robot's driven trail, in segments: a new segment starts where the trail has a gap, so no
// false straight line joins the pose before an outage or a reboot to the one after it. A gap is
// a link loss or reboot (said by the caller with `breakHere`), robot time going backwards (a
// reboot), no sample for `maxSilenceMs` of receive time, or a jump of more than `maxJumpMm`
// between two samples (a pose set by hand). Bounded: the oldest points go first. Pure.

export class Trail {
  constructor({ maxPoints = 20000, maxSilenceMs = 1500, maxJumpMm = 200, minStepMm = 0.5 } = {}) {
    Object.assign(this, { maxPoints, maxSilenceMs, maxJumpMm, minStepMm });
    this.clear();
  }

  /** Forgets every point. */
  clear() {
    this.segments = [];
    this.count = 0;
    this.last = null;
    this.broken = true;
  }

  /** Starts a new segment at the next sample. */
  breakHere() {
    this.broken = true;
  }

  /** Adds the sample at `(x, y)`, robot time `tMs`, received at `receivedMs` (any clock). */
  add(x, y, tMs, receivedMs) {
    const last = this.last;
    const gap = this.broken || !last
      || tMs < last.tMs
      || receivedMs - last.receivedMs > this.maxSilenceMs
      || Math.hypot(x - last.x, y - last.y) > this.maxJumpMm;
    if (!gap && Math.hypot(x - last.x, y - last.y) < this.minStepMm) {
      this.last = { ...last, tMs, receivedMs };
      return;
    }
    if (gap) this.segments.push([]);
    this.segments[this.segments.length - 1].push({ x, y });
    this.count++;
    this.last = { x, y, tMs, receivedMs };
    this.broken = false;
    while (this.count > this.maxPoints) {
      const first = this.segments[0];
      first.shift();
      this.count--;
      if (!first.length) this.segments.shift();
    }
  }
}
