// The page's shared state: the run's columns and survivors, the layout, the
// selections, the narrowing history and the table sort, all in one object `S`
// that the other modules read and change; how a column's value is read from
// a survivor; and the one way to ask for a redraw after a change (`update`).

export const GOLD = '#ffd700';

export const S = {
  meta: null,
  cols: [],
  colByName: new Map(),
  survivors: [],
  version: null,
  layout: null,
  steps: [],
  pos: 0,
  selections: [],
  active: 0,
  sort: { col: 'id', dir: 1 },
  candidates: [],
  // Revisions of what the candidates and the selections are computed
  // from, so that each is recomputed only when it changes.
  candRev: 0,
  candFor: -1,
  selRev: 0,
  layerCache: null,
  // Per plot: the candidates it draws (see geometryOf); per row: the ids
  // of the points of each plotly trace.
  geom: [],
  traceIds: [],
  figureRevision: 0,
  previews: 0,
  figures: 0,
  overlayMs: 0,
  dragmode: 'select',
  // Figures being drawn or relaid out: plotly's selection events meanwhile
  // come from the figure's rebuild, not from the user.
  rendering: 0,
  ready: false,
  renders: 0,
  lastRenderMs: 0,
  brushes: 0,
  lastBrush: null,
  polls: 0,
  timings: {},
  // The run's state as last read, its funnel, since when the server has
  // not answered, and whether polling has ended with the run.
  status: null,
  funnel: null,
  // The candidate the inspector shows, the pinned ones, and the preferred
  // table's columns (null until chosen: the default).
  inspected: null,
  pinned: [],
  preferredCols: null,
  silentSince: null,
  pollingStopped: false,
};

// The modules that change the state ask for a redraw through `update`, which
// main.js points at the function that draws everything: so they need not
// import the modules that draw, which import them.
let redraw = () => Promise.resolve();

export function setRedraw(fn) {
  redraw = fn;
}

// Brings the page up to date with the state; resolves when the plots are
// drawn.
export function update() {
  return redraw();
}

// ---- columns: design variables and metrics, addressed by name ----

export function columnsFrom(meta) {
  const cols = [{ name: 'id', unit: '', kind: 'id', textual: false, sense: null, index: -1 }];
  meta.variables.forEach((v, i) =>
    cols.push({ name: v.name, unit: v.unit, kind: 'variable', textual: v.textual, sense: null, index: i, description: v.description || '' }));
  meta.metrics.forEach((m, i) =>
    cols.push({ name: m.name, unit: m.unit, kind: 'metric', textual: false, sense: m.sense, index: i, description: '' }));
  for (const c of cols) c.label = labelOf(c);
  return cols;
}

// The unit as it is printed after a label; none for a pure number.
export function unitText(unit) {
  return unit && unit !== '-' ? ' [' + unit + ']' : '';
}

// The unit suffixes metric names carry (`fuel_gal`, `top_speed_mph`), which
// the label states as its unit instead.
const NAME_UNITS = ['_gal_per_100mi', '_gal_per_h', '_pct', '_gal', '_mph', '_kg', '_kwh', '_mi', '_kw', '_hp', '_nm', '_ohm', '_s', '_m'];

function sentence(text) {
  return text ? text.charAt(0).toUpperCase() + text.slice(1) : text;
}

// What a column is, for people: a variable's description, a metric's name
// in words with its test (`on_road.equivalent_fuel_gal` is "Equivalent fuel,
// on_road"), each with its unit.
function labelOf(c) {
  if (c.kind === 'id') return 'id';
  if (c.kind === 'variable') return sentence(c.description || c.name.replace(/_/g, ' ')) + unitText(c.unit);
  const dot = c.name.indexOf('.');
  const test = dot >= 0 ? c.name.slice(0, dot) : '';
  let metric = dot >= 0 ? c.name.slice(dot + 1) : c.name;
  const suffix = NAME_UNITS.find((u) => metric.endsWith(u) && metric.length > u.length);
  if (suffix) metric = metric.slice(0, -suffix.length);
  return sentence(metric.replace(/_/g, ' ')) + (test ? ', ' + test : '') + unitText(c.unit);
}

// Whether an axis of column `col` drawn with `flip` has its better end at
// the start (left or bottom): null for a column that is not a criterion.
export function betterFirst(col, flip) {
  if (!col || !col.sense) return null;
  return (col.sense === 'min') !== !!flip;
}

// The flip that puts a criterion's better end first; none for other columns.
export function naturalFlip(col) {
  return !!col && col.sense === 'max';
}

export function value(s, col) {
  if (col.kind === 'id') return s.id;
  const v = col.kind === 'variable' ? s.design[col.index] : s.metrics[col.index];
  return v === undefined ? null : v;
}

// The columns a plot can show: the criteria first, in the space's order,
// then the design variables, then the other metrics.
export function plotColumns() {
  const crit = S.cols.filter((c) => c.kind === 'metric' && c.sense);
  const vars = S.cols.filter((c) => c.kind === 'variable');
  const rest = S.cols.filter((c) => c.kind === 'metric' && !c.sense);
  return crit.concat(vars, rest);
}

// The same columns in the groups a drop-down shows them in.
export function columnGroups() {
  return [
    ['Criteria', S.cols.filter((c) => c.kind === 'metric' && c.sense)],
    ['Design variables', S.cols.filter((c) => c.kind === 'variable')],
    ['Other metrics', S.cols.filter((c) => c.kind === 'metric' && !c.sense)],
  ].filter(([, cols]) => cols.length > 0);
}
