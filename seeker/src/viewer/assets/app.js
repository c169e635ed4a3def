// The Viewer page's logic: loads the run and its survivors from the JSON API,
// keeps the exploration state (plot layout, named selections, narrowing
// history, table sort), draws the plot grid with plotly.js and the linked
// highlights of the selections on canvases over it, and polls for new and
// evicted survivors. `window.seekerViewer` exposes the state so that
// notebooks and the browser tests can query and drive it.
(function () {
  'use strict';

  const PALETTE = ['#d62728', '#9467bd', '#2ca02c', '#1f77b4', '#ff7f0e', '#17becf', '#8c564b', '#e377c2'];
  const GOLD = '#ffd700';
  const BASE = '#8c8c8c';
  const TABLE_ROWS = 1000;
  const HIST_BINS = 30;

  const params = new URLSearchParams(location.search);
  const token = params.get('token');
  const pollMs = Math.max(100, Number(params.get('poll')) || 2000);

  const S = {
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
    ready: false,
    renders: 0,
    lastRenderMs: 0,
    brushes: 0,
    lastBrush: null,
    polls: 0,
    timings: {},
  };

  const $ = (id) => document.getElementById(id);

  function showError(msg) {
    $('error').textContent = msg || '';
  }

  function authHeaders() {
    return token ? { Authorization: 'Bearer ' + token } : {};
  }

  async function getJson(path) {
    const resp = await fetch(path, { headers: authHeaders(), cache: 'no-store' });
    if (resp.status === 304) return null;
    const body = await resp.json().catch(() => ({ error: 'response is not JSON' }));
    if (!resp.ok) throw new Error(path + ': ' + (body.error || resp.status));
    return body;
  }

  // ---- columns: design variables and metrics, addressed by name ----

  function columnsFrom(meta) {
    const cols = [{ name: 'id', unit: '', kind: 'id', textual: false, sense: null, index: -1 }];
    meta.variables.forEach((v, i) =>
      cols.push({ name: v.name, unit: v.unit, kind: 'variable', textual: v.textual, sense: null, index: i }));
    meta.metrics.forEach((m, i) =>
      cols.push({ name: m.name, unit: m.unit, kind: 'metric', textual: false, sense: m.sense, index: i }));
    return cols;
  }

  function value(s, col) {
    if (col.kind === 'id') return s.id;
    const v = col.kind === 'variable' ? s.design[col.index] : s.metrics[col.index];
    return v === undefined ? null : v;
  }

  function plotColumns() {
    return S.cols.filter((c) => c.kind !== 'id');
  }

  // ---- layout, kept in the URL hash so that a view can be shared ----

  function defaultLayout() {
    const metrics = S.cols.filter((c) => c.kind === 'metric');
    let crit = metrics.filter((c) => c.sense);
    if (crit.length < 2) crit = metrics;
    if (crit.length < 2) crit = plotColumns();
    const plots = [];
    for (let i = 0; i + 1 < crit.length && plots.length < 4; i += 2) {
      plots.push(scatterSpec(crit[i], crit[i + 1]));
    }
    if (crit.length % 2 === 1 && crit.length > 2 && plots.length < 4) {
      plots.push(scatterSpec(crit[crit.length - 1], crit[0]));
    }
    if (plots.length === 0 && crit.length === 1) plots.push({ type: 'hist', x: crit[0].name });
    return { cols: 2, plots };
  }

  function scatterSpec(x, y) {
    // "Good" to the left: a criterion to maximise is drawn with its axis flipped.
    return { type: 'scatter', x: x.name, y: y.name, flipX: x.sense === 'max', flipY: false };
  }

  function validLayout(l) {
    if (!l || !Array.isArray(l.plots)) return null;
    const plots = [];
    for (const p of l.plots) {
      if (!p || !S.colByName.has(p.x)) continue;
      if (p.type === 'hist') plots.push({ type: 'hist', x: p.x });
      else if (p.type === 'scatter' && S.colByName.has(p.y)) {
        plots.push({ type: 'scatter', x: p.x, y: p.y, flipX: !!p.flipX, flipY: !!p.flipY });
      }
    }
    const cols = Math.min(6, Math.max(1, Math.round(Number(l.cols) || 2)));
    return { cols, plots };
  }

  function layoutFromHash() {
    const h = new URLSearchParams(location.hash.slice(1)).get('layout');
    if (!h) return null;
    try {
      return validLayout(JSON.parse(h));
    } catch (e) {
      showError('the layout in the URL is not valid: ' + e.message);
      return null;
    }
  }

  function writeHash() {
    const hash = '#layout=' + encodeURIComponent(JSON.stringify(S.layout));
    history.replaceState(null, '', location.pathname + location.search + hash);
  }

  // ---- narrowing history ----

  function stepKeeps(step, s) {
    if (step.kind === 'ids') return step.ids.has(s.id);
    const col = S.colByName.get(step.col);
    if (!col) return true;
    const v = value(s, col);
    if (step.kind === 'values') return step.values.includes(String(v));
    if (v === null || typeof v !== 'number') return false;
    return v >= step.min && v <= step.max;
  }

  function computeCandidates() {
    if (S.candFor === S.candRev) return;
    const active = S.steps.slice(0, S.pos);
    S.candidates = S.survivors.filter((s) => active.every((st) => stepKeeps(st, s)));
    S.candFor = S.candRev;
  }

  function pushStep(step) {
    S.steps = S.steps.slice(0, S.pos);
    S.steps.push(step);
    S.pos = S.steps.length;
    S.candRev += 1;
    update();
  }

  function undo() {
    if (S.pos > 0) { S.pos -= 1; S.candRev += 1; update(); }
  }

  function redo() {
    if (S.pos < S.steps.length) { S.pos += 1; S.candRev += 1; update(); }
  }

  function goTo(pos) {
    S.pos = Math.max(0, Math.min(S.steps.length, pos));
    S.candRev += 1;
    update();
  }

  // ---- selections ----

  function newSelection(name) {
    const n = S.selections.length;
    S.selections.push({ name: name || 'Selection ' + (n + 1), color: PALETTE[n % PALETTE.length], ids: new Set() });
    S.active = S.selections.length - 1;
    S.selRev += 1;
    update();
  }

  // Which current candidates each selection holds, and which are in every
  // non-empty selection (the gold intersection): a flag per candidate (by
  // its index in S.candidates) and layer, with the counts.
  function layerState() {
    const key = S.candFor + ':' + S.selRev;
    if (S.layerCache && S.layerCache.key === key) return S.layerCache;
    const cand = S.candidates;
    const n = cand.length;
    const sel = S.selections.map((sl) => {
      const flags = new Uint8Array(n);
      let count = 0;
      if (sl.ids.size > 0) {
        for (let k = 0; k < n; k++) {
          if (sl.ids.has(cand[k].id)) { flags[k] = 1; count += 1; }
        }
      }
      return { flags, count };
    });
    const nonEmpty = sel.filter((l) => l.count > 0);
    const gold = new Uint8Array(n);
    let goldCount = 0;
    if (nonEmpty.length >= 2) {
      for (let k = 0; k < n; k++) {
        if (nonEmpty.every((l) => l.flags[k])) { gold[k] = 1; goldCount += 1; }
      }
    }
    S.layerCache = { key, sel, gold, goldCount };
    return S.layerCache;
  }

  function flagged(flags) {
    return S.candidates.filter((_, k) => flags[k]);
  }

  function members(sel) {
    const j = S.selections.indexOf(sel);
    return j < 0 ? [] : flagged(layerState().sel[j].flags);
  }

  function memberCount(sel) {
    const j = S.selections.indexOf(sel);
    return j < 0 ? 0 : layerState().sel[j].count;
  }

  function intersection() {
    return flagged(layerState().gold);
  }

  function setActiveIds(ids) {
    const sel = S.selections[S.active];
    if (!sel) return Promise.resolve();
    sel.ids = new Set(ids);
    S.selRev += 1;
    return update();
  }

  // Records how long a brush took, from plotly's selection event to the
  // frame that shows its highlight in every plot: the second animation
  // frame after the plots are drawn comes after the first has been painted.
  function timeBrush(t0, done) {
    Promise.resolve(done).then(() => requestAnimationFrame(() => requestAnimationFrame(() => {
      S.lastBrush = { selectedAt: t0, drawnAt: performance.now() };
      S.brushes += 1;
    })));
  }

  function narrowTo(ids, label) {
    if (ids.length === 0) {
      showError('nothing to narrow to: the selection holds no current candidate');
      return;
    }
    showError('');
    pushStep({ kind: 'ids', ids: new Set(ids), label: label + ' (' + ids.length + ')' });
  }

  function narrowToSelection() {
    const sel = S.selections[S.active];
    if (sel) narrowTo(members(sel).map((s) => s.id), sel.name);
  }

  function narrowToIntersection() {
    narrowTo(intersection().map((s) => s.id), 'intersection');
  }

  // A structural constraint: {values: [...]} for a textual variable, or
  // {min, max} (either may be absent) for a number.
  function addConstraint(colName, spec) {
    const col = S.colByName.get(colName);
    if (!col) throw new Error('no such column: ' + colName);
    if (col.textual) {
      const values = (spec.values || []).map(String);
      pushStep({ kind: 'values', col: colName, values, label: colName + ' in {' + values.join(', ') + '}' });
    } else {
      const min = spec.min === undefined || spec.min === null || spec.min === '' ? -Infinity : Number(spec.min);
      const max = spec.max === undefined || spec.max === null || spec.max === '' ? Infinity : Number(spec.max);
      if (Number.isNaN(min) || Number.isNaN(max)) throw new Error('the bounds must be numbers');
      pushStep({ kind: 'range', col: colName, min, max, label: colName + ' in [' + min + ', ' + max + ']' });
    }
  }

  // ---- plots ----
  //
  // Each row of the grid is two plotly figures stacked, with a canvas
  // between them:
  //
  // - below, the points: every candidate in grey (WebGL for scatter plots),
  //   with the grid lines, never interactive;
  // - between, the highlights: each selection in its color and the
  //   intersection in gold, drawn by this script straight into the
  //   canvas' pixels;
  // - on top, the axes and the interaction (box and lasso selection, zoom,
  //   pan, the mode bar) with no WebGL trace, only invisible histogram bars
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

  function axisIds(i) {
    const n = i === 0 ? '' : String(i + 1);
    return { n, x: 'x' + n, y: 'y' + n, xKey: 'xaxis' + n, yKey: 'yaxis' + n };
  }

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

  function rangesOf(g) {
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
      const yTitle = p.type === 'scatter' ? p.y : 'count';
      upper[ax.xKey] = Object.assign({
        domain, anchor: ax.y, title: { text: p.x }, range: range.x, autorange: false,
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

  function gridShape() {
    const n = S.layout.plots.length;
    const cols = Math.max(1, Math.min(S.layout.cols, n || 1));
    return { cols, rows: Math.ceil(n / cols) };
  }

  let rendering = 0;

  // Row r of the grid: the points figure, the highlight canvas and the top
  // figure, stacked in that order; the canvas lets the pointer through.
  function rowBox(r) {
    const box = $('plots');
    while (box.children.length <= r) {
      const row = el('div', { className: 'plot-row' });
      row.append(
        el('div', { className: 'plot-points' }),
        el('canvas', { className: 'plot-overlay' }),
        el('div', { className: 'plot-figure' }),
        el('div', { className: 'plot-tip' }),
      );
      box.appendChild(row);
    }
    return box.children[r];
  }

  const parts = (r) => {
    const row = $('plots').children[r];
    return row ? { row, points: row.children[0], canvas: row.children[1], top: row.children[2], tip: row.children[3] } : null;
  };

  function figureOf(r) {
    const p = parts(r);
    return p ? p.top : null;
  }

  function glPixelRatio() {
    return Math.min(4, Math.max(1, window.devicePixelRatio || 1));
  }

  function renderPlots() {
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
    const topConfig = {
      responsive: true,
      displaylogo: false,
      modeBarButtonsToAdd: ['select2d', 'lasso2d'],
      // The top figure has no data of its own to autoscale to: resetting
      // goes back to the ranges of the candidates.
      modeBarButtonsToRemove: ['autoScale2d'],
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
      rendering += 1;
      S.figures += 1;
      // The top figure first: it may keep a zoom the user made (its
      // uirevision), and the points follow its ranges.
      done.push(Plotly.react(p.top, f.upperTraces, f.upper, topConfig)
        .then(() => Plotly.react(p.points, f.lowerTraces, withRanges(f.lower, p.top, cols), pointsConfig))
        .finally(() => { rendering -= 1; }));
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

  // The highlight layers in drawing order: the selections, then their
  // intersection on top.
  function highlightLayers() {
    const L = layerState();
    const out = L.sel.map((s, j) => ({ flags: s.flags, count: s.count, color: S.selections[j].color, alpha: 0.55 }));
    out.push({ flags: L.gold, count: L.goldCount, color: GOLD, alpha: 0.9 });
    return out;
  }

  // An axis' scale: the figure pixel of a position on it.
  function scaleOf(ax, vertical) {
    const r0 = Number(ax.range[0]);
    const k = ax._length / (Number(ax.range[1]) - r0);
    const off = ax._offset;
    const len = ax._length;
    return vertical ? (c) => off + len - (c - r0) * k : (c) => off + (c - r0) * k;
  }

  function rgba32(hex) {
    const n = parseInt(hex.slice(1), 16);
    // Canvas pixels are RGBA bytes, so one little-endian 32-bit word is ABGR.
    return ((255 << 24) | ((n & 0xff) << 16) | (n & 0xff00) | ((n >> 16) & 0xff)) >>> 0;
  }

  // Draws the highlights of row r's plots on its canvas, on the axes of its
  // top figure.
  function drawOverlay(r) {
    const p = parts(r);
    const fl = p && p.top._fullLayout;
    if (!fl || !fl._size) return;
    const t0 = performance.now();
    const canvas = p.canvas;
    const ratio = glPixelRatio();
    const w = Math.round(fl.width * ratio);
    const h = Math.round(fl.height * ratio);
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
      canvas.style.width = fl.width + 'px';
      canvas.style.height = fl.height + 'px';
      p.row.pixels = null;
    }
    const ctx = canvas.getContext('2d');
    const layers = highlightLayers();
    if (!layers.some((ly) => ly.count > 0)) {
      ctx.clearRect(0, 0, w, h);
      S.overlayMs = performance.now() - t0;
      return;
    }
    if (!p.row.pixels) p.row.pixels = ctx.createImageData(w, h);
    const img = p.row.pixels;
    const px = new Uint32Array(img.data.buffer);
    px.fill(0);
    const { cols } = gridShape();
    const hists = [];
    for (let c = 0; c < cols; c++) {
      const g = S.geom[r * cols + c];
      if (!g) break;
      const ax = axisIds(c);
      const xa = fl[ax.xKey];
      const ya = fl[ax.yKey];
      if (!xa || !ya) continue;
      if (g.type === 'scatter') drawMarks(px, w, h, ratio, g, xa, ya, layers);
      else hists.push({ g, xa, ya });
    }
    ctx.putImageData(img, 0, 0);
    for (const hs of hists) drawBars(ctx, ratio, hs, layers);
    S.overlayMs = performance.now() - t0;
  }

  // Scratch space of drawMarks, kept between draws so that brushing does
  // not churn the garbage collector.
  let lastLayer = new Int32Array(0);

  // Each highlighted point as an "x", 7 px across and 2 px thick, clipped
  // to its plot's area, in the color of the last layer that holds it. Each
  // point is drawn once, layer by layer so that the later layers' marks
  // cover the earlier ones where they overlap.
  function drawMarks(px, w, h, ratio, g, xa, ya, layers) {
    // Device pixels of a position: bx + x * mx across, by + y * my down.
    const rx = Number(xa.range[0]);
    const ry = Number(ya.range[0]);
    const mx = (xa._length / (Number(xa.range[1]) - rx)) * ratio;
    const my = (-ya._length / (Number(ya.range[1]) - ry)) * ratio;
    const bx = xa._offset * ratio - rx * mx;
    const by = (ya._offset + ya._length) * ratio - ry * my;
    const left = Math.max(0, Math.floor(xa._offset * ratio));
    const right = Math.min(w, Math.ceil((xa._offset + xa._length) * ratio));
    const top = Math.max(0, Math.floor(ya._offset * ratio));
    const bottom = Math.min(h, Math.ceil((ya._offset + ya._length) * ratio));
    const half = Math.round(3 * ratio);
    const thick = Math.max(2, Math.round(1.5 * ratio));
    const shift = thick >> 1;
    const n = g.idx.length;
    const used = [];
    layers.forEach((ly, j) => { if (ly.count) used.push(j); });
    // The last layer that holds each point, or -1.
    if (lastLayer.length < n) lastLayer = new Int32Array(n);
    for (let k = 0; k < n; k++) {
      const c = g.idx[k];
      lastLayer[k] = -1;
      for (let a = used.length - 1; a >= 0; a--) {
        if (layers[used[a]].flags[c]) { lastLayer[k] = used[a]; break; }
      }
    }
    for (const j of used) {
      const color = rgba32(layers[j].color);
      for (let k = 0; k < n; k++) {
        if (lastLayer[k] !== j) continue;
        const cx = Math.round(bx + g.x[k] * mx);
        const cy = Math.round(by + g.y[k] * my);
        const x0 = cx - half - shift;
        const x1 = cx + half - shift + thick;
        if (x1 <= left || x0 >= right || cy + half < top || cy - half >= bottom) continue;
        if (x0 >= left && x1 <= right && cy - half >= top && cy + half < bottom) {
          // Wholly inside: no clipping.
          for (let t = -half; t <= half; t++) {
            const a = (cy + t) * w + cx + t - shift;
            const b = (cy - t) * w + cx + t - shift;
            for (let d = 0; d < thick; d++) { px[a + d] = color; px[b + d] = color; }
          }
          continue;
        }
        for (let t = -half; t <= half; t++) {
          const y1 = cy + t;
          const y2 = cy - t;
          const row1 = y1 >= top && y1 < bottom ? y1 * w : -1;
          const row2 = y2 >= top && y2 < bottom ? y2 * w : -1;
          for (let d = 0; d < thick; d++) {
            const x = cx + t + d - shift;
            if (x < left || x >= right) continue;
            if (row1 >= 0) px[row1 + x] = color;
            if (row2 >= 0) px[row2 + x] = color;
          }
        }
      }
    }
  }

  // Each layer's count per bar of a histogram, over the grey bar of all
  // candidates.
  function drawBars(ctx, ratio, hs, layers) {
    const { g, xa, ya } = hs;
    const sx = scaleOf(xa, false);
    const sy = scaleOf(ya, true);
    const b = g.bins;
    ctx.save();
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    ctx.beginPath();
    ctx.rect(xa._offset, ya._offset, xa._length, ya._length);
    ctx.clip();
    for (const ly of layers) {
      if (!ly.count) continue;
      const counts = new Array(b.count).fill(0);
      for (let k = 0; k < g.idx.length; k++) if (ly.flags[g.idx[k]]) counts[b.of(g.x[k])] += 1;
      ctx.globalAlpha = ly.alpha;
      ctx.fillStyle = ly.color;
      counts.forEach((n, j) => {
        if (!n) return;
        const x0 = sx(b.start + j * b.size);
        const x1 = sx(b.start + (j + 1) * b.size);
        const y0 = sy(0);
        const y1 = sy(n);
        ctx.fillRect(Math.min(x0, x1), Math.min(y0, y1), Math.abs(x1 - x0), Math.abs(y1 - y0));
      });
    }
    ctx.restore();
  }

  // ---- brushing ----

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

  function insidePolygon(xs, ys, x, y) {
    let inside = false;
    for (let a = 0, b = xs.length - 1; a < xs.length; b = a++) {
      if ((ys[a] > y) !== (ys[b] > y) && x < xs[a] + ((y - ys[a]) / (ys[b] - ys[a])) * (xs[b] - xs[a])) inside = !inside;
    }
    return inside;
  }

  // The ids a box or lasso selects: in a scatter plot the candidates inside
  // it, in a histogram the candidates of the bars plotly selected.
  function idsFromEvent(r, ev) {
    const ids = new Set();
    if (!ev) return ids;
    const i = eventPlot(r, ev);
    const g = S.geom[i];
    if (!g) return ids;
    const ax = axisIds(i % gridShape().cols);
    if (g.type === 'scatter') {
      if (ev.range) {
        const [x0, x1] = ev.range[ax.x].slice().sort((a, b) => a - b);
        const [y0, y1] = ev.range[ax.y].slice().sort((a, b) => a - b);
        for (let k = 0; k < g.idx.length; k++) {
          const x = g.x[k];
          const y = g.y[k];
          if (x >= x0 && x <= x1 && y >= y0 && y <= y1) ids.add(g.ids[k]);
        }
      } else {
        const xs = ev.lassoPoints[ax.x].map(Number);
        const ys = ev.lassoPoints[ax.y].map(Number);
        for (let k = 0; k < g.idx.length; k++) {
          if (insidePolygon(xs, ys, g.x[k], g.y[k])) ids.add(g.ids[k]);
        }
      }
      return ids;
    }
    const traces = S.traceIds[r] || [];
    for (const pt of ev.points || []) {
      const t = traces[pt.curveNumber];
      if (!t || t.plot !== i) continue;
      const nums = Array.isArray(pt.pointNumbers) ? pt.pointNumbers : [pt.pointNumber];
      for (const k of nums) {
        const id = t.ids[k];
        if (id !== undefined) ids.add(id);
      }
    }
    return ids;
  }

  // Plotly keeps the outline of every box or lasso drawn in a figure; only
  // the last one drawn is the active selection's, so the others go (the
  // top figures have no WebGL, so this redraws little).
  function clearOutlines(keepRow, keepAxes) {
    const { rows } = gridShape();
    for (let r = 0; r < rows; r++) {
      const top = figureOf(r);
      const list = (top && top.layout && top.layout.selections) || [];
      if (!list.length) continue;
      const keep = r === keepRow ? list.filter((s) => s && s.xref === keepAxes.x && s.yref === keepAxes.y) : [];
      if (keep.length === list.length) continue;
      rendering += 1;
      Plotly.relayout(top, { selections: keep }).finally(() => { rendering -= 1; });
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
      if (!p || rendering > 0) return;
      const sel = S.selections[S.active];
      if (!sel) return;
      sel.ids = idsFromEvent(p.r, p.ev);
      S.selRev += 1;
      S.previews += 1;
      const { rows } = gridShape();
      for (let k = 0; k < rows; k++) drawOverlay(k);
    });
  }

  function bindPlotEvents(gd, r) {
    gd.on('plotly_selecting', (ev) => {
      if (rendering > 0 || !ev || eventPlot(r, ev) < 0) return;
      previewBrush(r, ev);
    });
    gd.on('plotly_selected', (ev) => {
      // Without a box or lasso (a click) there is nothing to select.
      if (rendering > 0 || !ev || eventPlot(r, ev) < 0) return;
      preview = null;
      const t0 = performance.now();
      const i = eventPlot(r, ev);
      const ax = axisIds(i % gridShape().cols);
      timeBrush(t0, setActiveIds(idsFromEvent(r, ev)));
      clearOutlines(r, ax);
    });
    gd.on('plotly_deselect', () => {
      if (rendering > 0) return;
      preview = null;
      setActiveIds([]);
    });
    gd.on('plotly_relayout', (ev) => {
      // The box or lasso mode chosen in one row's mode bar holds for all rows.
      if (ev && (ev.dragmode === 'select' || ev.dragmode === 'lasso') && ev.dragmode !== S.dragmode) {
        S.dragmode = ev.dragmode;
        const { rows } = gridShape();
        for (let k = 0; k < rows; k++) {
          const top = figureOf(k);
          if (k !== r && top && top._fullLayout && top._fullLayout.dragmode !== S.dragmode) {
            Plotly.relayout(top, { dragmode: S.dragmode });
          }
        }
      }
      followRanges(r);
    });
    gd.on('plotly_afterplot', () => drawOverlay(r));
    gd.addEventListener('mousemove', (ev) => hover(r, ev));
    gd.addEventListener('mouseleave', () => { parts(r).tip.style.display = 'none'; });
  }

  // A hover label for the scatter plots, whose points are not in the top
  // figure: the nearest candidate within 8 px of the pointer.
  function hover(r, ev) {
    const p = parts(r);
    const fl = p.top._fullLayout;
    if (!fl || ev.buttons) { p.tip.style.display = 'none'; return; }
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
    if (!best) { p.tip.style.display = 'none'; return; }
    const s = S.candidates[best.g.idx[best.k]];
    const show = (axis) => fmt(value(s, axis.col));
    p.tip.textContent = 'id ' + s.id + '\n' + best.g.p.x + ' ' + show(best.g.xa) + '\n' + best.g.p.y + ' ' + show(best.g.ya);
    p.tip.style.left = (mx + 12) + 'px';
    p.tip.style.top = (my + 12) + 'px';
    p.tip.style.display = 'block';
  }

  // Where plot `i` and its axes are: its top figure and plotly's axis names.
  function plotAxes(i) {
    const { cols } = gridShape();
    const div = figureOf(Math.floor(i / cols));
    const ax = axisIds(i % cols);
    if (!div || !div._fullLayout) throw new Error('no plot ' + i);
    return { div, xa: div._fullLayout[ax.xKey], ya: div._fullLayout[ax.yKey] };
  }

  // ---- controls ----

  function options(select, cols, current) {
    select.innerHTML = '';
    for (const c of cols) {
      const o = document.createElement('option');
      o.value = c.name;
      o.textContent = c.name;
      if (c.name === current) o.selected = true;
      select.appendChild(o);
    }
  }

  function el(tag, attrs, children) {
    const e = document.createElement(tag);
    Object.assign(e, attrs || {});
    (children || []).forEach((c) => e.appendChild(typeof c === 'string' ? document.createTextNode(c) : c));
    return e;
  }

  function layoutChanged() {
    writeHash();
    renderControls();
    renderPlots();
  }

  function renderControls() {
    const box = $('plot-controls');
    box.innerHTML = '';
    const cols = plotColumns();
    S.layout.plots.forEach((p, i) => {
      const row = el('div', { className: 'plot-ctl' }, [el('b', {}, ['#' + (i + 1) + ' '])]);
      const xs = el('select', { title: 'x axis' });
      options(xs, cols, p.x);
      xs.onchange = () => { p.x = xs.value; layoutChanged(); };
      row.appendChild(xs);
      if (p.type === 'scatter') {
        const ys = el('select', { title: 'y axis' });
        options(ys, cols, p.y);
        ys.onchange = () => { p.y = ys.value; layoutChanged(); };
        row.appendChild(el('span', {}, [' vs ']));
        row.appendChild(ys);
        for (const k of ['flipX', 'flipY']) {
          const cb = el('input', { type: 'checkbox', checked: !!p[k], className: k });
          cb.onchange = () => { p[k] = cb.checked; layoutChanged(); };
          row.appendChild(el('label', {}, [cb, k === 'flipX' ? 'flip x' : 'flip y']));
        }
      } else {
        row.appendChild(el('span', {}, [' histogram']));
      }
      const rm = el('button', { type: 'button', textContent: 'remove' });
      rm.onclick = () => { S.layout.plots.splice(i, 1); layoutChanged(); };
      row.appendChild(rm);
      box.appendChild(row);
    });
    $('grid-cols').value = S.layout.cols;

    const list = $('selection-list');
    list.innerHTML = '';
    const inter = layerState().goldCount;
    S.selections.forEach((sel, j) => {
      const item = el('div', { className: 'sel-item' + (j === S.active ? ' active' : '') }, [
        el('span', { className: 'swatch' }),
        el('span', {}, [sel.name + ': ' + memberCount(sel)]),
      ]);
      item.firstChild.style.background = sel.color;
      item.onclick = () => { S.active = j; update(); };
      list.appendChild(item);
    });
    const active = S.selections[S.active];
    if (active && document.activeElement !== $('selection-name')) $('selection-name').value = active.name;
    const gold = el('div', { className: 'sel-item' }, [el('span', { className: 'swatch' }), el('span', {}, ['intersection: ' + inter])]);
    gold.firstChild.style.background = GOLD;
    list.appendChild(gold);

    const hist = $('history');
    hist.innerHTML = '';
    const entries = [{ label: 'all survivors' }].concat(S.steps);
    entries.forEach((st, k) => {
      const li = el('li', { className: k === S.pos ? 'current' : k > S.pos ? 'undone' : '' }, [st.label]);
      li.onclick = () => goTo(k);
      hist.appendChild(li);
    });
    $('undo').disabled = S.pos === 0;
    $('redo').disabled = S.pos >= S.steps.length;
  }

  function renderConstraintInputs() {
    const col = S.colByName.get($('constraint-column').value);
    const box = $('constraint-inputs');
    box.innerHTML = '';
    if (!col) return;
    if (col.textual) {
      const seen = [...new Set(S.candidates.map((s) => String(value(s, col))))].sort();
      for (const v of seen) {
        box.appendChild(el('label', {}, [el('input', { type: 'checkbox', value: v, checked: true }), v]));
      }
    } else {
      box.appendChild(el('input', { type: 'number', id: 'constraint-min', placeholder: 'min', step: 'any' }));
      box.appendChild(el('input', { type: 'number', id: 'constraint-max', placeholder: 'max', step: 'any' }));
    }
  }

  function applyConstraintForm() {
    const name = $('constraint-column').value;
    const col = S.colByName.get(name);
    if (!col) return;
    try {
      if (col.textual) {
        const values = [...$('constraint-inputs').querySelectorAll('input:checked')].map((i) => i.value);
        addConstraint(name, { values });
      } else {
        addConstraint(name, { min: $('constraint-min').value, max: $('constraint-max').value });
      }
      showError('');
    } catch (e) {
      showError(e.message);
    }
  }

  // ---- table and CSV ----

  function sortedCandidates() {
    const col = S.colByName.get(S.sort.col) || S.cols[0];
    const dir = S.sort.dir;
    return S.candidates.slice().sort((a, b) => {
      const va = value(a, col);
      const vb = value(b, col);
      if (va === null && vb === null) return a.id - b.id;
      if (va === null) return 1;
      if (vb === null) return -1;
      if (va < vb) return -dir;
      if (va > vb) return dir;
      return a.id - b.id;
    });
  }

  function fmt(v) {
    if (v === null) return '';
    if (typeof v === 'number') return Number.isInteger(v) ? String(v) : String(Number(v.toPrecision(6)));
    return String(v);
  }

  function renderTable() {
    const rows = sortedCandidates();
    const cols = S.cols;
    let html = '<thead><tr><th data-col="">sel</th>';
    for (const c of cols) {
      const cls = S.sort.col === c.name ? (S.sort.dir > 0 ? 'sorted-asc' : 'sorted-desc') : '';
      const unit = c.unit && c.unit !== '-' ? ' [' + c.unit + ']' : '';
      html += '<th class="' + cls + '" data-col="' + c.name + '">' + escapeHtml(c.name + unit) + '</th>';
    }
    html += '</tr></thead><tbody>';
    const gold = new Set(intersection().map((s) => s.id));
    for (const s of rows.slice(0, TABLE_ROWS)) {
      let marks = '';
      S.selections.forEach((sel) => {
        if (sel.ids.has(s.id)) marks += '<span class="swatch" style="background:' + sel.color + '"></span>';
      });
      if (gold.has(s.id)) marks += '<span class="swatch" style="background:' + GOLD + '"></span>';
      html += '<tr><td>' + marks + '</td>';
      for (const c of cols) html += '<td>' + escapeHtml(fmt(value(s, c))) + '</td>';
      html += '</tr>';
    }
    html += '</tbody>';
    $('table').innerHTML = html;
    $('table-note').textContent = rows.length > TABLE_ROWS
      ? 'showing ' + TABLE_ROWS + ' of ' + rows.length + ' (the CSV export holds all)'
      : rows.length + ' candidates';
  }

  function escapeHtml(s) {
    return s.replace(/[&<>"']/g, (ch) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[ch]));
  }

  function csvField(v) {
    if (v === null) return '';
    const s = String(v);
    return /[",\n\r]/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
  }

  // The current candidates in table order, every column at full precision,
  // in the same layout as the API's /api/survivors.csv.
  function csv() {
    const lines = [S.cols.map((c) => csvField(c.name)).join(',')];
    for (const s of sortedCandidates()) lines.push(S.cols.map((c) => csvField(value(s, c))).join(','));
    return lines.join('\n') + '\n';
  }

  function exportCsv() {
    const blob = new Blob([csv()], { type: 'text/csv' });
    const a = el('a', { href: URL.createObjectURL(blob), download: 'candidates.csv' });
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  }

  // ---- updates ----

  function renderCounts() {
    const sel = S.selections[S.active];
    $('counts').textContent = S.candidates.length + ' of ' + S.survivors.length + ' survivors are candidates'
      + (sel ? '; ' + sel.name + ': ' + memberCount(sel) : '');
  }

  // Brings the page up to date with the state. The plots come first: the
  // table waits two frames, until the highlights of a brush have been
  // painted, so that they are not held up by a thousand table rows.
  function update() {
    computeCandidates();
    renderCounts();
    renderControls();
    const drawn = renderPlots();
    scheduleTable();
    return drawn;
  }

  let tableTimer = null;

  function scheduleTable() {
    if (tableTimer !== null) return;
    tableTimer = requestAnimationFrame(() => requestAnimationFrame(() => setTimeout(() => {
      tableTimer = null;
      renderTable();
    }, 0)));
  }

  function setData(body) {
    const ok = Array.isArray(body.survivors);
    if (!ok) throw new Error('api/survivors: no survivors list');
    S.survivors = body.survivors;
    S.version = body.version;
    S.candRev += 1;
  }

  async function poll() {
    try {
      const meta = await getJson('api/meta');
      if (meta) {
        S.meta = meta;
        $('status').textContent = meta.status;
      }
      const body = await getJson('api/survivors?since=' + encodeURIComponent(S.version));
      S.polls += 1;
      if (body) {
        setData(body);
        await update();
      }
      showError('');
    } catch (e) {
      showError(e.message);
    }
    setTimeout(poll, pollMs);
  }

  async function start() {
    try {
      // Times in ms: when the script started after the page's navigation
      // began, and the steps after that.
      const t0 = performance.now();
      S.timings.start = t0;
      const meta = await getJson('api/meta');
      S.meta = meta;
      S.cols = columnsFrom(meta);
      S.colByName = new Map(S.cols.map((c) => [c.name, c]));
      $('run').textContent = meta.run;
      $('status').textContent = meta.status;
      setData(await getJson('api/survivors'));
      S.timings.fetch = performance.now() - t0;
      S.layout = layoutFromHash() || defaultLayout();
      writeHash();
      newSelection();
      options($('constraint-column'), plotColumns(), null);
      renderConstraintInputs();
      S.timings.beforeRender = performance.now() - t0;
      await update();
      S.timings.ready = performance.now() - t0;
      requestAnimationFrame(() => requestAnimationFrame(() => { S.timings.painted = performance.now() - t0; }));
      S.ready = true;
      setTimeout(poll, pollMs);
    } catch (e) {
      showError(e.message);
    }
  }

  function bindControls() {
    $('add-scatter').onclick = () => {
      const c = plotColumns();
      if (c.length) { S.layout.plots.push({ type: 'scatter', x: c[0].name, y: c[Math.min(1, c.length - 1)].name, flipX: false, flipY: false }); layoutChanged(); }
    };
    $('add-hist').onclick = () => {
      const c = plotColumns();
      if (c.length) { S.layout.plots.push({ type: 'hist', x: c[0].name }); layoutChanged(); }
    };
    $('grid-cols').onchange = () => {
      S.layout.cols = Math.min(6, Math.max(1, Math.round(Number($('grid-cols').value) || 2)));
      layoutChanged();
    };
    $('new-selection').onclick = () => newSelection();
    $('selection-name').onchange = () => {
      const sel = S.selections[S.active];
      const name = $('selection-name').value.trim();
      if (sel && name) { sel.name = name; update(); }
    };
    $('clear-selection').onclick = () => setActiveIds([]);
    $('delete-selection').onclick = () => {
      if (S.selections.length > 1) {
        S.selections.splice(S.active, 1);
        S.active = Math.max(0, S.active - 1);
        S.selRev += 1;
        update();
      } else setActiveIds([]);
    };
    $('narrow-selection').onclick = narrowToSelection;
    $('narrow-intersection').onclick = narrowToIntersection;
    $('undo').onclick = undo;
    $('redo').onclick = redo;
    $('constraint-column').onchange = renderConstraintInputs;
    $('constraint-apply').onclick = applyConstraintForm;
    $('export-csv').onclick = exportCsv;
    $('table').onclick = (ev) => {
      const th = ev.target.closest('th');
      if (!th || !th.dataset.col) return;
      if (S.sort.col === th.dataset.col) S.sort.dir = -S.sort.dir;
      else S.sort = { col: th.dataset.col, dir: 1 };
      renderTable();
    };
    window.addEventListener('hashchange', () => {
      const l = layoutFromHash();
      if (l && S.ready) { S.layout = l; renderControls(); renderPlots(); }
    });
  }

  window.seekerViewer = {
    get ready() { return S.ready; },
    get version() { return S.version; },
    get renders() { return S.renders; },
    get lastRenderMs() { return S.lastRenderMs; },
    // Brushes drawn so far, and the last one's times (performance.now()).
    get brushes() { return S.brushes; },
    get lastBrush() { return S.lastBrush && Object.assign({}, S.lastBrush); },
    get polls() { return S.polls; },
    get timings() { return Object.assign({}, S.timings); },
    // Figures built, and highlight redraws while a brush was dragged.
    get figures() { return S.figures; },
    get previews() { return S.previews; },
    get overlayMs() { return S.overlayMs; },
    plotDivs: () => [...$('plots').children].map((row) => row.children[2]),
    // Screen position of data on plot i's linear axes: screen_x = x0 + kx * x,
    // screen_y = y0 + ky * y.
    axisMap(i) {
      const { div, xa, ya } = plotAxes(i);
      const b = div.getBoundingClientRect();
      const x0 = b.left + xa._offset + xa.l2p(0);
      const y0 = b.top + ya._offset + ya.l2p(0);
      return [x0, b.left + xa._offset + xa.l2p(1) - x0, y0, b.top + ya._offset + ya.l2p(1) - y0];
    },
    axisRanges(i) {
      const { xa, ya } = plotAxes(i);
      return { x: xa.range.slice(), y: ya.range.slice() };
    },
    counts() {
      return {
        survivors: S.survivors.length,
        candidates: S.candidates.length,
        active: S.active,
        selections: S.selections.map((sel) => ({ name: sel.name, color: sel.color, count: memberCount(sel) })),
        intersection: layerState().goldCount,
        historyPos: S.pos,
        historyLength: S.steps.length,
      };
    },
    // How many points each layer draws in plot `i`: {base, gold, selections: [...]}.
    highlighted(i) {
      const g = S.geom[i];
      const out = { base: 0, gold: 0, selections: [] };
      if (!g) return out;
      const count = (flags) => {
        let n = 0;
        for (let k = 0; k < g.idx.length; k++) if (flags[g.idx[k]]) n += 1;
        return n;
      };
      const L = layerState();
      out.base = g.idx.length;
      out.selections = L.sel.map((l) => count(l.flags));
      out.gold = count(L.gold);
      return out;
    },
    candidateIds: () => S.candidates.map((s) => s.id),
    selectionIds: (j) => (S.selections[j] ? members(S.selections[j]).map((s) => s.id) : []),
    layout: () => JSON.parse(JSON.stringify(S.layout)),
    setLayout(l) {
      const v = validLayout(l);
      if (!v) throw new Error('not a layout');
      S.layout = v;
      layoutChanged();
    },
    newSelection,
    setActive(j) { S.active = j; update(); },
    selectIds: setActiveIds,
    narrowToSelection,
    narrowToIntersection,
    undo,
    redo,
    goTo,
    addConstraint,
    csv,
    sortBy(col, dir) { S.sort = { col, dir: dir < 0 ? -1 : 1 }; renderTable(); },
  };

  bindControls();
  start();
})();
