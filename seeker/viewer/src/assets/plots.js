// The plots: what each plot of the layout draws (its geometry, histogram bins
// and axis ranges), and building the two plotly figures of each grid row.
//
// Each row of the grid is two plotly figures stacked, with a canvas
// between them:
//
// - below, the points: every candidate in grey (WebGL for scatter plots),
//   with the grid lines, never interactive;
// - between, the highlights: each selection in its color and the
//   intersection in gold, drawn by overlay.js straight into the
//   canvas' pixels;
// - on top, the axes and the interaction (box and lasso selection, zoom,
//   pan, in the mode modes.js sets) with no WebGL trace, only invisible histogram bars
//   for their hover labels and bar selection.
//
// So a brush never redraws a WebGL trace. Plotly redraws every WebGL trace
// of a figure whenever one changes, and on every mouse move while a
// selection is dragged over one; with 20,000 candidates in 16 plots, where
// WebGL is drawn in software, that is about 0.5 s for one row's figure
// and 2 s for the grid (benches/viewer_brush.rs measures the page). Here a
// brush redraws only the highlight canvases, at a cost that grows with the
// highlighted points, also while it is being dragged. Both figures get the
// same explicit axis ranges, which the top one owns: a zoom or pan there
// is copied to the points below.

import { S, value, betterFirst } from './state.js';
import { $ } from './dom.js';
import { axisIds, gridShape, rowBox, parts, glPixelRatio } from './grid.js';
import { drawOverlay } from './overlay.js';
import { bindPlotEvents } from './brush.js';

const BASE = '#8c8c8c';

const HIST_BINS = 30;

// A column's values as positions on an axis: numbers as they are, the
// names of a textual column as the index of each in sorted order.
function axisOf(col) {
  if (!col.textual) return { col, categories: null, pos: (v) => (typeof v === 'number' ? v : null) };
  const names = [...new Set(S.candidates.map((s) => value(s, col)).filter((v) => v !== null).map(String))].sort();
  const index = new Map(names.map((n, k) => [n, k]));
  return { col, categories: names, pos: (v) => (v === null ? null : index.has(String(v)) ? index.get(String(v)) : null) };
}

// What plot `p` draws: the index in S.candidates of each candidate it
// shows, with its positions; a candidate lacking a value is left out.
function geometryOf(p) {
  const xa = axisOf(S.colByName.get(p.x));
  const ya = p.type === 'scatter' ? axisOf(S.colByName.get(p.y)) : null;
  const idx = [];
  const x = [];
  const y = [];
  const ids = [];
  S.candidates.forEach((s, k) => {
    const vx = xa.pos(value(s, xa.col));
    if (vx === null || !Number.isFinite(vx)) return;
    if (ya) {
      const vy = ya.pos(value(s, ya.col));
      if (vy === null || !Number.isFinite(vy)) return;
      y.push(vy);
    }
    idx.push(k);
    x.push(vx);
    ids.push(s.id);
  });
  const g = { type: p.type, p, xa, ya, idx: Int32Array.from(idx), x: Float64Array.from(x), y: Float64Array.from(y), ids };
  if (p.type === 'hist') g.bins = histBins(g);
  return g;
}

// A histogram's bars: HIST_BINS of them over the values' span (a value's
// bar is floor((v - start) / size)), or one per name of a textual column.
function histBins(g) {
  let min = Infinity;
  let max = -Infinity;
  for (const v of g.x) { if (v < min) min = v; if (v > max) max = v; }
  let bins;
  if (g.xa.categories) bins = { start: -0.5, size: 1, count: g.xa.categories.length };
  else if (!Number.isFinite(min)) bins = { start: -0.5, size: 1, count: 1 };
  else {
    const size = max > min ? (max - min) / HIST_BINS : 1;
    bins = { start: min - size / 2, size, count: max > min ? HIST_BINS + 1 : 1 };
  }
  bins.end = bins.start + bins.count * bins.size;
  bins.of = (v) => Math.min(bins.count - 1, Math.max(0, Math.floor((v - bins.start) / bins.size)));
  const counts = new Array(bins.count).fill(0);
  for (const v of g.x) counts[bins.of(v)] += 1;
  bins.max = Math.max(1, ...counts);
  return bins;
}

