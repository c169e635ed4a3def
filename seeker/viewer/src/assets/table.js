// The candidates' table (sorted by a column, the first rows of it) and their
// CSV, on the page and as a download; drawing it also redraws the inspector,
// the preferred designs and the parallel coordinates, which follow the same
// changes and, like it, come after the plots.

import { S, GOLD, value } from './state.js';
import { $, fmt, escapeHtml } from './dom.js';
import { intersection, memberSets } from './selections.js';
import { markInspectedRow, renderInspector, renderPreferred, selectionColumns, download } from './inspector.js';
import { renderParcoords } from './parcoords.js';

const TABLE_ROWS = 1000;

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

export function renderTable() {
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
  const held = memberSets();
  for (const s of rows.slice(0, TABLE_ROWS)) {
    let marks = '';
    S.selections.forEach((sel, j) => {
      if (held[j].has(s.id)) marks += '<span class="swatch" style="background:' + sel.color + '"></span>';
    });
    if (gold.has(s.id)) marks += '<span class="swatch" style="background:' + GOLD + '"></span>';
    html += '<tr data-id="' + s.id + '"><td>' + marks + '</td>';
    for (const c of cols) html += '<td>' + escapeHtml(fmt(value(s, c))) + '</td>';
    html += '</tr>';
  }
  html += '</tbody>';
  $('table').innerHTML = html;
  $('table-note').textContent = rows.length > TABLE_ROWS
    ? 'showing ' + TABLE_ROWS + ' of ' + rows.length + ' (the CSV export holds all)'
    : rows.length + ' candidates';
  markInspectedRow();
  renderInspector();
  renderPreferred();
  renderParcoords();
}

function csvField(v) {
  if (v === null) return '';
  const s = String(v);
  return /[",\n\r]/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
}

// The current candidates in table order, every column at full precision,
// in the same layout as the API's /api/survivors.csv, followed by one
// column per selection (`in NAME`, 1 or 0) that says which hold each row.
export function csv() {
  const marks = selectionColumns();
  const lines = [S.cols.map((c) => csvField(c.name)).concat(marks.header).join(',')];
  for (const s of sortedCandidates()) lines.push(S.cols.map((c) => csvField(value(s, c))).concat(marks.fields(s)).join(','));
  return lines.join('\n') + '\n';
}

export function exportCsv() {
  if (S.candidates.length === 0) {
    $('table-note').textContent = 'nothing exported: no candidate is left; undo a narrowing step or clear a constraint';
    return false;
  }
  download(csv(), 'candidates.csv');
  return true;
}

let tableTimer = null;

export function scheduleTable() {
  if (tableTimer !== null) return;
  tableTimer = requestAnimationFrame(() => requestAnimationFrame(() => setTimeout(() => {
    tableTimer = null;
    renderTable();
  }, 0)));
}
