// The path being edited (the draft, until uploaded), with selection and undo/redo. Every
// operator's edit goes through `commit`, which keeps a bounded history of snapshots and tells
// `onChange(true)`; `load` (the robot's mission shown in an empty editor) is not an edit and
// tells `onChange(false)`. Other modules read `points` and `selected` and call the methods;
// none changes them directly.

const HISTORY = 200;

export class PathEditor {
  constructor(onChange) {
    this.points = [];
    this.selected = null;
    this.undoStack = [];
    this.redoStack = [];
    this.onChange = onChange;
  }

  snapshot() {
    return this.points.map((p) => ({ ...p }));
  }

  get canUndo() { return this.undoStack.length > 0; }

  get canRedo() { return this.redoStack.length > 0; }

  /** Records the current path for undo, then applies `change` (which edits this.points). */
  commit(change) {
    this.undoStack.push(this.snapshot());
    if (this.undoStack.length > HISTORY) this.undoStack.shift();
    this.redoStack = [];
    change();
    this.onChange(true);
  }

  /** Shows `points` without an undo step or an edit (and forgets the history). */
  load(points) {
    this.restore({ points: points.map((p) => ({ x: p.x, y: p.y })) });
  }

  /** The whole editing state (path, selection, history), kept while another robot is edited. */
  stash() {
    return { points: this.points, selected: this.selected, undoStack: this.undoStack, redoStack: this.redoStack };
  }

  /** Takes back a state from `stash` (or `{points}` alone, with no history); not an edit. */
  restore({ points, selected = null, undoStack = [], redoStack = [] }) {
    Object.assign(this, { points, selected, undoStack, redoStack });
    this.onChange(false);
  }

  set(points) {
    this.commit(() => { this.points = points.map((p) => ({ x: p.x, y: p.y })); this.selected = null; });
  }

  append(point) {
    this.commit(() => { this.points.push(point); this.selected = this.points.length - 1; });
  }

  /** Inserts a waypoint after `index` (halfway to the next one, or 50 mm on past the last). */
  insertAfter(index) {
    const a = this.points[index];
    if (!a) return;
    const b = this.points[index + 1];
    const prev = this.points[index - 1];
    const point = b ? { x: (a.x + b.x) / 2, y: (a.y + b.y) / 2 }
      : prev ? { x: a.x + Math.sign(a.x - prev.x || 1) * 50, y: a.y } : { x: a.x + 50, y: a.y };
    this.commit(() => { this.points.splice(index + 1, 0, { x: Math.round(point.x * 10) / 10, y: Math.round(point.y * 10) / 10 }); this.selected = index + 1; });
  }

  /** Moves waypoint `index` to `point` as one undo step. */
  setPoint(index, point) {
    if (!this.points[index]) return;
    this.commit(() => { this.points[index] = { x: point.x, y: point.y }; this.selected = index; });
  }

  /** Moves waypoint `index` by `delta` places in the order. */
  reorder(index, delta) {
    const to = index + delta;
    if (!this.points[index] || !this.points[to]) return;
    this.commit(() => {
      const [p] = this.points.splice(index, 1);
      this.points.splice(to, 0, p);
      this.selected = to;
    });
  }

  remove(index) {
    if (!this.points[index]) return;
    this.commit(() => { this.points.splice(index, 1); this.selected = null; });
  }

  removeSelected() {
    if (this.selected !== null) this.remove(this.selected);
  }

  select(index) {
    this.selected = index !== null && this.points[index] ? index : null;
    this.onChange(false);
  }

  /** Starts a drag of waypoint `index`: one undo step for the whole drag. */
  beginMove(index) {
    this.undoStack.push(this.snapshot());
    this.redoStack = [];
    this.selected = index;
  }

  /** Ends a drag begun with `beginMove`; one that did not move selects the waypoint and leaves
   * no undo step. */
  endMove(index, moved) {
    if (!moved) {
      this.undoStack.pop();
      this.select(index);
    }
  }

  /** A step of a drag begun with `beginMove`. */
  moveTo(index, point) {
    this.points[index] = point;
    this.onChange(true);
  }

  clear() {
    if (this.points.length) this.commit(() => { this.points = []; this.selected = null; });
  }

  undo() {
    if (!this.undoStack.length) return;
    this.redoStack.push(this.snapshot());
    this.points = this.undoStack.pop();
    this.selected = null;
    this.onChange(true);
  }

  redo() {
    if (!this.redoStack.length) return;
    this.undoStack.push(this.snapshot());
    this.points = this.redoStack.pop();
    this.selected = null;
    this.onChange(true);
  }
}
