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
// the page's time (benches/viewer_brush.rs saw 25 s), and during a live run
// 3,300 to 4,200 of them, redrawn at every poll, froze the page for tens
// of seconds (issue #30).

import { S, value, columnGroups } from './state.js';
import { $, options } from './dom.js';
import { setActivePredicate } from './selections.js';

const AUTO_OPEN = 1000;

// What the note under the panel says when it has nothing else to say.
const HINT = 'drag along an axis to select; the selection is the active one, linked to the plots';

// The predicate this view last set on the active selection.
let ownPred = null;

let drawnFor = null;

function axesColumns() {
  const groups = new Map(columnGroups());
  return (groups.get('Criteria') || []).concat(groups.get('Design variables') || []);
}

// About five round values from lo to hi, for an axis's ticks.
function niceTicks(lo, hi) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / 4;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((st) => st >= raw) || raw;
  const ticks = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) ticks.push(Number(t.toPrecision(12)));
  return ticks;
}

// A column's values as positions on its axis, with the names of a textual
// column as ticks. A numeric column some candidates lack (a NiMH design
// has no cell resistance) puts them at "n/a" below its values: plotly
// drops a line with a missing value, and with it the design.
function dimension(col) {
  if (!col.textual) {
    const values = S.candidates.map((s) => { const v = value(s, col); return typeof v === 'number' && Number.isFinite(v) ? v : NaN; });
    const dim = { label: col.label, values };
    let lo = Infinity;
    let hi = -Infinity;
    let missing = 0;
    for (const v of values) {
      if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } else missing += 1;
    }
    if (missing > 0 && missing < values.length) {
      const span = hi > lo ? hi - lo : Math.abs(hi) || 1;
      const na = lo - 0.2 * span;
      const ticks = niceTicks(lo, hi);
      Object.assign(dim, {
        values: values.map((v) => (Number.isFinite(v) ? v : na)),
        range: [na - 0.05 * span, Math.max(hi, ticks[ticks.length - 1])],
        tickvals: [na].concat(ticks),
        ticktext: ['n/a'].concat(ticks.map((t) => String(t))),
      });
    }
    return { col, dim, distinct: missing === values.length ? 0 : (hi > lo ? 2 : 1) + (missing > 0 ? 1 : 0) };
  }
  const names = [...new Set(S.candidates.map((s) => value(s, col)).filter((v) => v !== null).map(String))].sort();
  const index = new Map(names.map((n, k) => [n, k]));
  return {
    col,
    names,
    distinct: names.length + (S.candidates.some((s) => value(s, col) === null) ? 1 : 0),
    dim: {
      label: col.label,
      values: S.candidates.map((s) => { const v = value(s, col); return v === null ? NaN : index.get(String(v)); }),
      tickvals: names.map((_, k) => k),
      ticktext: names,
      range: [-0.5, Math.max(0, names.length - 1) + 0.5],
    },
  };
}

// The one value an axis not drawn has for every candidate.
function sharedValue(d) {
  const v = d.names ? d.names[0] : d.dim.values[0];
  return v === undefined || (typeof v === 'number' && !Number.isFinite(v)) ? 'n/a' : String(v);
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
  // An axis on which every candidate has the same value tells nothing and
  // crowds the others: it is named in the note instead of drawn.
  const all = axesColumns().map(dimension);
  dims = S.candidates.length > 1 ? all.filter((d) => d.distinct > 1) : all;
  const constant = all.filter((d) => !dims.includes(d));
  $('parcoords-note').textContent = HINT + (constant.length
    ? '; the same for every candidate, so not drawn: ' + constant.map((d) => d.col.label + ' = ' + sharedValue(d)).join(', ')
    : '');
  // Colour by a number as it is, by a name as its index among the names.
  let line = { color: '#1f77b4' };
  if (colour) {
    const c = dimension(colour);
    const colorbar = { title: { text: colour.label } };
    if (c.names) Object.assign(colorbar, { tickvals: c.dim.tickvals, ticktext: c.dim.ticktext });
    line = { color: c.dim.values.map((v) => (Number.isFinite(v) ? v : 0)), colorscale: 'Viridis', showscale: true, colorbar };
  }
  // Slanted axis titles, so that fourteen of them do not run together.
  const trace = { type: 'parcoords', dimensions: dims.map((d) => d.dim), line, labelangle: -20, labelside: 'top' };
  S.rendering += 1;
  return Plotly.react(box, [trace], { margin: { l: 80, r: 120, t: 110, b: 20 }, height: 400 }, { responsive: true, displaylogo: false })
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
