// The controls column and the header's counts: the plot list, the
// selections, the narrowing history and the constraint form, and what each
// button and field does.

import { S, GOLD, columnGroups, plotColumns, naturalFlip, value, update } from './state.js';
import { $, el, options, showError } from './dom.js';
import { writeHash, layoutFromHash } from './layout.js';
import { renderPlots } from './plots.js';
import { newSelection, layerState, memberCount, setActiveIds } from './selections.js';
import { goTo, undo, redo, narrowToSelection, narrowToIntersection, addConstraint, stepCounts } from './narrowing.js';
import { renderTable, exportCsv } from './table.js';
import { inspect } from './inspector.js';
import { clearOutlines } from './brush.js';

export function layoutChanged() {
  writeHash();
  renderControls();
  renderPlots();
}

export function renderControls() {
  const box = $('plot-controls');
  box.innerHTML = '';
  const groups = columnGroups();
  // A column picked for an axis is drawn with a criterion's better end
  // first (left, or down), whichever column it is.
  const natural = (name) => naturalFlip(S.colByName.get(name));
  S.layout.plots.forEach((p, i) => {
    const row = el('div', { className: 'plot-ctl' }, [el('b', {}, ['#' + (i + 1) + ' '])]);
    const xs = el('select', { title: 'x axis', className: 'axis-x' });
    options(xs, groups, p.x);
    xs.onchange = () => { p.x = xs.value; p.flipX = natural(p.x); layoutChanged(); };
    row.appendChild(xs);
    if (p.type === 'scatter') {
      const ys = el('select', { title: 'y axis', className: 'axis-y' });
      options(ys, groups, p.y);
      ys.onchange = () => { p.y = ys.value; p.flipY = natural(p.y); layoutChanged(); };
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
  // Each step with the survivors it leaves now, which follow arrivals and
  // evictions.
  const entries = [{ label: 'all survivors' }].concat(S.steps);
  const left = stepCounts();
  entries.forEach((st, k) => {
    const li = el('li', { className: k === S.pos ? 'current' : k > S.pos ? 'undone' : '' }, [st.label + ' (' + left[k] + ')']);
    li.onclick = () => goTo(k);
    hist.appendChild(li);
  });
  $('undo').disabled = S.pos === 0;
  $('redo').disabled = S.pos >= S.steps.length;
}

export function renderConstraintInputs() {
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

export function renderCounts() {
  const sel = S.selections[S.active];
  $('counts').textContent = S.candidates.length + ' of ' + S.survivors.length + ' survivors are candidates'
    + (sel ? '; ' + sel.name + ': ' + memberCount(sel) : '');
}

export function bindControls() {
  $('add-scatter').onclick = () => {
    const c = plotColumns();
    if (!c.length) return;
    const x = c[0];
    const y = c[Math.min(1, c.length - 1)];
    S.layout.plots.push({ type: 'scatter', x: x.name, y: y.name, flipX: naturalFlip(x), flipY: naturalFlip(y) });
    layoutChanged();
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
  $('clear-selection').onclick = () => { clearOutlines(); setActiveIds([]); };
  // The outline plotly keeps of the last box or lasso goes with the
  // selection it drew.
  $('delete-selection').onclick = () => {
    clearOutlines();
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
  // Ctrl+Z and Ctrl+Y (or Ctrl+Shift+Z; Cmd on a Mac) step the narrowing
  // history, as the buttons do, except in a text field, whose own undo
  // they are there.
  document.addEventListener('keydown', (ev) => {
    if (!(ev.ctrlKey || ev.metaKey) || ev.altKey) return;
    const t = ev.target;
    if (t && (t.isContentEditable || ['INPUT', 'TEXTAREA', 'SELECT'].includes(t.tagName))) return;
    const key = ev.key.toLowerCase();
    if (key === 'z' && !ev.shiftKey) { ev.preventDefault(); undo(); }
    else if (key === 'y' || (key === 'z' && ev.shiftKey)) { ev.preventDefault(); redo(); }
  });
  $('constraint-column').onchange = renderConstraintInputs;
  $('constraint-apply').onclick = applyConstraintForm;
  $('export-csv').onclick = exportCsv;
  $('table').onclick = (ev) => {
    const th = ev.target.closest('th');
    const tr = ev.target.closest('tbody tr');
    if (!th && tr && tr.dataset.id) { inspect(Number(tr.dataset.id)); return; }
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