// The axis ranges both figures get: the data's span with a margin, high
// to low on a flipped axis.
function spanOf(values, categories, flip) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (categories) { lo = -0.5; hi = Math.max(0, categories.length - 1) + 0.5; }
  else if (!Number.isFinite(lo)) { lo = 0; hi = 1; }
  else {
    const pad = hi > lo ? (hi - lo) * 0.04 : Math.max(1, Math.abs(lo) * 0.04);
    lo -= pad;
    hi += pad;
  }
  return flip ? [hi, lo] : [lo, hi];
}

export function rangesOf(g) {
  if (g.type === 'scatter') {
    return { x: spanOf(g.x, g.xa.categories, g.p.flipX), y: spanOf(g.y, g.ya.categories, g.p.flipY) };
  }
  return { x: [g.bins.start, g.bins.end], y: [0, g.bins.max * 1.05] };
}

// Tick labels of a textual column: its names at their indices.
function categoryTicks(axis) {
  return axis && axis.categories
    ? { tickmode: 'array', tickvals: axis.categories.map((_, k) => k), ticktext: axis.categories }
    : {};
}

// An axis' title: the column's label with its unit and, for a criterion,
// which way is better. The mark's triangle points along the axis (a y
// title is turned a quarter left, so there "◀" points down).
export function axisTitle(col, flip) {
  const first = betterFirst(col, flip);
  if (first === null) return col.label;
  return first ? col.label + '  ◀ better' : col.label + '  better ▶';
}

// The two figures of row r: `top` with the axes and the interaction,
// `points` with the points and the grid.
function rowFigures(r, cols) {
  const l = S.layout;
  const top = r === 0 ? 20 : 10;
  const base = {
    height: 330 + top,
    margin: { l: 60, r: 20, t: top, b: 50 },
    showlegend: false,
  };
  S.figureRevision += 1;
  const upper = Object.assign({}, base, {
    dragmode: S.dragmode,
    hovermode: 'closest',
    paper_bgcolor: 'rgba(0,0,0,0)',
    plot_bgcolor: 'rgba(0,0,0,0)',
    uirevision: 'viewer',
    // A rebuilt figure drops plotly's own selection: its point indices
    // would point into the previous traces.
    selectionrevision: S.figureRevision,
  });
  const lower = Object.assign({}, base, { hovermode: false });
  const upperTraces = [];
  const lowerTraces = [];
  const traceIds = [];
  for (let c = 0; c < cols; c++) {
    const i = r * cols + c;
    const p = l.plots[i];
    if (!p) break;
    const ax = axisIds(c);
    const g = geometryOf(p);
    S.geom[i] = g;
    const range = rangesOf(g);
    // Room on the left of every plot but the first (which has the
    // figure's margin) for its y axis' ticks and title.
    const left = c === 0 ? 0 : 0.16 / cols;
    const domain = [c / cols + left, (c + 1) / cols - 0.02 / cols];
    const yTitle = p.type === 'scatter' ? axisTitle(g.ya.col, p.flipY) : 'count';
    upper[ax.xKey] = Object.assign({
      domain, anchor: ax.y, title: { text: axisTitle(g.xa.col, p.type === 'scatter' && p.flipX) }, range: range.x, autorange: false,
      showgrid: false, zeroline: false, uirevision: p.x + (p.flipX ? '-r' : ''),
    }, categoryTicks(g.xa));
    upper[ax.yKey] = Object.assign({
      domain: [0, 1], anchor: ax.x, title: { text: yTitle }, range: range.y, autorange: false,
      showgrid: false, zeroline: false, uirevision: yTitle + (p.flipY ? '-r' : ''),
    }, categoryTicks(g.ya));
    lower[ax.xKey] = Object.assign({ domain, anchor: ax.y, range: range.x, autorange: false, showticklabels: false, ticks: '' }, categoryTicks(g.xa));
    lower[ax.yKey] = Object.assign({ domain: [0, 1], anchor: ax.x, range: range.y, autorange: false, showticklabels: false, ticks: '' }, categoryTicks(g.ya));
    if (p.type === 'scatter') {
      lowerTraces.push({
        type: 'scattergl', mode: 'markers', x: g.x, y: g.y, xaxis: ax.x, yaxis: ax.y,
        marker: { symbol: 'x', size: 5, color: BASE }, hoverinfo: 'skip',
      });
      // plotly draws the axes of a subplot only for a trace on them: an
      // empty one, which costs nothing to select from.
      upperTraces.push({ type: 'scatter', mode: 'markers', x: [], y: [], xaxis: ax.x, yaxis: ax.y, hoverinfo: 'skip' });
      traceIds.push({ plot: i, ids: [] });
    } else {
      const bins = { start: g.bins.start, end: g.bins.end, size: g.bins.size };
      lowerTraces.push({
        type: 'histogram', x: g.x, xaxis: ax.x, yaxis: ax.y, xbins: bins, autobinx: false,
        marker: { color: BASE }, opacity: 0.5, hoverinfo: 'skip',
      });
      upperTraces.push({
        type: 'histogram', x: g.x, xaxis: ax.x, yaxis: ax.y, xbins: bins, autobinx: false,
        name: 'candidates', marker: { color: 'rgba(0,0,0,0)' },
        selected: { marker: { opacity: 1 } }, unselected: { marker: { opacity: 1 } },
        hoverlabel: { bgcolor: '#444' },
      });
      traceIds.push({ plot: i, ids: g.ids });
    }
  }
  return { upper, upperTraces, lower, lowerTraces, traceIds };
}

