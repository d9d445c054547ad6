// The messages shown to the operator (import errors, planner refusals, refused commands,
// unexpected errors) and how long each stays: never wiped by a status update, only by what
// makes it old. A message's `scope` says what that is:
// - `edit`: the operator's next edit of the path (an import error, a planner refusal);
// - `command`: the next command or edit, or the link coming back (a refused or failed command);
// - `page`: nothing but dismissing it (an unexpected error);
// - `undo`: the next change of the obstacles or the next command (a removal, with the action
//   that undoes it).
// A message may carry an action `{label, run}` (a button beside it). Any message can be
// dismissed. The same text again replaces the older one. Pure.

/** Messages kept at most; the oldest goes first. */
export const MAX_MESSAGES = 6;

export class MessageBoard {
  constructor() {
    this.items = [];
    this.nextId = 1;
  }

  /** Shows `text` until its `scope` ends, with `action` if given; answers its id. */
  show(text, scope = 'command', action = null) {
    this.items = this.items.filter((m) => m.text !== text);
    const id = this.nextId++;
    this.items.push({ id, text, scope, action });
    if (this.items.length > MAX_MESSAGES) this.items.shift();
    return id;
  }

  /** Something happened: `edit`, `command`, `reconnect` or `obstacles`; drops the messages it
   * makes old. */
  on(event) {
    const ends = { edit: ['edit', 'command'], command: ['command', 'undo'], reconnect: ['command'], obstacles: ['undo'] }[event] || [];
    this.items = this.items.filter((m) => !ends.includes(m.scope));
  }

  /** Drops message `id`. */
  dismiss(id) {
    this.items = this.items.filter((m) => m.id !== id);
  }
}
