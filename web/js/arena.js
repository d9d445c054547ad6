// The arena view: world millimetres (y up) on a canvas, with grid, scale bar, pan, zoom and
// fit; draws the planner's table and its obstacles (numbered, with their clearance zone), the
// robot's mission, the unsent edit over it, a finished run's track and its replay, and every
// robot of the daemon with its trail, name, heading and link state.

import { fitView, obstacleCentre } from './geometry.js';

const ROBOT_RADIUS_MM = 37;
const COLORS = {
  mission: '#1d4ed8', draft: '#c2410c', run: '#7c3aed', trail: '#15803d', trailDim: 'rgba(21,128,61,.3)',
  stale: '#9ca3af', text: '#1f2430',
};
/** Link state colours of the robots. */
export const LINK_COLORS = { connected: '#15803d', connecting: '#6b7280', lost: '#b45309', error: '#b91c1c' };

export class ArenaView {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.scale = 1; // px per mm
    this.originX = 0; // screen px of world x = 0
    this.originY = 0; // screen px of world y = 0
    this.fitted = false;
    this.width = 0;
    this.height = 0;
    this.labels = []; // the robots' names as last drawn, for the browser tests
    this.numbers = 0; // waypoint numbers last drawn, for the browser tests
  }

  /** Takes the canvas's laid-out size; answers true if it has one. */
  resize() {
    const rect = this.canvas.getBoundingClientRect();
    const ratio = window.devicePixelRatio || 1;
    this.canvas.width = Math.max(1, Math.round(rect.width * ratio));
    this.canvas.height = Math.max(1, Math.round(rect.height * ratio));
    this.ratio = ratio;
    this.width = rect.width;
    this.height = rect.height;
    return rect.width > 0 && rect.height > 0;
  }

  toScreen(p) {
    return { x: this.originX + p.x * this.scale, y: this.originY - p.y * this.scale };
  }

  toWorld(sx, sy) {
    return { x: (sx - this.originX) / this.scale, y: (this.originY - sy) / this.scale };
  }

  /** Zooms by `factor` around screen point (sx, sy). */
  zoomAt(sx, sy, factor) {
    const world = this.toWorld(sx, sy);
    this.scale = Math.min(50, Math.max(0.001, this.scale * factor));
    this.originX = sx - world.x * this.scale;
    this.originY = sy + world.y * this.scale;
  }

  pan(dx, dy) {
    this.originX += dx;
    this.originY += dy;
  }

  /** Fits the view to `box` (world mm). */
  fit(box) {
    const margin = Math.min(40, Math.max(12, Math.min(this.width, this.height) * 0.06));
    Object.assign(this, fitView(box, this.width, this.height, { margin }));
    this.fitted = true;
  }

  /** Index of the waypoint of `points` within `px` pixels of screen point (sx, sy), or null. */
  hit(points, sx, sy, px = 9) {
    for (let i = points.length - 1; i >= 0; i--) {
      const s = this.toScreen(points[i]);
      if (Math.hypot(s.x - sx, s.y - sy) <= px) return i;
    }
    return null;
  }

  gridStep() {
    const raw = 80 / this.scale;
    const pow = 10 ** Math.floor(Math.log10(raw));
    return [1, 2, 5, 10].map((m) => m * pow).find((s) => s >= raw) || 10 * pow;
  }

  drawGrid(ctx) {
    const step = this.gridStep();
    const topLeft = this.toWorld(0, 0), bottomRight = this.toWorld(this.width, this.height);
    ctx.lineWidth = 1;
    ctx.font = '11px system-ui, sans-serif';
    ctx.fillStyle = '#6b7280';
    for (let x = Math.floor(topLeft.x / step) * step; x <= bottomRight.x; x += step) {
      const s = this.toScreen({ x, y: 0 });
      ctx.strokeStyle = x === 0 ? '#b9bfca' : '#eceef2';
      ctx.beginPath(); ctx.moveTo(s.x, 0); ctx.lineTo(s.x, this.height); ctx.stroke();
      ctx.fillText(`${+x.toFixed(3)}`, s.x + 2, this.height - 4);
    }
    for (let y = Math.floor(bottomRight.y / step) * step; y <= topLeft.y; y += step) {
      const s = this.toScreen({ x: 0, y });
      ctx.strokeStyle = y === 0 ? '#b9bfca' : '#eceef2';
      ctx.beginPath(); ctx.moveTo(0, s.y); ctx.lineTo(this.width, s.y); ctx.stroke();
      ctx.fillText(`${+y.toFixed(3)}`, 2, s.y - 2);
    }
    const barPx = step * this.scale;
    const bx = this.width - barPx - 20, by = this.height - 20;
    ctx.strokeStyle = COLORS.text; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(bx, by); ctx.lineTo(bx + barPx, by); ctx.moveTo(bx, by - 4); ctx.lineTo(bx, by + 4); ctx.moveTo(bx + barPx, by - 4); ctx.lineTo(bx + barPx, by + 4); ctx.stroke();
    ctx.fillStyle = COLORS.text;
    ctx.fillText(`${step} mm`, bx + barPx / 2 - 16, by - 6);
  }

  /** The planner's table: x in [0, width], y in [0, height], outlined and labelled. */
  drawTable(ctx, arena) {
    if (!(arena?.width > 0 && arena?.height > 0)) return;
    const a = this.toScreen({ x: 0, y: arena.height }), b = this.toScreen({ x: arena.width, y: 0 });
    ctx.fillStyle = 'rgba(37,99,235,.04)';
    ctx.fillRect(a.x, a.y, b.x - a.x, b.y - a.y);
    ctx.strokeStyle = '#1f2430'; ctx.lineWidth = 2;
    ctx.strokeRect(a.x, a.y, b.x - a.x, b.y - a.y);
    ctx.fillStyle = COLORS.text; ctx.font = '12px system-ui, sans-serif';
    ctx.fillText(`arena ${arena.width} × ${arena.height} mm`, a.x + 4, a.y - 6);
  }

  polyline(ctx, points, style, width, dash = []) {
    if (points.length < 2) return;
    ctx.strokeStyle = style; ctx.lineWidth = width; ctx.setLineDash(dash);
    ctx.beginPath();
    points.forEach((p, i) => { const s = this.toScreen(p); if (i) ctx.lineTo(s.x, s.y); else ctx.moveTo(s.x, s.y); });
    ctx.stroke();
    ctx.setLineDash([]);
  }

  /** Draws `points` as dots; numbered, a number is left out where it would overlap one already
   * written (the first, the last, the selected and the target are always written). Answers how
   * many numbers were written. */
  waypoints(ctx, points, color, { numbered = false, label = String, selected = null, target = null, radius = 4.5 } = {}) {
    ctx.font = 'bold 12px system-ui, sans-serif';
    const written = [];
    const order = [...points.keys()].sort((a, b) => Number(this.mustNumber(b, points, selected, target)) - Number(this.mustNumber(a, points, selected, target)));
    for (const i of points.keys()) {
      const s = this.toScreen(points[i]);
      ctx.fillStyle = i === target ? '#b91c1c' : color;
      ctx.beginPath(); ctx.arc(s.x, s.y, i === selected ? radius + 2.5 : radius, 0, 2 * Math.PI); ctx.fill();
      if (i === selected) { ctx.strokeStyle = '#111'; ctx.lineWidth = 2; ctx.stroke(); }
    }
    if (!numbered) return 0;
    for (const i of order) {
      const s = this.toScreen(points[i]);
      const text = label(i);
      const box = { x: s.x + 7, y: s.y - 7, w: ctx.measureText(text).width };
      const overlaps = written.some((b) => box.x < b.x + b.w + 2 && b.x < box.x + box.w + 2 && Math.abs(b.y - box.y) < 13);
      if (overlaps && !this.mustNumber(i, points, selected, target)) continue;
      written.push(box);
      ctx.lineWidth = 3; ctx.strokeStyle = '#fff';
      ctx.strokeText(text, box.x, box.y);
      ctx.fillStyle = color; ctx.fillText(text, box.x, box.y);
    }
    return written.length;
  }

  /** Whether waypoint `i`'s number is written however crowded the path is. */
  mustNumber(i, points, selected, target) {
    return i === 0 || i === points.length - 1 || i === selected || i === target;
  }

  obstaclePath(ctx, o, grow = 0) {
    ctx.beginPath();
    if (o.circle) {
      const s = this.toScreen(o.circle);
      ctx.arc(s.x, s.y, (o.circle.r + grow) * this.scale, 0, 2 * Math.PI);
    } else if (o.rect) {
      const a = this.toScreen({ x: o.rect.x0 - grow, y: o.rect.y1 + grow }), b = this.toScreen({ x: o.rect.x1 + grow, y: o.rect.y0 - grow });
      if (grow > 0) ctx.roundRect(a.x, a.y, b.x - a.x, b.y - a.y, grow * this.scale);
      else ctx.rect(a.x, a.y, b.x - a.x, b.y - a.y);
    } else if (o.polygon) {
      o.polygon.points.forEach((p, i) => { const s = this.toScreen(p); if (i) ctx.lineTo(s.x, s.y); else ctx.moveTo(s.x, s.y); });
      ctx.closePath();
    }
  }

  obstacle(ctx, o, index, { selected = false, clearance = 0 } = {}) {
    if (clearance > 0) {
      this.obstaclePath(ctx, o, clearance);
      ctx.strokeStyle = 'rgba(185,28,28,.45)'; ctx.lineWidth = 1; ctx.setLineDash([4, 3]); ctx.stroke(); ctx.setLineDash([]);
    }
    this.obstaclePath(ctx, o);
    ctx.fillStyle = selected ? 'rgba(185,28,28,.35)' : 'rgba(75,85,99,.35)';
    ctx.fill();
    ctx.strokeStyle = selected ? '#b91c1c' : '#4b5563'; ctx.lineWidth = selected ? 2.5 : 1; ctx.stroke();
    if (index !== null) {
      // Boxed and marked #, unlike a waypoint's number.
      const c = this.toScreen(obstacleCentre(o));
      const text = `#${index}`;
      ctx.font = 'italic 12px system-ui, sans-serif';
      const w = ctx.measureText(text).width + 8;
      ctx.fillStyle = '#fff'; ctx.strokeStyle = '#4b5563'; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.roundRect(c.x - w / 2, c.y - 9, w, 17, 3); ctx.fill(); ctx.stroke();
      ctx.fillStyle = COLORS.text; ctx.textAlign = 'center';
      ctx.fillText(text, c.x, c.y + 4);
      ctx.textAlign = 'start';
    }
  }

  /** Where a robot's name goes by default. */
  labelAt(r) {
    const s = this.toScreen(r.pose);
    const radius = Math.max(6, ROBOT_RADIUS_MM * this.scale);
    return { x: s.x + radius + 4, y: s.y + radius + 12 };
  }

  robot(ctx, r) {
    const s = this.toScreen(r.pose);
    const radius = Math.max(6, ROBOT_RADIUS_MM * this.scale);
    const color = r.color || (r.stale ? COLORS.stale : LINK_COLORS[r.link] || LINK_COLORS.connecting);
    ctx.globalAlpha = r.ghost ? 0.8 : 1;
    ctx.fillStyle = `${color}33`;
    ctx.strokeStyle = color;
    ctx.lineWidth = r.picked ? 3 : 1.5;
    ctx.setLineDash(r.ghost ? [3, 3] : []);
    ctx.beginPath(); ctx.arc(s.x, s.y, radius, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(s.x, s.y); ctx.lineTo(s.x + Math.cos(r.pose.theta) * radius * 1.4, s.y - Math.sin(r.pose.theta) * radius * 1.4); ctx.stroke();
    ctx.setLineDash([]);
    if (r.label) this.name(ctx, r.label, this.labelAt(r), r.picked);
    ctx.globalAlpha = 1;
  }

  /** Writes a robot's `text` at `at`, white-edged. */
  name(ctx, text, at, bold) {
    ctx.font = `${bold ? 'bold ' : ''}12px system-ui, sans-serif`;
    ctx.lineWidth = 3; ctx.strokeStyle = '#fff';
    ctx.strokeText(text, at.x, at.y);
    ctx.fillStyle = COLORS.text; ctx.fillText(text, at.x, at.y);
  }

  /** The robots' names: robots standing together (within a robot's radius on the screen) share
   * one label naming them all, the picked one first; a label moves down past other labels and
   * past other robots' circles. Answers the labels drawn, `{text, x, y}`. */
  names(ctx, robots) {
    const radius = Math.max(6, ROBOT_RADIUS_MM * this.scale);
    const groups = [];
    for (const r of [...robots].sort((a, b) => Number(b.picked) - Number(a.picked))) {
      const s = this.toScreen(r.pose);
      const group = groups.find((g) => Math.hypot(g.s.x - s.x, g.s.y - s.y) < radius);
      if (group) group.names.push(r.label);
      else groups.push({ s, lead: r, names: [r.label] });
    }
    const drawn = [];
    for (const g of groups) {
      const text = g.names.join(' + ');
      ctx.font = `${g.lead.picked ? 'bold ' : ''}12px system-ui, sans-serif`;
      const width = ctx.measureText(text).width;
      const at = this.labelAt(g.lead);
      const clashes = () => drawn.some((l) => at.x < l.x + l.width && l.x < at.x + width && Math.abs(l.y - at.y) < 13)
        || groups.some((o) => o !== g && at.x - 2 < o.s.x + radius && o.s.x - radius < at.x + width && at.y > o.s.y - radius && at.y - 12 < o.s.y + radius);
      for (let tries = 0; clashes() && tries < 20; tries++) at.y += 13;
      this.name(ctx, text, at, g.lead.picked);
      drawn.push({ text, x: at.x, y: at.y, width });
    }
    return drawn;
  }

  /** Draws everything in `scene` (see main.js). */
  draw(scene) {
    const ctx = this.ctx;
    ctx.setTransform(this.ratio, 0, 0, this.ratio, 0, 0);
    ctx.clearRect(0, 0, this.width, this.height);
    this.drawGrid(ctx);
    this.drawTable(ctx, scene.arena);
    scene.obstacles.forEach((o, i) => this.obstacle(ctx, o, i, { selected: i === scene.selectedObstacle, clearance: scene.clearance }));
    if (scene.preview) this.obstacle(ctx, scene.preview, null, { clearance: scene.clearance });
    const run = scene.run;
    const mission = scene.mission;
    const modified = scene.draftState === 'modified' || scene.draftState === 'new';
    this.polyline(ctx, mission, COLORS.mission, modified ? 1.5 : 2.5);
    // The trails over the mission's line, so the driven path shows where it follows it.
    for (const r of scene.robots) {
      const style = run ? COLORS.trailDim : r.stale ? COLORS.stale : r.picked ? COLORS.trail : `${LINK_COLORS[r.link] || COLORS.stale}99`;
      for (const segment of r.segments) this.polyline(ctx, segment, style, r.picked ? 2 : 1.5);
    }
    if (scene.target !== null && mission[scene.target] && scene.dT) {
      const s = this.toScreen(mission[scene.target]);
      ctx.strokeStyle = 'rgba(185,28,28,.6)'; ctx.lineWidth = 1.5; ctx.setLineDash([3, 3]);
      ctx.beginPath(); ctx.arc(s.x, s.y, scene.dT * this.scale, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
    }
    this.numbers = this.waypoints(ctx, mission, COLORS.mission, { numbered: !modified, label: scene.missionLabel, target: scene.target, radius: modified ? 3.5 : 4.5, selected: modified ? null : scene.selected });
    if (modified) {
      this.polyline(ctx, scene.draft, COLORS.draft, 3, [8, 4]);
      this.numbers = this.waypoints(ctx, scene.draft, COLORS.draft, { numbered: true, label: scene.draftLabel, selected: scene.selected, radius: 5 });
    }
    if (scene.stroke) this.polyline(ctx, scene.stroke, COLORS.draft, 1.5);
    if (scene.cursor) {
      const c = this.toScreen(scene.cursor);
      ctx.strokeStyle = COLORS.text; ctx.lineWidth = 1.5;
      ctx.beginPath(); ctx.moveTo(c.x - 10, c.y); ctx.lineTo(c.x + 10, c.y); ctx.moveTo(c.x, c.y - 10); ctx.lineTo(c.x, c.y + 10); ctx.stroke();
    }
    if (run) {
      this.polyline(ctx, run.mission, 'rgba(124,58,237,.5)', 2, [4, 4]);
      this.polyline(ctx, run.track, COLORS.run, run.replay ? 1.5 : 3);
      if (run.replay) {
        this.polyline(ctx, run.replay.done, COLORS.run, 3.5);
        this.robot(ctx, { pose: run.replay.pose, color: COLORS.run, label: `replay ${run.replay.t.toFixed(1)} s`, ghost: true, picked: true });
      }
    }
    // The picked robot on top; the names after every robot, clear of them.
    const placed = scene.robots.filter((r) => r.pose);
    for (const r of placed) if (!r.picked) this.robot(ctx, { ...r, label: null });
    for (const r of placed) if (r.picked) this.robot(ctx, { ...r, label: null });
    this.labels = this.names(ctx, placed);
  }
}
