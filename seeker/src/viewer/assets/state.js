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
    cols.push({ name: v.name, unit: v.unit, kind: 'variable', textual: v.textual, sense: null, index: i }));
  meta.metrics.forEach((m, i) =>
    cols.push({ name: m.name, unit: m.unit, kind: 'metric', textual: false, sense: m.sense, index: i }));
  return cols;
}

export function value(s, col) {
  if (col.kind === 'id') return s.id;
  const v = col.kind === 'variable' ? s.design[col.index] : s.metrics[col.index];
  return v === undefined ? null : v;
}

export function plotColumns() {
  return S.cols.filter((c) => c.kind !== 'id');
}
