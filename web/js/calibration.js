// The odometry calibration panel (UMBmark, docs/API.md "Odometry calibration"): begin a
// calibration where the robot stands, drive each run, enter where the robot really stopped
// (with a drawing of the squares, the start mark and the two tapes to lay; an emulated robot's
// true pose fills it in), then the result and Apply. The daemon keeps every step; the panel shows the picked robot's latest
// calibration and follows a run under way until it ends.

const SVG = 'http://www.w3.org/2000/svg';
/** How often a run under way is looked at, ms. */
const POLL_MS = 300;

function svg(name, attributes, text) {
  const element = document.createElementNS(SVG, name);
  for (const [key, value] of Object.entries(attributes)) element.setAttribute(key, value);
  if (text !== undefined) element.textContent = text;
  return element;
}

const turning = { cw: 'clockwise', ccw: 'counter-clockwise' };

/** What the operator does now, in words, for calibration `c`. */
export function stepText(c) {
  const next = c.next;
  if (!next) return `Applied: the robot runs with the corrected geometry. Begin another calibration to measure the correction.`;
  switch (next.action) {
    case 'run': return `Run ${next.run} of ${c.total_runs} (${turning[next.direction]}): set the robot on the start mark, facing the arrow, then drive it.`;
    case 'wait': return `Run ${next.run} of ${c.total_runs} (${turning[next.direction]}) is driving…`;
    case 'measure': return `Run ${next.run} of ${c.total_runs} ended. Measure where the robot's axle midpoint stopped: x from the left wall, y from the bottom wall (mm).`;
    default: return 'Every run is measured: the result is below. Apply sets the corrected wheel diameters and track width on the robot.';
  }
}

/** The drawing of what to measure: the arena, both squares (the next run's bold), the start
 * mark with its heading, and, while measuring, the robot's believed end with the two tapes. */
export function drawing(c) {
  const { width, height } = c.arena;
  const pad = Math.max(width, height) * 0.04;
  const root = svg('svg', {
    viewBox: `${-pad} ${-pad} ${width + 2 * pad} ${height + 2 * pad}`,
    role: 'img', 'aria-labelledby': 'calibration-drawing-title', class: 'calibration-drawing',
  });
  root.append(svg('title', { id: 'calibration-drawing-title' }, 'What to measure: the squares, the start mark and the tapes from the walls to where the robot stopped'));
  // The arena's y runs up; the drawing's down.
  const flip = svg('g', { transform: `translate(0 ${height}) scale(1 -1)` });
  root.append(flip);
  const stroke = Math.max(width, height) / 250;
  flip.append(svg('rect', { x: 0, y: 0, width, height, fill: '#fff', stroke: '#4b5563', 'stroke-width': stroke }));
  const current = c.next?.direction;
  for (const direction of ['cw', 'ccw']) {
    const points = c.squares[direction].map((p) => `${p.x},${p.y}`).join(' ');
    flip.append(svg('polyline', {
      points, fill: 'none', stroke: direction === 'cw' ? '#1d4ed8' : '#7c3aed',
      'stroke-width': direction === current ? 2.5 * stroke : stroke, 'stroke-dasharray': direction === current ? '' : `${4 * stroke}`,
      'data-direction': direction,
    }));
  }
  const s = c.start, r = 37;
  const tip = { x: s.x + 2 * r * Math.cos(s.theta), y: s.y + 2 * r * Math.sin(s.theta) };
  flip.append(svg('circle', { cx: s.x, cy: s.y, r, fill: 'none', stroke: '#15803d', 'stroke-width': 1.5 * stroke, 'data-part': 'start' }));
  flip.append(svg('line', { x1: s.x, y1: s.y, x2: tip.x, y2: tip.y, stroke: '#15803d', 'stroke-width': 1.5 * stroke }));
  const font = Math.max(width, height) / 28;
  const label = (x, y, text, part) => {
    const t = svg('text', { x, y: height - y, 'font-size': font, fill: '#1f2430', 'data-part': part }, text);
    root.append(t);
  };
  label(s.x + r, s.y - 1.6 * r, 'start mark', 'start-label');
  if (c.next?.action === 'measure') {
    const b = c.next.believed;
    flip.append(svg('line', { x1: 0, y1: b.y, x2: b.x, y2: b.y, stroke: '#c2410c', 'stroke-width': stroke, 'stroke-dasharray': `${3 * stroke}`, 'data-part': 'tape-x' }));
    flip.append(svg('line', { x1: b.x, y1: 0, x2: b.x, y2: b.y, stroke: '#c2410c', 'stroke-width': stroke, 'stroke-dasharray': `${3 * stroke}`, 'data-part': 'tape-y' }));
    flip.append(svg('circle', { cx: b.x, cy: b.y, r: 3 * stroke, fill: '#c2410c' }));
    label(font / 2, b.y + font / 2, 'tape x', 'tape-x-label');
    label(b.x + font / 3, font / 2, 'tape y', 'tape-y-label');
  }
  return root;
}

const fixed = (value, digits) => (Number.isFinite(value) ? value.toFixed(digits) : '—');

