// The planner's setup and the planner: the arena (the table the planner keeps the robot on),
// the obstacles (numbered as the planner's errors number them; one can be selected and
// deleted), the margin, and Plan (`POST /api/plan`): from the picked robot's position by
// default, else from the first waypoint, to the last waypoint. The setup is kept across a
// reload (drafts.js); an obstacle removed or replaced comes back with the message's Undo.

import { api } from './api.js';
import { ROBOT_RADIUS_MM } from './geometry.js';

const $ = (id) => document.getElementById(id);

/** The paper's setup (docs/API.md, Planning). */
const PAPER_OBSTACLES = [
  { circle: { x: 330, y: 520, r: 110 } },
  { rect: { x0: 420, y0: 760, x1: 1000, y1: 860 } },
  { rect: { x0: 0, y0: 1040, x1: 560, y1: 1120 } },
  { polygon: { points: [{ x: 650, y: 1180 }, { x: 820, y: 1230 }, { x: 760, y: 1320 }] } },
];

/** An obstacle in words: "circle (330, 520) r 110". */
export function describeObstacle(o) {
  if (o.circle) return `circle (${o.circle.x}, ${o.circle.y}) r ${o.circle.r}`;
  if (o.rect) return `rect (${o.rect.x0}, ${o.rect.y0})–(${o.rect.x1}, ${o.rect.y1})`;
  return `polygon of ${o.polygon.points.length} vertices`;
}

export class Planner {
  /** `onPlaced` is told when obstacles are placed (drawn, or the example's put in). */
  constructor({ editor, board, store, robot, onChange, onPlaced }) {
    Object.assign(this, { editor, board, store, robot, onChange, onPlaced });
    const kept = store.planner();
    this.obstacles = kept?.obstacles ?? [];
    if (kept?.arena) { $('arena-width').value = kept.arena.width; $('arena-height').value = kept.arena.height; }
    if (Number.isFinite(kept?.margin)) $('plan-margin').value = kept.margin;
    this.selected = null;
    $('clear-obstacles').onclick = () => this.replace([], `removed ${this.obstacles.length} obstacle${this.obstacles.length === 1 ? '' : 's'}`);
    $('delete-obstacle').onclick = () => this.remove(this.selected);
    $('plan').onclick = () => this.plan();
    $('example-plan').onclick = () => this.example();
    for (const id of ['arena-width', 'arena-height', 'plan-margin']) $(id).addEventListener('input', () => { this.save(); this.onChange(); });
    this.render();
  }

  /** Keeps the setup across a reload. */
  save() {
    this.store.savePlanner({ obstacles: this.obstacles, arena: this.arena, margin: Number($('plan-margin').value) });
  }

  /** Replaces the obstacles by `obstacles`; if that loses any, says `what` with an Undo. */
  replace(obstacles, what) {
    const before = this.obstacles;
    this.board.on('obstacles');
    this.setObstacles(obstacles);
    if (before.length) this.board.show(what, 'undo', { label: 'Undo', run: () => { this.board.on('obstacles'); this.setObstacles(before); } });
  }

  /** The arena, mm (the planner's x in [0, width], y in [0, height]). */
  get arena() {
    return { width: Number($('arena-width').value) || 0, height: Number($('arena-height').value) || 0 };
  }

  /** Clearance kept from obstacles: the robot's radius plus the margin, mm. */
  get clearance() {
    return ROBOT_RADIUS_MM + (Number($('plan-margin').value) || 0);
  }

  add(obstacle) {
    this.obstacles.push(obstacle);
    this.selected = this.obstacles.length - 1;
    this.onPlaced();
    this.render();
  }

  setObstacles(obstacles) {
    this.obstacles = obstacles;
    this.selected = null;
    this.render();
  }

  select(index) {
    this.selected = index;
    this.render();
  }

  remove(index) {
    if (index === null || !this.obstacles[index]) return;
    this.replace(this.obstacles.filter((_, i) => i !== index), `removed obstacle #${index}: ${describeObstacle(this.obstacles[index])}`);
  }

  render() {
    $('obstacle-list').replaceChildren(...this.obstacles.map((o, i) => {
      const item = document.createElement('li');
      const pick = Object.assign(document.createElement('button'), { type: 'button', className: 'link', textContent: `#${i}: ${describeObstacle(o)}` });
      pick.setAttribute('aria-pressed', String(i === this.selected));
      pick.onclick = () => this.select(i === this.selected ? null : i);
      const del = Object.assign(document.createElement('button'), { type: 'button', textContent: '×' });
      del.setAttribute('aria-label', `delete obstacle ${i}`);
      del.onclick = () => this.remove(i);
      item.append(pick, ' ', del);
      if (i === this.selected) item.className = 'selected';
      return item;
    }));
    $('obstacle-count').textContent = `${this.obstacles.length} obstacle${this.obstacles.length === 1 ? '' : 's'}`;
    $('delete-obstacle').disabled = this.selected === null;
    this.save();
    this.onChange();
  }

  /** The paper's setup, planned from its own start (200, 200): "from the robot" is left as the
   * operator set it, for the next Plan. */
  example() {
    const paper = PAPER_OBSTACLES.map((o) => structuredClone(o));
    if (JSON.stringify(paper) !== JSON.stringify(this.obstacles)) {
      this.onPlaced();
      this.replace(paper, `replaced ${this.obstacles.length} obstacle${this.obstacles.length === 1 ? '' : 's'} by the example's`);
    }
    $('arena-width').value = 1000; $('arena-height').value = 1600;
    this.save();
    this.editor.set([{ x: 200, y: 200 }, { x: 700, y: 1400 }]);
    return this.plan({ fromRobot: false });
  }

  /** Plans to the last waypoint, from the picked robot if `fromRobot` (by default: as the box
   * says, when the robot's position is known), else from the first waypoint. */
  async plan({ fromRobot: wanted = $('plan-from-robot').checked } = {}) {
    const points = this.editor.points;
    const robot = this.robot();
    const fromRobot = wanted && robot;
    if (points.length < (fromRobot ? 1 : 2)) {
      $('plan-result').textContent = '';
      const why = wanted ? "the robot's position is not known yet" : '"from the robot" is off';
      this.board.show(fromRobot
        ? `the planner goes from ${robot} to the last waypoint: place one`
        : `the planner goes from the first to the last waypoint (${why}): place at least two`, 'edit');
      return;
    }
    const request = {
      arena: this.arena,
      margin: Number($('plan-margin').value),
      goal: points[points.length - 1],
      obstacles: this.obstacles,
      ...(fromRobot ? { robot: fromRobot } : { start: points[0] }),
    };
    $('plan-result').textContent = 'planning…';
    $('plan-result').title = '';
    try {
      const planned = await api('POST', '/api/plan', request);
      this.editor.set(planned.waypoints.map((p) => ({ x: Math.round(p.x * 10) / 10, y: Math.round(p.y * 10) / 10 })));
      $('plan-result').textContent = `${planned.waypoints.length} waypoints, ${planned.path_length_mm.toFixed(0)} mm${fromRobot ? ', from the robot' : ''}`;
      $('plan-result').title = `roadmap of ${planned.roadmap.nodes} nodes, ${planned.roadmap.edges} edges`;
    } catch (error) {
      $('plan-result').textContent = '';
      this.board.show(`plan refused: ${error.message}`, 'edit');
    }
  }
}
