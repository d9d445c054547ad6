// The path tools: the toolbar (edit, draw, circle and rect obstacles, undo, redo, delete, clear,
// fit, examples, import and export) and what the pointer and the keyboard do on the arena. In
// edit mode a click on a waypoint selects and drags it, on another robot picks that robot, on an
// obstacle selects it, elsewhere adds a waypoint; the arrow keys nudge the selected waypoint.

import { hitObstacle } from './geometry.js';
import { parseCsv, parseJson, rectangle, simplify, toCsv, toJson } from './path.js';

const $ = (id) => document.getElementById(id);
const TOOLS = ['edit', 'draw', 'circle', 'rect'];

function rounded(p) {
  return { x: Math.round(p.x * 10) / 10, y: Math.round(p.y * 10) / 10 };
}

/** The obstacle a drag from `from` to `to` draws, or null if too small. */
export function shapeObstacle({ kind, from, to }) {
  const r = (v) => Math.round(v);
  if (kind === 'circle') {
    const radius = Math.hypot(to.x - from.x, to.y - from.y);
    return radius >= 5 ? { circle: { x: r(from.x), y: r(from.y), r: r(radius) } } : null;
  }
  const [x0, x1] = [Math.min(from.x, to.x), Math.max(from.x, to.x)];
  const [y0, y1] = [Math.min(from.y, to.y), Math.max(from.y, to.y)];
  return x1 - x0 >= 5 && y1 - y0 >= 5 ? { rect: { x0: r(x0), y0: r(y0), x1: r(x1), y1: r(y1) } } : null;
}

