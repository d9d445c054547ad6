// The path tools: the toolbar (edit, draw, circle and rect obstacles, undo, redo, delete, clear,
// fit, examples, import and export) and what the pointer and the keyboard do on the arena. In
// edit mode a click on a waypoint selects and drags it, on an obstacle selects it, elsewhere
// (over a robot too: a click never changes which robot is picked) adds a waypoint; the arrow
// keys nudge the selected waypoint, or, with none selected, move the keyboard cursor, where A
// (or Enter) adds a waypoint. On a touch screen two fingers pinch to zoom and pan; in edit
// mode one finger scrolls the page and a tap does what a click does; with a drawing tool on
// (draw, circle, rect) one finger draws.

import { hitObstacle } from './geometry.js';
import { parseCsv, parseJson, rectangle, simplify, toCsv, toJson } from './path.js';

const $ = (id) => document.getElementById(id);
const TOOLS = ['edit', 'draw', 'circle', 'rect'];
/** How far a finger may move and still tap, px. */
const TAP_SLOP_PX = 10;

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
  constructor({ view, editor, planner, mission, board, fit, onChange }) {
    Object.assign(this, { view, editor, planner, mission, board, fit, onChange });
    this.tool = 'edit';
    this.stroke = null; // freehand points while drawing
    this.shape = null; // { kind, from, to } while dragging an obstacle
    this.drag = null;
    this.panning = null;
    this.touches = new Map(); // pointerId → {sx, sy} of the fingers on the arena
    this.tap = null; // {id, sx, sy}: a finger down in edit mode that has not moved yet
    this.pinch = null; // {distance, sx, sy} of two fingers
    this.userView = false;
    this.cursor = null; // the keyboard cursor, world mm, once a key moved it
    this.setTool('edit');
    this.bindToolbar();
    this.bindCanvas();
    document.addEventListener('keydown', (e) => this.key(e));
  }

  setTool(tool) {
    this.tool = tool;
    this.view.canvas.dataset.tool = tool;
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
    canvas.addEventListener('pointerup', (event) => this.up(event));
    canvas.addEventListener('pointercancel', (event) => this.cancel(event));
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
    if (event.pointerType === 'touch') {
      this.touches.set(event.pointerId, { sx, sy });
      if (this.touches.size === 2) { this.abandon(); this.pinch = this.fingers(); return; }
      if (this.touches.size > 2) return;
      if (this.tool === 'edit') { this.tap = { id: event.pointerId, sx, sy }; return; }
    }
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
    this.place(sx, sy);
  }

  /** A click (or a tap) at (sx, sy) on no waypoint: selects the obstacle there, else adds a
   * waypoint. */
  place(sx, sy) {
    const world = this.view.toWorld(sx, sy);
    const obstacle = hitObstacle(this.planner.obstacles, world);
    if (obstacle !== null) { this.planner.select(obstacle); return; }
    if (this.planner.selected !== null) this.planner.select(null);
    const driving = this.mission.draftState() === 'same' && ['running', 'paused'].includes(this.mission.status?.mission?.state);
    this.editor.append(rounded(world));
    if (driving) this.board.show(`${this.mission.robot} is driving its mission: that click began a new edit, not uploaded (Undo takes it back)`, 'edit');
  }

  /** The two fingers' distance and midpoint. */
  fingers() {
    const [a, b] = [...this.touches.values()];
    return { distance: Math.hypot(a.sx - b.sx, a.sy - b.sy), sx: (a.sx + b.sx) / 2, sy: (a.sy + b.sy) / 2 };
  }

  /** Drops what a first finger began (a tap, a stroke, a shape, a drag) when a second comes. */
  abandon() {
    this.tap = null;
    this.stroke = null;
    this.shape = null;
    if (this.drag) {
      this.editor.endMove(this.drag.index, false);
      this.drag = null;
    }
    this.onChange();
  }

  /** A finger moved: pinch and pan with two, a tap given up past the slop with one. */
  touchMove(event) {
    const { sx, sy } = this.point(event);
    if (!this.touches.has(event.pointerId)) return false;
    this.touches.set(event.pointerId, { sx, sy });
    if (this.pinch && this.touches.size === 2) {
      const now = this.fingers();
      if (this.pinch.distance > 0 && now.distance > 0) this.view.zoomAt(this.pinch.sx, this.pinch.sy, now.distance / this.pinch.distance);
      this.view.pan(now.sx - this.pinch.sx, now.sy - this.pinch.sy);
      this.pinch = now;
      this.userView = true;
      this.onChange();
      return true;
    }
    if (this.tap?.id === event.pointerId && Math.hypot(sx - this.tap.sx, sy - this.tap.sy) > TAP_SLOP_PX) this.tap = null;
    return !!this.tap || this.touches.size > 1;
  }

  /** A finger lifted (or the browser took the gesture, `cancelled`). */
  touchUp(event, cancelled) {
    this.touches.delete(event.pointerId);
    if (this.touches.size < 2) this.pinch = null;
    const tap = this.tap;
    if (tap?.id !== event.pointerId) return;
    this.tap = null;
    if (cancelled) return;
    const index = this.view.hit(this.editor.points, tap.sx, tap.sy, 16);
    if (index !== null) this.editor.select(index);
    else this.place(tap.sx, tap.sy);
  }

  cancel(event) {
    if (event.pointerType === 'touch') this.touchUp(event, true);
  }

  move(event) {
    if (event.pointerType === 'touch' && this.touchMove(event)) return;
    const { sx, sy } = this.point(event);
    const world = this.view.toWorld(sx, sy);
    this.showCursor(world);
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

  up(event) {
    if (event.pointerType === 'touch') {
      const tapping = this.tap?.id === event.pointerId || this.touches.size > 1;
      this.touchUp(event, false);
      if (tapping) return;
    }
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

  showCursor(world) {
    $('cursor-readout').textContent = `cursor ${world.x.toFixed(1)}, ${world.y.toFixed(1)} mm`;
  }

  /** The keyboard cursor (the view's centre until a key moves it), rounded to 0.1 mm. */
  keyboardCursor() {
    return rounded(this.cursor ?? this.view.toWorld(this.view.width / 2, this.view.height / 2));
  }

  /** Moves the keyboard cursor by (dx, dy) mm. */
  moveCursor(dx, dy) {
    const c = this.keyboardCursor();
    this.cursor = rounded({ x: c.x + dx, y: c.y + dy });
    this.showCursor(this.cursor);
    this.onChange();
  }

  /** Adds a waypoint at the keyboard cursor, leaving the cursor free for the next. */
  addAtCursor() {
    this.cursor = this.keyboardCursor();
    this.editor.append(this.cursor);
    this.editor.select(null);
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
    const onCanvas = event.target === this.view.canvas;
    if (arrows[key]) {
      if (this.nudge(...arrows[key])) event.preventDefault();
      else if (onCanvas) { event.preventDefault(); this.moveCursor(...arrows[key].map((d) => d * 10)); }
      return;
    }
    const actions = {
      e: () => this.setTool('edit'), d: () => this.setTool('draw'), c: () => this.setTool('circle'), b: () => this.setTool('rect'),
      f: () => { this.userView = false; this.fit(); },
      Delete: () => this.deleteSelected(), Backspace: () => this.deleteSelected(),
      Escape: () => { this.editor.select(null); this.planner.select(null); },
      u: () => this.mission.press('upload'), s: () => this.mission.press('start'), p: () => this.mission.press('pause'),
      r: () => this.mission.press('resume'), x: () => this.mission.press('stop'),
      '?': () => $('help').showModal(),
      ...(onCanvas ? {
        '+': () => this.zoomKey(1.25), '=': () => this.zoomKey(1.25), '-': () => this.zoomKey(0.8),
        a: () => this.addAtCursor(), Enter: () => this.addAtCursor(),
      } : {}),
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