export function renderPlots() {
  const t0 = performance.now();
  const { cols, rows } = gridShape();
  const box = $('plots');
  while (box.children.length > rows) {
    const last = box.lastChild;
    Plotly.purge(last.children[0]);
    Plotly.purge(last.children[2]);
    last.remove();
  }
  S.geom.length = S.layout.plots.length;
  // WebGL drawn at the screen's own pixel ratio, not plotly's default of
  // 2: on an ordinary screen that is a quarter of the pixels to draw.
  const ratio = glPixelRatio();
  // The page's own toolbar (modes.js) sets the drag mode of every figure
  // and resets the axes, so plotly's mode bar is not shown.
  const topConfig = {
    responsive: true,
    displayModeBar: false,
    doubleClick: 'reset',
  };
  const pointsConfig = { responsive: true, staticPlot: true, plotGlPixelRatio: ratio };
  const done = [];
  for (let r = 0; r < rows; r++) {
    const key = JSON.stringify([S.candFor, cols, S.layout.plots.slice(r * cols, (r + 1) * cols)]);
    const row = rowBox(r);
    if (row.dataset.key === key) continue;
    row.dataset.key = key;
    const f = rowFigures(r, cols);
    S.traceIds[r] = f.traceIds;
    const p = parts(r);
    S.rendering += 1;
    S.figures += 1;
    // The top figure first: it may keep a zoom the user made (its
    // uirevision), and the points follow its ranges.
    done.push(Plotly.react(p.top, f.upperTraces, f.upper, topConfig)
      .then(() => Plotly.react(p.points, f.lowerTraces, withRanges(f.lower, p.top, cols), pointsConfig))
      .finally(() => { S.rendering -= 1; }));
    // plotly makes the div an event emitter in its first react.
    if (!p.top.dataset.bound) {
      bindPlotEvents(p.top, r);
      p.top.dataset.bound = 'yes';
    }
  }
  return Promise.all(done).then(() => {
    for (let r = 0; r < rows; r++) drawOverlay(r);
    S.renders += 1;
    S.lastRenderMs = performance.now() - t0;
  });
}

// A layout with the axis ranges of figure `gd`.
function withRanges(layout, gd, cols) {
  const fl = gd._fullLayout;
  for (let c = 0; c < cols; c++) {
    const ax = axisIds(c);
    for (const k of [ax.xKey, ax.yKey]) {
      if (fl[k] && layout[k]) layout[k].range = fl[k].range.slice();
    }
  }
  return layout;
}
