// The candidate inspector: every design variable and metric of a candidate
// with its label and unit, for the one last clicked (a point in a scatter
// plot or a row of the table) and for every pinned one, side by side; and
// the "preferred designs" table with the columns the user chooses (design
// variables first, like the paper's Table 3) of the active selection (which
// it follows), a named one, the gold intersection or the current
// candidates, exported as CSV with a column saying which selections hold
// each row; an export of nothing says so instead of saving a bare header.

import { S, value, columnGroups } from './state.js';
import { $, el, fmt, escapeHtml } from './dom.js';
import { members, intersection } from './selections.js';

// The rows the inspector shows: the design variables, the criteria, the
// other metrics.
function inspectorGroups() {
  const g = columnGroups();
  const order = ['Design variables', 'Criteria', 'Other metrics'];
  return order.map((t) => g.find(([title]) => title === t)).filter(Boolean);
}

function byId(id) {
  return S.survivors.find((s) => s.id === id) || null;
}

export function inspect(id) {
  S.inspected = id;
  renderInspector();
  markInspectedRow();
}

export function pin(id) {
  if (!S.pinned.includes(id)) S.pinned.push(id);
  renderInspector();
}

export function unpin(id) {
  S.pinned = S.pinned.filter((p) => p !== id);
  renderInspector();
}

// The candidates shown: the pinned ones, then the inspected one if it is not
// pinned.
export function shownIds() {
  const ids = S.pinned.slice();
  if (S.inspected !== null && !ids.includes(S.inspected)) ids.push(S.inspected);
  return ids;
}

export function renderInspector() {
  const ids = shownIds();
  const table = $('inspector');
  if (!ids.length) { table.innerHTML = ''; return; }
  const cands = ids.map(byId);
  let html = '<thead><tr><th></th>';
  ids.forEach((id, k) => {
    const pinned = S.pinned.includes(id);
    const gone = cands[k] ? '' : ' (no longer a survivor)';
    html += '<th data-id="' + id + '">id ' + id + gone + ' <button type="button" class="' + (pinned ? 'unpin' : 'pin')
      + '" data-id="' + id + '">' + (pinned ? 'Unpin' : 'Pin') + '</button></th>';
  });
  html += '</tr></thead><tbody>';
  for (const [title, cols] of inspectorGroups()) {
    html += '<tr class="group"><th colspan="' + (ids.length + 1) + '">' + escapeHtml(title) + '</th></tr>';
    for (const c of cols) {
      html += '<tr data-col="' + escapeHtml(c.name) + '"><th class="row-label" title="' + escapeHtml(c.name) + '">' + escapeHtml(c.label) + '</th>';
      for (const s of cands) html += '<td>' + (s ? escapeHtml(fmt(value(s, c))) : '') + '</td>';
      html += '</tr>';
    }
  }
  table.innerHTML = html + '</tbody>';
}

export function markInspectedRow() {
  for (const tr of $('table').querySelectorAll('tbody tr')) {
    tr.classList.toggle('inspected', Number(tr.dataset.id) === S.inspected);
  }
}

// ---- preferred designs ----

// Rows the preferred table shows at most; its CSV holds every member.
const PREFERRED_ROWS = 1000;

// The columns the table starts with: the design variables, then the
// criteria.
function defaultPreferredColumns() {
  return S.cols.filter((c) => c.kind === 'variable' || (c.kind === 'metric' && c.sense)).map((c) => c.name);
}

export function preferredColumns() {
  if (!S.preferredCols) S.preferredCols = defaultPreferredColumns();
  return S.preferredCols.filter((n) => S.colByName.has(n));
}

// The chosen columns, always in the inspector's order (design variables
// first), whatever order they were chosen in.
export function setPreferredColumns(names) {
  const want = new Set(names);
  S.preferredCols = inspectorGroups().flatMap(([, cols]) => cols).map((c) => c.name).filter((n) => want.has(n));
  renderPreferred();
}

// What the table shows: `active` follows the active selection, a number
// is that selection, `intersection` the candidates in every non-empty
// selection (gold), `candidates` every current candidate.
function preferredSource() {
  const v = $('preferred-selection').value || 'active';
  if (v === 'candidates') return { name: 'the current candidates', rows: S.candidates };
  if (v === 'intersection') return { name: 'the intersection of the selections', rows: intersection() };
  const j = v === 'active' ? S.active : Number(v);
  const sel = Number.isInteger(j) ? S.selections[j] : null;
  if (!sel) return { name: 'no selection', rows: [] };
  return { name: sel.name + (v === 'active' ? ' (the active selection)' : ''), rows: members(sel) };
}