function download(name, text, type) {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = Object.assign(document.createElement('a'), { href: url, download: name });
  a.click();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

export class Tools {
  constructor({ view, editor, planner, mission, board, robots, pick, fit, onChange }) {
    Object.assign(this, { view, editor, planner, mission, board, robots, pick, fit, onChange });
    this.tool = 'edit';
    this.stroke = null; // freehand points while drawing
    this.shape = null; // { kind, from, to } while dragging an obstacle
    this.drag = null;
    this.panning = null;
    this.userView = false;
    this.setTool('edit');
    this.bindToolbar();
    this.bindCanvas();
    document.addEventListener('keydown', (e) => this.key(e));
  }

  setTool(tool) {
    this.tool = tool;
    for (const name of TOOLS) {
      const b = $(`tool-${name}`);
      b.classList.toggle('active', tool === name);
      b.setAttribute('aria-pressed', String(tool === name));
    }
  }

  /** The obstacle being drawn, for the arena. */
  preview() {
    return this.shape ? shapeObstacle(this.shape) : null;
  }

  bindToolbar() {
    for (const name of TOOLS) $(`tool-${name}`).onclick = () => this.setTool(name);
    $('undo').onclick = () => this.editor.undo();
    $('redo').onclick = () => this.editor.redo();
    $('delete-point').onclick = () => this.editor.removeSelected();
    $('clear-path').onclick = () => this.editor.clear();
    $('fit').onclick = () => { this.userView = false; this.fit(); };
    $('example-rectangle').onclick = () => this.editor.set(rectangle());
    $('export-csv').onclick = () => download('path.csv', toCsv(this.editor.points), 'text/csv');
    $('export-json').onclick = () => download('path.json', toJson(this.editor.points), 'application/json');
    $('import-file').onchange = async (event) => {
      const file = event.target.files[0];
      event.target.value = '';
      if (!file) return;
      try {
        const text = await file.text();
        this.editor.set(text.trimStart().startsWith('{') ? parseJson(text) : parseCsv(text));
        this.fit();
      } catch (error) {
        this.board.show(`${file.name}: ${error.message}`, 'edit');
      }
    };
  }

  point(event) {
    const rect = this.view.canvas.getBoundingClientRect();
    return { sx: event.clientX - rect.left, sy: event.clientY - rect.top };
  }

  bindCanvas() {
    const canvas = this.view.canvas;
    canvas.addEventListener('contextmenu', (e) => e.preventDefault());
    canvas.addEventListener('pointerdown', (event) => this.down(event));
    canvas.addEventListener('pointermove', (event) => this.move(event));
    canvas.addEventListener('pointerup', () => this.up());
    canvas.addEventListener('wheel', (event) => {
      event.preventDefault();
      const { sx, sy } = this.point(event);
      this.view.zoomAt(sx, sy, event.deltaY < 0 ? 1.15 : 1 / 1.15);
      this.userView = true;
      this.onChange();
    }, { passive: false });
  }

  down(event) {
    const { sx, sy } = this.point(event);
    const view = this.view;
    view.canvas.setPointerCapture(event.pointerId);
    view.canvas.focus({ preventScroll: true });
    if (event.button === 2 || event.button === 1) { this.panning = { sx, sy }; this.userView = true; return; }
    const world = view.toWorld(sx, sy);
    if (this.tool === 'draw') { this.stroke = [world]; return; }
    if (this.tool === 'circle' || this.tool === 'rect') { this.shape = { kind: this.tool, from: world, to: world }; return; }
    const index = view.hit(this.editor.points, sx, sy);
    if (index !== null) {
      this.editor.beginMove(index);
      this.drag = { index, moved: false };
      this.onChange();
      return;
    }
    const robot = view.hitRobot(this.robots().filter((r) => !r.picked), sx, sy);
    if (robot) { this.pick(robot); return; }
    const obstacle = hitObstacle(this.planner.obstacles, world);
    if (obstacle !== null) { this.planner.select(obstacle); return; }
    if (this.planner.selected !== null) this.planner.select(null);
    this.editor.append(rounded(world));
  }

  move(event) {
    const { sx, sy } = this.point(event);
    const world = this.view.toWorld(sx, sy);
    $('cursor-readout').textContent = `cursor ${world.x.toFixed(0)}, ${world.y.toFixed(0)} mm`;
    if (this.panning) {
      this.view.pan(sx - this.panning.sx, sy - this.panning.sy);
      this.panning = { sx, sy };
    } else if (this.stroke) {
      this.stroke.push(world);
    } else if (this.shape) {
      this.shape.to = world;
    } else if (this.drag) {
      this.drag.moved = true;
      this.editor.moveTo(this.drag.index, rounded(world));
      return;
    } else return;
    this.onChange();
  }

  up() {
    if (this.shape) {
      const obstacle = shapeObstacle(this.shape);
      this.shape = null;
      if (obstacle) this.planner.add(obstacle);
    }
    if (this.stroke) {
      const simplified = simplify(this.stroke, Number($('rdp-tolerance').value) || 5).map(rounded);
      this.stroke = null;
      if (simplified.length >= 2) this.editor.set([...this.editor.points, ...simplified]);
    }
    if (this.drag) this.editor.endMove(this.drag.index, this.drag.moved);
    this.drag = null;
    this.panning = null;
    this.onChange();
  }

  /** Moves the selected waypoint by (dx, dy) mm. */
  nudge(dx, dy) {
    const i = this.editor.selected;
    if (i === null) return false;
    const p = this.editor.points[i];
    this.editor.setPoint(i, rounded({ x: p.x + dx, y: p.y + dy }));
    return true;
  }

  key(event) {
    if (event.target.closest('input, select, textarea, dialog')) return;
    const key = event.key.length === 1 ? event.key.toLowerCase() : event.key;
    const mod = event.ctrlKey || event.metaKey;
    if (mod && key === 'z') { event.preventDefault(); if (event.shiftKey) this.editor.redo(); else this.editor.undo(); return; }
    if (mod && key === 'y') { event.preventDefault(); this.editor.redo(); return; }
    if (mod || event.altKey) return;
    const step = event.shiftKey ? 10 : 1;
    const arrows = { ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] };
    if (arrows[key]) {
      if (this.nudge(...arrows[key])) event.preventDefault();
      return;
    }
    const onCanvas = event.target === this.view.canvas;
    const actions = {
      e: () => this.setTool('edit'), d: () => this.setTool('draw'), c: () => this.setTool('circle'), b: () => this.setTool('rect'),
      f: () => { this.userView = false; this.fit(); },
      Delete: () => this.deleteSelected(), Backspace: () => this.deleteSelected(),
      Escape: () => { this.editor.select(null); this.planner.select(null); },
      u: () => this.mission.press('upload'), s: () => this.mission.press('start'), p: () => this.mission.press('pause'),
      r: () => this.mission.press('resume'), x: () => this.mission.press('stop'),
      '?': () => $('help').showModal(),
      ...(onCanvas ? { '+': () => this.zoomKey(1.25), '=': () => this.zoomKey(1.25), '-': () => this.zoomKey(0.8) } : {}),
    };
    if (actions[key]) { event.preventDefault(); actions[key](); this.onChange(); }
  }

  zoomKey(factor) {
    this.view.zoomAt(this.view.width / 2, this.view.height / 2, factor);
    this.userView = true;
  }

  deleteSelected() {
    if (this.editor.selected !== null) this.editor.removeSelected();
    else if (this.planner.selected !== null) this.planner.remove(this.planner.selected);
  }
}
