// The controller parameters form, built from the daemon's parameter table (GET /api/params):
// an input per parameter with its label, unit and range, and the values checked against the
// table's bounds and orders before they are sent.

/** A table entry's range in words: `[0, 5]`, or `(0, 500]` for an exclusive lower bound. */
function rangeText(p) {
  return `${p.min_exclusive ? '(' : '['}${p.min}, ${p.max}]`;
}

/** The form in `form` for the table's entries, `table`, and its rules, `orders`. */
export class ParamsForm {
  constructor(form, table, orders) {
    this.table = table;
    this.orders = orders;
    this.inputs = new Map();
    form.replaceChildren();
    for (const p of table) {
      const label = document.createElement('label');
      Object.assign(label, { textContent: p.label, htmlFor: `param-${p.name}`, title: p.description });
      const input = document.createElement('input');
      Object.assign(input, { id: `param-${p.name}`, type: 'number', min: p.min, max: p.max, step: 'any', required: true });
      input.title = `${p.description}: ${rangeText(p)} ${p.unit}`;
      const unit = document.createElement('span');
      Object.assign(unit, { className: 'muted', textContent: `${p.unit} ${rangeText(p)}` });
      form.append(label, input, unit);
      this.inputs.set(p.name, input);
    }
    this.showDefaults();
  }

  /** Shows `values`, an object by parameter name. */
  show(values) {
    for (const [name, input] of this.inputs) input.value = values[name];
  }

  /** Shows the table's defaults. */
  showDefaults() {
    this.show(Object.fromEntries(this.table.map((p) => [p.name, p.default])));
  }

  /** The values shown, by parameter name; throws an Error naming the first one out of range. */
  values() {
    const values = {};
    for (const p of this.table) {
      const text = this.inputs.get(p.name).value;
      const value = text === '' ? NaN : Number(text);
      const aboveMin = p.min_exclusive ? value > p.min : value >= p.min;
      if (!(aboveMin && value <= p.max)) throw new Error(`${p.name} must be in ${rangeText(p)} ${p.unit}`);
      values[p.name] = value;
    }
    for (const { lower, upper } of this.orders) {
      if (values[lower] > values[upper]) throw new Error(`${lower} must not exceed ${upper}`);
    }
    return values;
  }
}

/** The parameters panel of the picked robot: the form, Apply and Paper defaults. */
export class ParamsPanel {
  constructor({ api, board }) {
    Object.assign(this, { api, board });
    this.robot = null;
    this.form = null;
    const $ = (id) => document.getElementById(id);
    $('apply-params').onclick = async () => {
      this.board.on('command');
      $('params-result').textContent = '';
      try {
        const form = await this.ready();
        await this.api('PUT', `/api/robots/${this.robot}/params`, form.values());
        $('params-result').textContent = 'applied';
      } catch (error) {
        this.board.show(error.message, 'command');
      }
    };
    $('default-params').onclick = async () => (await this.ready()).showDefaults();
  }

  /** The form, once the daemon's parameter table has arrived (asked again after a failure). */
  ready() {
    if (!this.form) {
      this.form = this.api('GET', '/api/params').then(({ table, orders }) => new ParamsForm(document.getElementById('params-form'), table, orders));
      this.form.catch(() => { this.form = null; });
    }
    return this.form;
  }

  async setRobot(name) {
    this.robot = name;
    try {
      const [form, values] = await Promise.all([this.ready(), this.api('GET', `/api/robots/${name}/params`)]);
      if (name === this.robot) form.show(values);
    } catch (error) {
      this.board.show(`parameters of ${name}: ${error.message}`, 'command');
    }
  }
}