/** The result's rows: [name, value] in the operator's units. */
export function resultRows(c) {
  const r = c.result;
  if (!r) return [];
  const rows = [
    ['E_max,syst (UMBmark figure)', `${fixed(r.e_max_syst_mm, 2)} mm`],
    ['E_d (right/left wheel diameter ratio error)', fixed(r.e_d, 5)],
    ['E_b (track width error)', fixed(r.e_b, 5)],
    ['α (turn error)', `${fixed(r.alpha_rad * 180 / Math.PI, 3)}°`],
    ['β (leg curvature)', `${fixed(r.beta_rad * 180 / Math.PI, 3)}°`],
    ['cw centroid', `(${fixed(r.cw.centroid.x, 1)}, ${fixed(r.cw.centroid.y, 1)}) mm`],
    ['ccw centroid', `(${fixed(r.ccw.centroid.x, 1)}, ${fixed(r.ccw.centroid.y, 1)}) mm`],
    ['right wheel diameter', `${fixed(r.current.right_wheel_diameter_mm, 3)} → ${fixed(r.corrected.right_wheel_diameter_mm, 3)} mm`],
    ['left wheel diameter', `${fixed(r.current.left_wheel_diameter_mm, 3)} → ${fixed(r.corrected.left_wheel_diameter_mm, 3)} mm`],
    ['track width', `${fixed(r.current.track_width_mm, 3)} → ${fixed(r.corrected.track_width_mm, 3)} mm`],
  ];
  if (c.comparison) {
    rows.unshift([`E_max,syst before → after calibration ${c.comparison.previous}`, `${fixed(c.comparison.before_mm, 2)} → ${fixed(c.comparison.after_mm, 2)} mm`]);
  }
  return rows;
}

/** The panel of the picked robot. */
export class CalibrationPanel {
  /** `arena()` gives the planner's arena; `onApplied(robot)` follows an applied correction. */
  constructor({ api, board, arena, onApplied }) {
    Object.assign(this, { api, board, arena, onApplied });
    this.robot = null;
    this.calibration = null;
    this.polling = null;
    const $ = (id) => document.getElementById(id);
    this.$ = $;
    $('calibration-begin').onclick = () => this.act(() => this.api('POST', `/api/robots/${this.robot}/calibrations`, {
      arena: this.arena(), side_mm: Number($('calibration-side').value), runs: Number($('calibration-runs').value),
    }));
    $('calibration-run').onclick = () => this.act(() => this.api('POST', `/api/calibrations/${this.calibration.id}/run`));
    $('calibration-measure').onsubmit = (event) => {
      event.preventDefault();
      this.act(() => this.api('POST', `/api/calibrations/${this.calibration.id}/measurement`, {
        x: Number($('calibration-x').value), y: Number($('calibration-y').value),
      }));
    };
    $('calibration-fill').onclick = async () => {
      try {
        const truth = await this.api('GET', `/api/robots/${this.robot}/true-pose`);
        $('calibration-x').value = truth.x.toFixed(1);
        $('calibration-y').value = truth.y.toFixed(1);
      } catch (error) {
        this.board.show(`the emulator's true pose: ${error.message}`, 'command');
      }
    };
    $('calibration-apply').onclick = async () => {
      const robot = this.robot;
      await this.act(() => this.api('POST', `/api/calibrations/${this.calibration.id}/apply`));
      if (this.calibration?.next === null) this.onApplied(robot);
    };
    this.render();
  }

  /** Runs a step; shows the calibration it answers, or the daemon's refusal. */
  async act(step) {
    this.board.on('command');
    const robot = this.robot;
    try {
      const calibration = await step();
      if (robot === this.robot) this.show(calibration);
    } catch (error) {
      this.board.show(`calibration: ${error.message}`, 'command');
    }
  }

  async setRobot(name) {
    this.robot = name;
    this.show(null);
    try {
      const all = await this.api('GET', `/api/robots/${name}/calibrations`);
      if (name === this.robot) this.show(all.at(-1) ?? null);
    } catch (error) {
      this.board.show(`calibrations of ${name}: ${error.message}`, 'command');
    }
  }

  show(calibration) {
    this.calibration = calibration;
    clearTimeout(this.polling);
    if (calibration?.next?.action === 'wait') {
      const { id } = calibration;
      this.polling = setTimeout(() => this.act(() => this.api('GET', `/api/calibrations/${id}`)), POLL_MS);
    }
    this.render();
  }

  render() {
    const $ = this.$, c = this.calibration, action = c?.next?.action;
    $('calibration-robot').textContent = this.robot ?? '';
    $('calibration-step').textContent = c ? `Calibration ${c.id}: ${stepText(c)}` : 'No calibration yet. Stand the robot where both squares fit, then begin.';
    $('calibration-note').textContent = c?.note ?? '';
    $('calibration-note').hidden = !c?.note;
    $('calibration-figure').replaceChildren(...(c ? [drawing(c)] : []));
    $('calibration-begin').textContent = `Begin on ${this.robot ?? 'the robot'}`;
    $('calibration-begin').disabled = !this.robot || action === 'wait';
    $('calibration-run').hidden = action !== 'run';
    $('calibration-run').textContent = action === 'run' ? `Drive run ${c.next.run} on ${this.robot}` : 'Drive';
    $('calibration-measure').hidden = action !== 'measure';
    if (action === 'measure') {
      $('calibration-x').value = '';
      $('calibration-y').value = '';
      // An emulated robot answers its true pose: offer it in place of the tape.
      const robot = this.robot;
      this.api('GET', `/api/robots/${robot}/true-pose`)
        .then(() => { if (robot === this.robot) $('calibration-fill').hidden = false; })
        .catch(() => { $('calibration-fill').hidden = true; });
    }
    $('calibration-apply').hidden = !c?.result;
    $('calibration-apply').textContent = `Apply to ${this.robot}`;
    const rows = resultRows(c ?? {});
    $('calibration-result').replaceChildren(...rows.map(([name, value]) => {
      const tr = document.createElement('tr');
      tr.append(Object.assign(document.createElement('th'), { scope: 'row', textContent: name }), Object.assign(document.createElement('td'), { textContent: value }));
      return tr;
    }));
    $('calibration-result').hidden = !rows.length;
  }
}