function preferredRows() {
  return preferredSource().rows;
}

export function renderPreferred() {
  const picker = $('preferred-selection');
  const was = picker.value || 'active';
  picker.innerHTML = '';
  const active = S.selections[S.active];
  picker.appendChild(el('option', { value: 'active', textContent: 'the active selection' + (active ? ' (' + active.name + ')' : '') }));
  S.selections.forEach((sel, j) => picker.appendChild(el('option', { value: String(j), textContent: sel.name })));
  picker.appendChild(el('option', { value: 'intersection', textContent: 'the intersection (gold)' }));
  picker.appendChild(el('option', { value: 'candidates', textContent: 'the current candidates' }));
  picker.value = [...picker.options].some((o) => o.value === was) ? was : 'active';

  const chooser = $('preferred-columns');
  const chosen = new Set(preferredColumns());
  if (!chooser.dataset.built || chooser.dataset.built !== String(S.cols.length)) {
    chooser.innerHTML = '';
    for (const [title, cols] of inspectorGroups()) {
      chooser.appendChild(el('b', {}, [title]));
      for (const c of cols) {
        const cb = el('input', { type: 'checkbox', value: c.name });
        cb.onchange = () => setPreferredColumns([...chooser.querySelectorAll('input:checked')].map((i) => i.value));
        chooser.appendChild(el('label', {}, [cb, c.label]));
      }
    }
    chooser.dataset.built = String(S.cols.length);
  }
  for (const cb of chooser.querySelectorAll('input')) cb.checked = chosen.has(cb.value);

  const cols = preferredColumns().map((n) => S.colByName.get(n));
  const source = preferredSource();
  const rows = source.rows;
  const shown = rows.slice(0, PREFERRED_ROWS);
  let html = '<thead><tr><th>id</th>';
  for (const c of cols) html += '<th data-col="' + escapeHtml(c.name) + '">' + escapeHtml(c.label) + '</th>';
  html += '</tr></thead><tbody>';
  for (const s of shown) {
    html += '<tr data-id="' + s.id + '"><td>' + s.id + '</td>';
    for (const c of cols) html += '<td>' + escapeHtml(fmt(value(s, c))) + '</td>';
    html += '</tr>';
  }
  $('preferred').innerHTML = html + '</tbody>';
  $('preferred-note').textContent = rows.length + ' designs in ' + source.name
    + (rows.length > shown.length ? ', showing ' + shown.length + ' (the CSV holds all)' : '');
}

// Saves the preferred designs' CSV, or says why there is nothing to save.
export function exportPreferred() {
  const source = preferredSource();
  if (source.rows.length === 0) {
    $('preferred-note').textContent = 'nothing exported: ' + source.name
      + ' holds no designs; choose another in "of", or widen the selection';
    return false;
  }
  download(preferredCsv(), 'preferred-designs.csv');
  return true;
}

function csvField(v) {
  if (v === null || v === undefined) return '';
  const s = String(v);
  return /[",\n\r]/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
}

// The header and fields that say which selections hold a candidate: one
// column per selection, `in NAME`, 1 or 0.
export function selectionColumns() {
  const held = S.selections.map((sel) => new Set(members(sel).map((s) => s.id)));
  return {
    header: S.selections.map((sel) => csvField('in ' + sel.name)),
    fields: (s) => held.map((h) => (h.has(s.id) ? '1' : '0')),
  };
}

export function preferredCsv() {
  const cols = preferredColumns().map((n) => S.colByName.get(n));
  const marks = selectionColumns();
  const lines = [['id'].concat(cols.map((c) => csvField(c.name)), marks.header).join(',')];
  for (const s of preferredRows()) {
    lines.push([String(s.id)].concat(cols.map((c) => csvField(value(s, c))), marks.fields(s)).join(','));
  }
  return lines.join('\n') + '\n';
}

export function download(text, name) {
  const blob = new Blob([text], { type: 'text/csv' });
  const a = el('a', { href: URL.createObjectURL(blob), download: name });
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}

export function bindInspector() {
  $('inspector').onclick = (ev) => {
    const b = ev.target.closest('button');
    if (!b) return;
    const id = Number(b.dataset.id);
    if (b.classList.contains('pin')) pin(id);
    else unpin(id);
  };
  $('clear-pins').onclick = () => { S.pinned = []; renderInspector(); };
  $('preferred-selection').onchange = () => renderPreferred();
  $('export-preferred').onclick = () => exportPreferred();
}
