// The path being edited, with selection and undo/redo. Every change goes through `commit`,
// which keeps a bounded history of snapshots.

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

  /** Records the current path for undo, then applies `change` (which edits this.points). */
  commit(change) {
    this.undoStack.push(this.snapshot());
    if (this.undoStack.length > HISTORY) this.undoStack.shift();
    this.redoStack = [];
    change();
    this.onChange();
  }

  set(points) {
    this.commit(() => { this.points = points.map((p) => ({ x: p.x, y: p.y })); this.selected = null; });
  }

  append(point) {
    this.commit(() => { this.points.push(point); this.selected = this.points.length - 1; });
  }

  /** Starts a drag of waypoint `index`: one undo step for the whole drag. */
  beginMove(index) {
    this.undoStack.push(this.snapshot());
    this.redoStack = [];
    this.selected = index;
  }

  moveTo(index, point) {
    this.points[index] = point;
    this.onChange();
  }

  removeSelected() {
    if (this.selected === null) return;
    const index = this.selected;
    this.commit(() => { this.points.splice(index, 1); this.selected = null; });
  }

  clear() {
    if (this.points.length) this.commit(() => { this.points = []; this.selected = null; });
  }

  undo() {
    if (!this.undoStack.length) return;
    this.redoStack.push(this.snapshot());
    this.points = this.undoStack.pop();
    this.selected = null;
    this.onChange();
  }

  redo() {
    if (!this.redoStack.length) return;
    this.undoStack.push(this.snapshot());
    this.points = this.redoStack.pop();
    this.selected = null;
    this.onChange();
  }
}
