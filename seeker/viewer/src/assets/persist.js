// Keeps the page's exploration in the browser's local storage, per run and
// page address, so that a reload restores it: the selections (names,
// colours, predicates), the active one, the narrowing history and its
// position, the pinned candidates and the preferred table's columns. The
// plot layout lives in the URL's hash (layout.js), so that it can be shared.
// Everything is predicates and names, never frozen lists of survivors, so a
// restored page applies it to the survivors as they are now.

import { S } from './state.js';
import { validPredicate } from './predicates.js';

const VERSION = 1;

function key() {
  return 'seeker-viewer:' + (S.meta ? S.meta.run : '') + ':' + location.pathname;
}

// JSON has no infinities: an open end of a range is stored as null.
function finiteOr(v, inf) {
  return v === null || v === undefined ? inf : Number(v);
}

export function saveState() {
  if (!S.ready) return;
  const state = {
    v: VERSION,
    selections: S.selections.map((s) => ({ name: s.name, color: s.color, pred: s.pred })),
    active: S.active,
    steps: S.steps,
    pos: S.pos,
    pinned: S.pinned,
    preferredCols: S.preferredCols,
  };
  try {
    localStorage.setItem(key(), JSON.stringify(state));
  } catch (e) {
    // A full or disabled storage only loses the restoring on reload.
  }
}

function validStep(st) {
  if (!st || typeof st.label !== 'string') return null;
  if (st.kind === 'pred') return validPredicate(st.pred) ? st : null;
  if (st.kind === 'values' && Array.isArray(st.values) && typeof st.col === 'string') return st;
  if (st.kind === 'range' && typeof st.col === 'string') {
    return Object.assign({}, st, { min: finiteOr(st.min, -Infinity), max: finiteOr(st.max, Infinity) });
  }
  return null;
}

// Restores what saveState kept for this run; false when nothing usable is
// kept.
export function restoreState() {
  let state;
  try {
    state = JSON.parse(localStorage.getItem(key()) || 'null');
  } catch (e) {
    return false;
  }
  if (!state || state.v !== VERSION || !Array.isArray(state.selections) || !state.selections.length) return false;
  S.selections = state.selections
    .filter((s) => s && typeof s.name === 'string')
    .map((s) => ({ name: s.name, color: String(s.color || '#d62728'), pred: validPredicate(s.pred) ? s.pred : null }));
  if (!S.selections.length) return false;
  S.active = Math.min(S.selections.length - 1, Math.max(0, Number(state.active) || 0));
  S.steps = (Array.isArray(state.steps) ? state.steps : []).map(validStep).filter(Boolean);
  S.pos = Math.min(S.steps.length, Math.max(0, Number(state.pos) || 0));
  S.pinned = (Array.isArray(state.pinned) ? state.pinned : []).filter(Number.isFinite);
  S.preferredCols = Array.isArray(state.preferredCols) ? state.preferredCols.map(String) : null;
  S.candRev += 1;
  S.selRev += 1;
  return true;
}
