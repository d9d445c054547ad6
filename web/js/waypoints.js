// The waypoint table: x and y of each waypoint of the edit, editable, with insert, delete and
// reorder buttons; the selected waypoint's row is marked, and a row's inputs select it.

const $ = (id) => document.getElementById(id);

function button(text, label, onclick, disabled = false) {
  const b = Object.assign(document.createElement('button'), { type: 'button', textContent: text, onclick, disabled });
  b.setAttribute('aria-label', label);
  return b;
}

export class WaypointTable {
  constructor({ editor }) {
    this.editor = editor;
    this.body = $('waypoint-table').tBodies[0];
    this.shown = null; // the points the rows show
  }

  /** Shows the edit's points (rebuilding the rows only when the points changed). */
  render() {
    const points = this.editor.points, selected = this.editor.selected;
    $('waypoint-empty').hidden = points.length > 0;
    const same = this.shown && this.shown.length === points.length && this.shown.every((p, i) => p.x === points[i].x && p.y === points[i].y);
    if (!same) {
      const focused = document.activeElement?.closest?.('#waypoint-table') ? document.activeElement.dataset.field : null;
      this.body.replaceChildren(...points.map((p, i) => this.row(p, i, points.length)));
      this.shown = points.map((p) => ({ ...p }));
      if (focused) this.body.querySelector(`[data-field="${focused}"]`)?.focus();
    }
    [...this.body.rows].forEach((tr, i) => tr.classList.toggle('selected', i === selected));
  }

  row(p, i, count) {
    const tr = document.createElement('tr');
    const index = document.createElement('th');
    index.scope = 'row';
    index.textContent = String(i);
    tr.append(index);
    for (const axis of ['x', 'y']) {
      const input = Object.assign(document.createElement('input'), { type: 'number', step: 'any', value: String(p[axis]) });
      input.setAttribute('aria-label', `waypoint ${i} ${axis}, mm`);
      input.dataset.field = `${i}-${axis}`;
      input.onfocus = () => { if (this.editor.selected !== i) this.editor.select(i); };
      input.onchange = () => {
        const value = Number(input.value);
        if (input.value === '' || !Number.isFinite(value)) { input.value = String(this.editor.points[i][axis]); return; }
        this.editor.setPoint(i, { ...this.editor.points[i], [axis]: value });
      };
      const cell = document.createElement('td');
      cell.append(input);
      tr.append(cell);
    }
    const actions = document.createElement('td');
    actions.className = 'actions';
    actions.append(
      button('↑', `move waypoint ${i} up`, () => this.editor.reorder(i, -1), i === 0),
      button('↓', `move waypoint ${i} down`, () => this.editor.reorder(i, 1), i === count - 1),
      button('+', `insert a waypoint after ${i}`, () => this.editor.insertAfter(i)),
      button('×', `delete waypoint ${i}`, () => this.editor.remove(i)),
    );
    tr.append(actions);
    return tr;
  }
}
