// What the pointer does in the plots: box and lasso brushing (with the
// highlights following a drag), timing a brush, a zoom or pan copied to the
// points figure, the hover label of the scatter plots and a click on a
// point, which shows it in the inspector.

import { S, value } from './state.js';
import { fmt } from './dom.js';
import { axisIds, gridShape, parts, figureOf, scaleOf } from './grid.js';
import { drawOverlay } from './overlay.js';
import { setActivePredicate } from './selections.js';
import { inspect } from './inspector.js';

// Records how long a brush took, from plotly's selection event to the
// frame that shows its highlight in every plot: the second animation
// frame after the plots are drawn comes after the first has been painted.
function timeBrush(t0, done) {
  Promise.resolve(done).then(() => requestAnimationFrame(() => requestAnimationFrame(() => {
    S.lastBrush = { selectedAt: t0, drawnAt: performance.now() };
    S.brushes += 1;
  })));
}

// The plot of row r a selection event came from, by the axes it names.
function eventPlot(r, ev) {
  const { cols } = gridShape();
  const box = ev.range || ev.lassoPoints;
  if (!box) return -1;
  for (let c = 0; c < cols; c++) {
    const ax = axisIds(c);
    if (box[ax.x] !== undefined && box[ax.y] !== undefined) return r * cols + c;
  }
  return -1;
}

// A box's span on one axis as a predicate's dimension: a range of a
// number, or the names of a textual column whose positions it covers.
function dimOf(axis, lo, hi) {
  if (!axis.categories) return { col: axis.col.name, min: lo, max: hi };
  return { col: axis.col.name, values: axis.categories.filter((_, k) => k >= lo && k <= hi) };
}

// What a box or lasso selects, as a predicate (predicates.js) that holds
// for later arrivals inside it too: in a scatter plot the region in its two
// columns, in a histogram the bars plotly selected.
function predicateFromEvent(r, ev) {
  if (!ev) return null;
  const i = eventPlot(r, ev);
  const g = S.geom[i];
  if (!g) return null;
  const ax = axisIds(i % gridShape().cols);
  if (g.type === 'scatter') {
    if (ev.range) {
      const [x0, x1] = ev.range[ax.x].slice().sort((a, b) => a - b);
      const [y0, y1] = ev.range[ax.y].slice().sort((a, b) => a - b);
      return { kind: 'box', dims: [dimOf(g.xa, x0, x1), dimOf(g.ya, y0, y1)] };
    }
    return {
      kind: 'lasso', x: g.xa.col.name, y: g.ya.col.name,
      xs: ev.lassoPoints[ax.x].map(Number), ys: ev.lassoPoints[ax.y].map(Number),
      xcats: g.xa.categories, ycats: g.ya.categories,
    };
  }
  const bars = new Set();
  for (const pt of ev.points || []) {
    const t = (S.traceIds[r] || [])[pt.curveNumber];
    if (!t || t.plot !== i) continue;
    const nums = Array.isArray(pt.pointNumbers) ? pt.pointNumbers : [pt.pointNumber];
    // The histogram's trace is the plot's geometry: point k is g.x[k].
    for (const k of nums) if (k >= 0 && k < g.x.length) bars.add(g.bins.of(g.x[k]));
  }
  if (!bars.size) return null;
  if (g.xa.categories) {
    return { kind: 'box', dims: [{ col: g.xa.col.name, values: [...bars].map((b) => g.xa.categories[b]) }] };
  }
  return { kind: 'bins', col: g.xa.col.name, start: g.bins.start, size: g.bins.size, bins: [...bars].sort((a, b) => a - b) };
}

// Plotly keeps the outline of every box or lasso drawn in a figure; only
// the last one drawn is the active selection's, so the others go (the
// top figures have no WebGL, so this redraws little).
// With no row to keep, every outline goes.
export function clearOutlines(keepRow, keepAxes) {
  const { rows } = gridShape();
  for (let r = 0; r < rows; r++) {
    const top = figureOf(r);
    const list = (top && top.layout && top.layout.selections) || [];
    if (!list.length) continue;
    const keep = keepAxes && r === keepRow ? list.filter((s) => s && s.xref === keepAxes.x && s.yref === keepAxes.y) : [];
    if (keep.length === list.length) continue;
    S.rendering += 1;
    Plotly.relayout(top, { selections: keep }).finally(() => { S.rendering -= 1; });
  }
}

// While a box or lasso is dragged, the highlights follow it: at most one
// redraw per frame, of the overlays only.
let preview = null;

let previewPending = false;

function previewBrush(r, ev) {
  preview = { r, ev };
  if (previewPending) return;
  previewPending = true;
  requestAnimationFrame(() => {
    previewPending = false;
    const p = preview;
    preview = null;
    if (!p || S.rendering > 0) return;
    const sel = S.selections[S.active];
    if (!sel) return;
    sel.pred = predicateFromEvent(p.r, p.ev);
    S.selRev += 1;
    S.previews += 1;
    const { rows } = gridShape();
    for (let k = 0; k < rows; k++) drawOverlay(k);
  });
}

