// The waypoint table: x and y of each waypoint of the edit (shown to 0.1 mm), editable, with
// insert, delete and reorder buttons; the selected waypoint's row is marked, and a row's inputs
// select it. An edit that keeps the number of waypoints updates the cells (and the waypoints'
// names: a start the daemon added is named once the robot's mission is known) in place, so the
// focus stays where Tab takes it; one that changes it rebuilds the rows and keeps the focus on
// the same cell (or button) of the same row.

const $ = (id) => document.getElementById(id);

/** A coordinate as the table shows it: to 0.1 mm. */
export function shownMm(v) {
  return String(Math.round(v * 10) / 10);
}

/** The accessible names of a row's inputs and buttons (by the part of their `data-field` after
 * the row), for waypoint `name`. */
const NAMES = {
  x: (name) => `waypoint ${name} x, mm`,
  y: (name) => `waypoint ${name} y, mm`,
  up: (name) => `↑ move waypoint ${name} up`,
  down: (name) => `↓ move waypoint ${name} down`,
  insert: (name) => `+ insert a waypoint after ${name}`,
  delete: (name) => `× delete waypoint ${name}`,
};

/** Names row `tr` (its header cell and the accessible names of its fields) for waypoint `name`. */
function nameRow(tr, name) {
  if (tr.cells[0].textContent === name) return;
  tr.cells[0].textContent = name;
  for (const field of tr.querySelectorAll('[data-field]')) field.setAttribute('aria-label', NAMES[field.dataset.field.split('-')[1]](name));
}

function button(text, field, onclick, disabled = false) {
  const b = Object.assign(document.createElement('button'), { type: 'button', textContent: text, onclick, disabled });
  b.dataset.field = field;
  return b;
}

export class WaypointTable {
  constructor({ editor, label }) {
    this.editor = editor;
    this.label = label; // (i) => the name of waypoint i ("start" for a start the daemon added)
    this.body = $('waypoint-table').tBodies[0];
    this.shown = null; // the points the rows show
  }

  /** Shows the edit's points (rebuilding the rows only when the points changed). */
  render() {
    const points = this.editor.points, selected = this.editor.selected;
    $('waypoint-empty').hidden = points.length > 0;
    if (this.shown?.length === points.length) {
      points.forEach((p, i) => {
        nameRow(this.body.rows[i], this.label(i));
        for (const axis of ['x', 'y']) {
          const input = this.body.rows[i].querySelector(`[data-field="${i}-${axis}"]`);
          if (input.value !== shownMm(p[axis])) input.value = shownMm(p[axis]);
        }
      });
    } else {
      const focused = document.activeElement?.closest?.('#waypoint-table') ? document.activeElement.dataset.field : null;
      this.body.replaceChildren(...points.map((p, i) => this.row(p, i, points.length)));
      if (focused) {
        const [row, what] = focused.split('-');
        const at = Math.min(Number(row), points.length - 1);
        (this.body.querySelector(`[data-field="${at}-${what}"]`) || $('waypoint-table').closest('details').querySelector('summary')).focus();
      }
    }
    this.shown = points.map((p) => ({ ...p }));
    [...this.body.rows].forEach((tr, i) => tr.classList.toggle('selected', i === selected));
  }

  row(p, i, count) {
    const tr = document.createElement('tr');
    tr.append(Object.assign(document.createElement('th'), { scope: 'row' }));
    for (const axis of ['x', 'y']) {
      const input = Object.assign(document.createElement('input'), { type: 'number', step: 'any', value: shownMm(p[axis]) });
      input.dataset.field = `${i}-${axis}`;
      input.onfocus = () => { if (this.editor.selected !== i) this.editor.select(i); };
      input.onchange = () => {
        const value = Number(input.value);
        if (input.value === '' || !Number.isFinite(value)) { input.value = shownMm(this.editor.points[i][axis]); return; }
        this.editor.setPoint(i, { ...this.editor.points[i], [axis]: value });
      };
      const cell = document.createElement('td');
      cell.append(input);
      tr.append(cell);
    }
    const actions = document.createElement('td');
    actions.className = 'actions';
    actions.append(
      button('↑', `${i}-up`, () => this.editor.reorder(i, -1), i === 0),
      button('↓', `${i}-down`, () => this.editor.reorder(i, 1), i === count - 1),
      button('+', `${i}-insert`, () => this.editor.insertAfter(i)),
      button('×', `${i}-delete`, () => this.editor.remove(i)),
    );
    tr.append(actions);
    nameRow(tr, this.label(i));
    return tr;
  }
}
