// The narrowing history: the steps (to a selection's ids, or a constraint on
// a column) that make the survivors into the candidates, with undo, redo and
// going back to any step.

import { S, value, update } from './state.js';
import { showError } from './dom.js';
import { members, intersection } from './selections.js';

function stepKeeps(step, s) {
  if (step.kind === 'ids') return step.ids.has(s.id);
  const col = S.colByName.get(step.col);
  if (!col) return true;
  const v = value(s, col);
  if (step.kind === 'values') return step.values.includes(String(v));
  if (v === null || typeof v !== 'number') return false;
  return v >= step.min && v <= step.max;
}

export function computeCandidates() {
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

export function undo() {
  if (S.pos > 0) { S.pos -= 1; S.candRev += 1; update(); }
}

export function redo() {
  if (S.pos < S.steps.length) { S.pos += 1; S.candRev += 1; update(); }
}

export function goTo(pos) {
  S.pos = Math.max(0, Math.min(S.steps.length, pos));
  S.candRev += 1;
  update();
}

function narrowTo(ids, label) {
  if (ids.length === 0) {
    showError('nothing to narrow to: the selection holds no current candidate');
    return;
  }
  showError('');
  pushStep({ kind: 'ids', ids: new Set(ids), label: label + ' (' + ids.length + ')' });
}

export function narrowToSelection() {
  const sel = S.selections[S.active];
  if (sel) narrowTo(members(sel).map((s) => s.id), sel.name);
}

export function narrowToIntersection() {
  narrowTo(intersection().map((s) => s.id), 'intersection');
}

// A structural constraint: {values: [...]} for a textual variable, or
// {min, max} (either may be absent) for a number.
export function addConstraint(colName, spec) {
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