export function bindPlotEvents(gd, r) {
  gd.on('plotly_selecting', (ev) => {
    if (S.rendering > 0 || !ev || eventPlot(r, ev) < 0) return;
    previewBrush(r, ev);
  });
  gd.on('plotly_selected', (ev) => {
    // Without a box or lasso (a click) there is nothing to select.
    if (S.rendering > 0 || !ev || eventPlot(r, ev) < 0) return;
    preview = null;
    const t0 = performance.now();
    const i = eventPlot(r, ev);
    const ax = axisIds(i % gridShape().cols);
    timeBrush(t0, setActivePredicate(predicateFromEvent(r, ev)));
    clearOutlines(r, ax);
  });
  gd.on('plotly_deselect', () => {
    if (S.rendering > 0) return;
    preview = null;
    setActivePredicate(null);
  });
  gd.on('plotly_relayout', () => followRanges(r));
  gd.on('plotly_afterplot', () => drawOverlay(r));
  gd.addEventListener('mousemove', (ev) => hover(r, ev));
  gd.addEventListener('mousedown', (ev) => { pressedAt = [ev.clientX, ev.clientY]; });
  gd.addEventListener('click', (ev) => click(r, ev));
  gd.addEventListener('mouseleave', () => { parts(r).tip.style.display = 'none'; });
}

// Where the button went down, so that a click is told from a drag.
let pressedAt = null;

// A click on a point of a scatter plot (not the end of a drag) shows it in
// the inspector.
function click(r, ev) {
  const moved = pressedAt ? Math.hypot(ev.clientX - pressedAt[0], ev.clientY - pressedAt[1]) : 0;
  pressedAt = null;
  if (moved > 4) return;
  const near = nearest(r, ev);
  if (near) inspect(S.candidates[near.g.idx[near.k]].id);
}

// The nearest scatter point of row r within 8 px of the pointer, if any.
function nearest(r, ev) {
  const p = parts(r);
  const fl = p.top._fullLayout;
  if (!fl) return null;
  const b = p.top.getBoundingClientRect();
  const mx = ev.clientX - b.left;
  const my = ev.clientY - b.top;
  const { cols } = gridShape();
  let best = null;
  for (let c = 0; c < cols; c++) {
    const g = S.geom[r * cols + c];
    if (!g || g.type !== 'scatter') continue;
    const ax = axisIds(c);
    const xa = fl[ax.xKey];
    const ya = fl[ax.yKey];
    if (mx < xa._offset || mx > xa._offset + xa._length || my < ya._offset || my > ya._offset + ya._length) continue;
    const sx = scaleOf(xa, false);
    const sy = scaleOf(ya, true);
    let d2 = 64;
    for (let k = 0; k < g.idx.length; k++) {
      const dx = sx(g.x[k]) - mx;
      const dy = sy(g.y[k]) - my;
      const d = dx * dx + dy * dy;
      if (d < d2) { d2 = d; best = { g, k }; }
    }
  }
  return best;
}

// A hover label for the scatter plots, whose points are not in the top
// figure: the nearest candidate within 8 px of the pointer.
function hover(r, ev) {
  const p = parts(r);
  const best = ev.buttons ? null : nearest(r, ev);
  if (!best) { p.tip.style.display = 'none'; return; }
  const b = p.top.getBoundingClientRect();
  const mx = ev.clientX - b.left;
  const my = ev.clientY - b.top;
  const s = S.candidates[best.g.idx[best.k]];
  const show = (axis) => axis.col.label + ': ' + fmt(value(s, axis.col));
  p.tip.textContent = 'id ' + s.id + '\n' + show(best.g.xa) + '\n' + show(best.g.ya);
  p.tip.style.left = (mx + 12) + 'px';
  p.tip.style.top = (my + 12) + 'px';
  p.tip.style.display = 'block';
}

// The axis ranges of a figure, as a layout update.
function rangesFrom(gd, cols) {
  const out = {};
  const fl = gd._fullLayout;
  for (let c = 0; c < cols; c++) {
    const ax = axisIds(c);
    for (const k of [ax.xKey, ax.yKey]) {
      if (fl[k]) out[k + '.range'] = fl[k].range.slice();
    }
  }
  return out;
}

// After a zoom or pan in the top figure of row r: the points follow.
function followRanges(r) {
  const p = parts(r);
  if (!p || !p.points._fullLayout || !p.top._fullLayout) return;
  const { cols } = gridShape();
  const want = rangesFrom(p.top, cols);
  const have = rangesFrom(p.points, cols);
  const update = {};
  for (const k of Object.keys(want)) {
    if (!have[k] || want[k][0] !== have[k][0] || want[k][1] !== have[k][1]) update[k] = want[k];
  }
  drawOverlay(r);
  if (Object.keys(update).length) Plotly.relayout(p.points, update);
}
