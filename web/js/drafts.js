// What the page keeps across a reload, in the browser's storage: each robot's draft (the path
// being edited for it, not yet uploaded) and the planner's setup (the obstacles, the arena and
// the margin). Anything unreadable is ignored, never thrown: a damaged entry only loses itself.
// Pure, given the storage (the browser's `localStorage`, or any object with `getItem` and
// `setItem`).

const PREFIX = 'waylink.';

/** Parses the JSON stored under `key`, or answers null. */
function read(storage, key) {
  try {
    const text = storage.getItem(PREFIX + key);
    return text ? JSON.parse(text) : null;
  } catch {
    return null;
  }
}

/** Stores `value` as JSON under `key`; a full or refused storage loses only this write. */
function write(storage, key, value) {
  try {
    storage.setItem(PREFIX + key, JSON.stringify(value));
    return true;
  } catch {
    return false;
  }
}

const isPoint = (p) => Number.isFinite(p?.x) && Number.isFinite(p?.y);

export class DraftStore {
  constructor(storage) {
    this.storage = storage;
  }

  /** Robot `name`'s stored draft, `[{x, y}, …]` (empty if none or unreadable). */
  draft(name) {
    const points = read(this.storage, `draft.${name}`);
    return Array.isArray(points) && points.every(isPoint) ? points.map((p) => ({ x: p.x, y: p.y })) : [];
  }

  /** Keeps `points` as robot `name`'s draft; answers false if the storage refused it. */
  saveDraft(name, points) {
    return write(this.storage, `draft.${name}`, points.map((p) => ({ x: p.x, y: p.y })));
  }

  /** The planner's stored setup `{obstacles, arena, margin}`, or null. */
  planner() {
    const setup = read(this.storage, 'planner');
    return setup && Array.isArray(setup.obstacles) ? setup : null;
  }

  /** Keeps the planner's setup; answers false if the storage refused it. */
  savePlanner(setup) {
    return write(this.storage, 'planner', setup);
  }
}
