// The narrowing history: the steps (to a selection's predicate, to the
// intersection of the selections, or a constraint on a column) that make
// the survivors into the candidates, with undo, redo and going back to any
// step. Every step is a predicate applied again to the survivors as they
// change, so the history's counts follow arrivals and evictions.

import { S, value, update } from './state.js';
import { showError } from './dom.js';
import { members, intersection } from './selections.js';
import { compile } from './predicates.js';

function stepTest(step) {
  if (step.kind === 'pred') return compile(step.pred);
  const col = S.colByName.get(step.col);
  if (!col) return () => true;
  if (step.kind === 'values') return (s) => step.values.includes(String(value(s, col)));
  return (s) => {
    const v = value(s, col);
    return typeof v === 'number' && v >= step.min && v <= step.max;
  };
}

export function computeCandidates() {
  if (S.candFor === S.candRev) return;
  const tests = S.steps.slice(0, S.pos).map(stepTest);
  S.candidates = S.survivors.filter((s) => tests.every((t) => t(s)));
  S.candFor = S.candRev;
}

// How many survivors are left after each step of the history: entry k is
// the count after the first k steps, as the survivors are now.
export function stepCounts() {
  const out = [S.survivors.length];
  let left = S.survivors;
  for (const step of S.steps) {
    const t = stepTest(step);
    left = left.filter(t);
    out.push(left.length);
  }
  return out;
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

// Narrows to the candidates `pred` holds. The selections it came from are
// emptied: kept, each would now hold every candidate, and the intersection
// of several all of them. The other selections stay, limited to what is
// left.
function narrowTo(pred, count, label, used) {
  if (!pred || count === 0) {
    showError('nothing to narrow to: the selection holds no current candidate');
    return;
  }
  showError('');
  for (const sel of used) sel.pred = null;
  S.selRev += 1;
  pushStep({ kind: 'pred', pred: JSON.parse(JSON.stringify(pred)), label });
}

export function narrowToSelection() {
  const sel = S.selections[S.active];
  if (sel) narrowTo(sel.pred, members(sel).length, sel.name, [sel]);
}

export function narrowToIntersection() {
  const used = S.selections.filter((sel) => sel.pred && members(sel).length > 0);
  const n = intersection().length;
  narrowTo(used.length >= 2 ? { kind: 'all', preds: used.map((sel) => sel.pred) } : null, n, 'intersection', used);
}

// A structural constraint: {values: [...]} for a textual variable, or
// {min, max} (either may be absent) for a number. One that would leave no
// candidate is refused, saying so, rather than applied.
export function addConstraint(colName, spec) {
  const col = S.colByName.get(colName);
  if (!col) throw new Error('no such column: ' + colName);
  let step;
  if (col.textual) {
    const values = (spec.values || []).map(String);
    step = { kind: 'values', col: colName, values, label: colName + ' in {' + values.join(', ') + '}' };
  } else {
    const min = spec.min === undefined || spec.min === null || spec.min === '' ? -Infinity : Number(spec.min);
    const max = spec.max === undefined || spec.max === null || spec.max === '' ? Infinity : Number(spec.max);
    if (Number.isNaN(min) || Number.isNaN(max)) throw new Error('the bounds must be numbers');
    step = { kind: 'range', col: colName, min, max, label: colName + ' in [' + min + ', ' + max + ']' };
  }
  if (!S.candidates.some(stepTest(step))) {
    throw new Error('no candidate has ' + step.label + ': the constraint is not applied');
  }
  pushStep(step);
}
