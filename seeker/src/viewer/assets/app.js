// The Viewer page's logic: loads the run and its survivors from the JSON API,
// keeps the exploration state (plot layout, named selections, narrowing
// history, table sort), draws the plot grid with plotly.js and polls for new
// and evicted survivors. `window.seekerViewer` exposes the state so that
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
    rowInfo: [],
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
    const active = S.steps.slice(0, S.pos);
    S.candidates = S.survivors.filter((s) => active.every((st) => stepKeeps(st, s)));
  }

  function pushStep(step) {
    S.steps = S.steps.slice(0, S.pos);
    S.steps.push(step);
    S.pos = S.steps.length;
    update();
  }

  function undo() {
    if (S.pos > 0) { S.pos -= 1; update(); }
  }

  function redo() {
    if (S.pos < S.steps.length) { S.pos += 1; update(); }
  }

  function goTo(pos) {
    S.pos = Math.max(0, Math.min(S.steps.length, pos));
    update();
  }

  // ---- selections ----

  function newSelection(name) {
    const n = S.selections.length;
    S.selections.push({ name: name || 'Selection ' + (n + 1), color: PALETTE[n % PALETTE.length], ids: new Set() });
    S.active = S.selections.length - 1;
    update();
  }

  function members(sel) {
    return S.candidates.filter((s) => sel.ids.has(s.id));
  }

  function intersection() {
    const nonEmpty = S.selections.filter((sel) => members(sel).length > 0);
    if (nonEmpty.length < 2) return [];
    return S.candidates.filter((s) => nonEmpty.every((sel) => sel.ids.has(s.id)));
  }

  function setActiveIds(ids) {
    const sel = S.selections[S.active];
    if (!sel) return Promise.resolve();
    sel.ids = new Set(ids);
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

  function axisIds(i) {
    const n = i === 0 ? '' : String(i + 1);
    return { x: 'x' + n, y: 'y' + n, xKey: 'xaxis' + n, yKey: 'yaxis' + n };
  }

  function pointsOf(list, xc, yc) {
    const x = [];
    const y = [];
    const ids = [];
    for (const s of list) {
      const vx = value(s, xc);
      const vy = value(s, yc);
      if (vx === null || vy === null) continue;
      x.push(vx);
      y.push(vy);
      ids.push(s.id);
    }
    return { x, y, ids };
  }

  function layers() {
    const out = [{ role: 'base', sel: -1, name: 'candidates', color: BASE, list: S.candidates }];
    S.selections.forEach((sel, j) => out.push({ role: 'sel', sel: j, name: sel.name, color: sel.color, list: members(sel) }));
    out.push({ role: 'gold', sel: -1, name: 'intersection', color: GOLD, list: intersection() });
    return out;
  }

  function histBins(list, col) {
    if (col.textual) return null;
    let min = Infinity;
    let max = -Infinity;
    for (const s of list) {
      const v = value(s, col);
      if (typeof v === 'number') { min = Math.min(min, v); max = Math.max(max, v); }
    }
    if (!Number.isFinite(min)) return null;
    const size = max > min ? (max - min) / HIST_BINS : 1;
    return { start: min - size / 2, end: max + size / 2, size };
  }

  // One plotly figure per row of the grid: a brush redraws only its own
  // figure's WebGL canvas, not every plot on the page, and the few figures
  // stay far below the browser's limit on WebGL contexts.
  function rowFigure(r, cols) {
    const l = S.layout;
    const traces = [];
    const info = [];
    const top = r === 0 ? 40 : 10;
    const layout = {
      dragmode: S.dragmode,
      hovermode: 'closest',
      barmode: 'overlay',
      showlegend: r === 0,
      legend: { orientation: 'h', y: 1.0, yanchor: 'bottom' },
      height: 330 + top,
      margin: { l: 60, r: 20, t: top, b: 50 },
      uirevision: 'viewer',
      // A new revision on every render drops plotly's own selected points:
      // its indices would point into the previous traces, and its
      // "selected" batch would be drawn over the selection colors.
      selectionrevision: S.renders + 1,
    };
    const lay = layers();
    for (let c = 0; c < cols; c++) {
      const i = r * cols + c;
      const p = l.plots[i];
      if (!p) break;
      const ax = axisIds(c);
      // Room on the left of every plot but the first (which has the
      // figure's margin) for its y axis' ticks and title.
      const left = c === 0 ? 0 : 0.16 / cols;
      const xc = S.colByName.get(p.x);
      layout[ax.xKey] = {
        domain: [c / cols + left, (c + 1) / cols - 0.02 / cols],
        anchor: ax.y,
        title: { text: p.x },
        autorange: p.type === 'scatter' && p.flipX ? 'reversed' : true,
        uirevision: p.x + (p.flipX ? '-r' : ''),
      };
      layout[ax.yKey] = {
        domain: [0, 1],
        anchor: ax.x,
        title: { text: p.type === 'scatter' ? p.y : 'count' },
        autorange: p.type === 'scatter' && p.flipY ? 'reversed' : true,
        uirevision: (p.type === 'scatter' ? p.y : 'count') + (p.flipY ? '-r' : ''),
      };
      if (p.type === 'scatter') {
        const yc = S.colByName.get(p.y);
        lay.forEach((ly) => {
          const pts = pointsOf(ly.list, xc, yc);
          traces.push({
            type: 'scattergl', mode: 'markers', x: pts.x, y: pts.y, customdata: pts.ids,
            xaxis: ax.x, yaxis: ax.y, name: ly.name, legendgroup: ly.name, showlegend: i === 0,
            marker: { symbol: 'x', size: ly.role === 'base' ? 5 : 6, color: ly.color },
            unselected: { marker: { opacity: 1 } },
            hovertemplate: 'id %{customdata}<br>' + p.x + ' %{x}<br>' + p.y + ' %{y}<extra>' + ly.name + '</extra>',
          });
          info.push({ plot: i, role: ly.role, sel: ly.sel, ids: pts.ids });
        });
      } else {
        const bins = histBins(S.candidates, xc);
        lay.forEach((ly) => {
          const x = [];
          const ids = [];
          for (const s of ly.list) {
            const v = value(s, xc);
            if (v === null) continue;
            x.push(v);
            ids.push(s.id);
          }
          const t = {
            type: 'histogram', x, xaxis: ax.x, yaxis: ax.y, name: ly.name, legendgroup: ly.name,
            showlegend: i === 0,
            marker: { color: ly.color },
            // Overlaid bars of several selections blend rather than hide
            // each other.
            opacity: ly.role === 'sel' ? 0.55 : ly.role === 'base' ? 0.5 : 0.9,
            unselected: { marker: { opacity: 0.6 } },
          };
          if (bins) { t.xbins = bins; t.autobinx = false; }
          traces.push(t);
          info.push({ plot: i, role: ly.role, sel: ly.sel, ids });
        });
      }
    }
    return { traces, layout, info };
  }

  function gridShape() {
    const n = S.layout.plots.length;
    const cols = Math.max(1, Math.min(S.layout.cols, n || 1));
    return { cols, rows: Math.ceil(n / cols) };
  }

  let rendering = 0;

  function rowDiv(r) {
    const box = $('plots');
    while (box.children.length <= r) box.appendChild(el('div', { className: 'plot-row' }));
    return box.children[r];
  }

  function renderPlots() {
    const t0 = performance.now();
    const { cols, rows } = gridShape();
    const box = $('plots');
    while (box.children.length > rows) {
      const last = box.lastChild;
      Plotly.purge(last);
      last.remove();
      S.rowInfo.length = Math.min(S.rowInfo.length, box.children.length);
    }
    // WebGL drawn at the screen's own pixel ratio, not plotly's default of
    // 2: on an ordinary screen that is a quarter of the pixels to draw on
    // every brush move.
    const config = {
      responsive: true,
      displaylogo: false,
      modeBarButtonsToAdd: ['select2d', 'lasso2d'],
      plotGlPixelRatio: Math.min(4, Math.max(1, window.devicePixelRatio || 1)),
    };
    const done = [];
    rendering += 1;
    for (let r = 0; r < rows; r++) {
      const f = rowFigure(r, cols);
      S.rowInfo[r] = f.info;
      const div = rowDiv(r);
      done.push(Plotly.react(div, f.traces, f.layout, config));
      // plotly makes the div an event emitter in its first react.
      if (!div.dataset.bound) {
        bindPlotEvents(div, r);
        div.dataset.bound = 'yes';
      }
    }
    return Promise.all(done).then(() => {
      rendering -= 1;
      S.renders += 1;
      S.lastRenderMs = performance.now() - t0;
    });
  }

  function idsFromEvent(ev, info) {
    const ids = new Set();
    if (!ev || !Array.isArray(ev.points)) return ids;
    for (const pt of ev.points) {
      const inf = info[pt.curveNumber];
      if (!inf) continue;
      const nums = Array.isArray(pt.pointNumbers) ? pt.pointNumbers : [pt.pointNumber];
      for (const k of nums) {
        const id = inf.ids[k];
        if (id !== undefined) ids.add(id);
      }
    }
    return ids;
  }

  function bindPlotEvents(div, r) {
    div.on('plotly_selected', (ev) => {
      if (rendering > 0 || !ev) return;
      const t0 = performance.now();
      timeBrush(t0, setActiveIds(idsFromEvent(ev, S.rowInfo[r] || [])));
    });
    div.on('plotly_deselect', () => {
      if (rendering > 0) return;
      setActiveIds([]);
    });
    // The box or lasso mode chosen in one row's mode bar holds for all rows.
    div.on('plotly_relayout', (ev) => {
      if (ev && (ev.dragmode === 'select' || ev.dragmode === 'lasso') && ev.dragmode !== S.dragmode) {
        S.dragmode = ev.dragmode;
        renderPlots();
      }
    });
  }

  // Where plot `i` and its axes are: its figure and plotly's axis names.
  function plotAxes(i) {
    const { cols } = gridShape();
    const div = $('plots').children[Math.floor(i / cols)];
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
    const inter = intersection().length;
    S.selections.forEach((sel, j) => {
      const item = el('div', { className: 'sel-item' + (j === S.active ? ' active' : '') }, [
        el('span', { className: 'swatch' }),
        el('span', {}, [sel.name + ': ' + members(sel).length]),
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
      + (sel ? '; ' + sel.name + ': ' + members(sel).length : '');
  }

  function update() {
    computeCandidates();
    renderCounts();
    renderControls();
    renderTable();
    return renderPlots();
  }

  function setData(body) {
    const ok = Array.isArray(body.survivors);
    if (!ok) throw new Error('api/survivors: no survivors list');
    S.survivors = body.survivors;
    S.version = body.version;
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
      const t0 = performance.now();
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
    plotDivs: () => [...$('plots').children],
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
        selections: S.selections.map((sel) => ({ name: sel.name, color: sel.color, count: members(sel).length })),
        intersection: intersection().length,
        historyPos: S.pos,
        historyLength: S.steps.length,
      };
    },
    // How many points each layer draws in plot `i`: {base, gold, selections: [...]}.
    highlighted(i) {
      const out = { base: 0, gold: 0, selections: [] };
      S.rowInfo.flat().forEach((inf) => {
        if (inf.plot !== i) return;
        if (inf.role === 'base') out.base = inf.ids.length;
        else if (inf.role === 'gold') out.gold = inf.ids.length;
        else out.selections[inf.sel] = inf.ids.length;
      });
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
