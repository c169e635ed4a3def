// The parallel-coordinates view of the candidates (the HiPlot habit): one
// axis per criterion and design variable, a line per candidate coloured by
// any column. Dragging along axes makes the active selection the candidates
// within every dragged range (a predicate, see predicates.js), so it is
// linked to the scatter plots and histograms like a box; a selection made
// elsewhere clears the ranges drawn here. The view is drawn again only when
// the candidates or the colour change, after the plots and the table, so
// that brushing in the plots does not wait for its WebGL lines; and only
// while its panel is open, which it is at first for up to AUTO_OPEN
// candidates: without a GPU, 20,000 lines take Chromium tens of seconds of
// the page's time (benches/viewer_brush.rs saw 25 s).

import { S, value, columnGroups } from './state.js';
import { $, options } from './dom.js';
import { setActivePredicate } from './selections.js';

const AUTO_OPEN = 5000;

// The predicate this view last set on the active selection.
let ownPred = null;

let drawnFor = null;

function axesColumns() {
  const groups = new Map(columnGroups());
  return (groups.get('Criteria') || []).concat(groups.get('Design variables') || []);
}

// A column's values as positions on its axis, with the names of a textual
// column as ticks.
function dimension(col) {
  if (!col.textual) {
    return { col, dim: { label: col.label, values: S.candidates.map((s) => { const v = value(s, col); return typeof v === 'number' ? v : NaN; }) } };
  }
  const names = [...new Set(S.candidates.map((s) => value(s, col)).filter((v) => v !== null).map(String))].sort();
  const index = new Map(names.map((n, k) => [n, k]));
  return {
    col,
    names,
    dim: {
      label: col.label,
      values: S.candidates.map((s) => { const v = value(s, col); return v === null ? NaN : index.get(String(v)); }),
      tickvals: names.map((_, k) => k),
      ticktext: names,
      range: [-0.5, Math.max(0, names.length - 1) + 0.5],
    },
  };
}

let dims = [];

function colourColumn() {
  return S.colByName.get($('parcoords-color').value) || axesColumns()[0] || null;
}

// The colour picker's choices are filled once the run's columns are known.
export function renderParcoords() {
  if (!$('parcoords-box').open) return Promise.resolve();
  const box = $('parcoords');
  const colour = colourColumn();
  const key = S.candFor + ':' + (colour ? colour.name : '');
  const sel = S.selections[S.active];
  if (drawnFor === key) {
    // A selection set elsewhere: the ranges drawn here no longer say it.
    if (ownPred && (!sel || sel.pred !== ownPred)) clearRanges();
    return Promise.resolve();
  }
  drawnFor = key;
  ownPred = null;
  dims = axesColumns().map(dimension);
  // Colour by a number as it is, by a name as its index among the names.
  let line = { color: '#1f77b4' };
  if (colour) {
    const c = dimension(colour);
    const colorbar = { title: { text: colour.label } };
    if (c.names) Object.assign(colorbar, { tickvals: c.dim.tickvals, ticktext: c.dim.ticktext });
    line = { color: c.dim.values.map((v) => (Number.isFinite(v) ? v : 0)), colorscale: 'Viridis', showscale: true, colorbar };
  }
  const trace = { type: 'parcoords', dimensions: dims.map((d) => d.dim), line };
  S.rendering += 1;
  return Plotly.react(box, [trace], { margin: { l: 80, r: 120, t: 60, b: 20 }, height: 360 }, { responsive: true, displaylogo: false })
    .then(bindEvents)
    .finally(() => { S.rendering -= 1; });
}

let bound = false;

// plotly makes the div an event emitter in its first react.
function bindEvents() {
  const box = $('parcoords');
  if (bound || !box.on) return;
  bound = true;
  box.on('plotly_restyle', (ev) => {
    const changes = ev && ev[0] ? Object.keys(ev[0]) : [];
    if (changes.some((k) => k.endsWith('constraintrange'))) rangesChanged();
  });
}

function clearRanges() {
  ownPred = null;
  const box = $('parcoords');
  if (!box.data) return;
  const update = {};
  box.data[0].dimensions.forEach((d, k) => { if (d.constraintrange) update['dimensions[' + k + '].constraintrange'] = null; });
  if (Object.keys(update).length) {
    S.rendering += 1;
    Plotly.restyle(box, update, [0]).finally(() => { S.rendering -= 1; });
  }
}

// The active selection from the ranges drawn on the axes.
function rangesChanged() {
  const box = $('parcoords');
  if (S.rendering > 0 || !box.data) return;
  const parts = [];
  box.data[0].dimensions.forEach((d, k) => {
    const r = d.constraintrange;
    const info = dims[k];
    if (!r || !info) return;
    const ranges = (Array.isArray(r[0]) ? r : [r]).map(([a, b]) => [Math.min(a, b), Math.max(a, b)]);
    if (info.names) {
      parts.push({ col: info.col.name, values: info.names.filter((_, i) => ranges.some(([lo, hi]) => i >= lo && i <= hi)) });
    } else {
      parts.push({ col: info.col.name, ranges });
    }
  });
  ownPred = parts.length ? { kind: 'box', dims: parts } : null;
  setActivePredicate(ownPred);
}

export function bindParcoords() {
  options($('parcoords-color'), columnGroups(), (axesColumns()[0] || {}).name);
  $('parcoords-color').onchange = () => renderParcoords();
  const panel = $('parcoords-box');
  panel.open = S.survivors.length <= AUTO_OPEN;
  if (!panel.open) {
    $('parcoords-note').textContent = 'closed at first above ' + AUTO_OPEN
      + ' candidates: drawing their lines can take the page many seconds without a GPU';
  }
  panel.addEventListener('toggle', () => renderParcoords());
}
