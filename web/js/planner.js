// The planner's setup and the planner: the arena (the table the planner keeps the robot on),
// the obstacles (numbered as the planner's errors number them; one can be selected and
// deleted), the margin, and Plan (`POST /api/plan`): from the picked robot's position by
// default, else from the first waypoint, to the last waypoint.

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
  constructor({ editor, board, robot, onChange }) {
    Object.assign(this, { editor, board, robot, onChange });
    this.obstacles = [];
    this.selected = null;
    $('clear-obstacles').onclick = () => this.setObstacles([]);
    $('delete-obstacle').onclick = () => this.remove(this.selected);
    $('plan').onclick = () => this.plan();
    $('example-plan').onclick = () => this.example();
    for (const id of ['arena-width', 'arena-height', 'plan-margin']) $(id).addEventListener('input', () => this.onChange());
    this.render();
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
    this.obstacles.splice(index, 1);
    this.selected = null;
    this.render();
  }

  render() {
    $('obstacle-list').replaceChildren(...this.obstacles.map((o, i) => {
      const item = document.createElement('li');
      const pick = Object.assign(document.createElement('button'), { type: 'button', className: 'link', textContent: `${i}: ${describeObstacle(o)}` });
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
    this.onChange();
  }

  example() {
    this.setObstacles(PAPER_OBSTACLES.map((o) => structuredClone(o)));
    $('arena-width').value = 1000; $('arena-height').value = 1600;
    $('plan-from-robot').checked = false;
    this.editor.set([{ x: 200, y: 200 }, { x: 700, y: 1400 }]);
    return this.plan();
  }

  async plan() {
    const points = this.editor.points;
    const fromRobot = $('plan-from-robot').checked && this.robot();
    if (points.length < (fromRobot ? 1 : 2)) {
      this.board.show(fromRobot
        ? 'the planner goes from the robot to the last waypoint: place one'
        : 'the planner goes from the first to the last waypoint: place at least two', 'edit');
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
    try {
      const planned = await api('POST', '/api/plan', request);
      this.editor.set(planned.waypoints.map((p) => ({ x: Math.round(p.x * 10) / 10, y: Math.round(p.y * 10) / 10 })));
      $('plan-result').textContent = `${planned.waypoints.length} waypoints, ${planned.path_length_mm.toFixed(0)} mm (roadmap ${planned.roadmap.nodes} nodes, ${planned.roadmap.edges} edges)${fromRobot ? ', from the robot' : ''}`;
    } catch (error) {
      $('plan-result').textContent = '';
      this.board.show(`plan refused: ${error.message}`, 'edit');
    }
  }
}
