// The named selections: creating them, setting the active one's predicate
// (predicates.js), and which current candidates each holds and which are in all of them (the
// intersection), computed once per change.

import { S, update } from './state.js';
import { compile } from './predicates.js';

const PALETTE = ['#d62728', '#9467bd', '#2ca02c', '#1f77b4', '#ff7f0e', '#17becf', '#8c564b', '#e377c2'];

export function newSelection(name) {
  const n = S.selections.length;
  S.selections.push({ name: name || 'Selection ' + (n + 1), color: PALETTE[n % PALETTE.length], pred: null });
  S.active = S.selections.length - 1;
  S.selRev += 1;
  update();
}

// Which current candidates each selection holds, and which are in every
// non-empty selection (the gold intersection): a flag per candidate (by
// its index in S.candidates) and layer, with the counts.
export function layerState() {
  const key = S.candFor + ':' + S.selRev;
  if (S.layerCache && S.layerCache.key === key) return S.layerCache;
  const cand = S.candidates;
  const n = cand.length;
  // Each selection's predicate applied to the current candidates, so that
  // survivors that arrived or left since it was drawn are counted right.
  const sel = S.selections.map((sl) => {
    const flags = new Uint8Array(n);
    let count = 0;
    if (sl.pred) {
      const keeps = compile(sl.pred);
      for (let k = 0; k < n; k++) {
        if (keeps(cand[k])) { flags[k] = 1; count += 1; }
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

export function members(sel) {
  const j = S.selections.indexOf(sel);
  return j < 0 ? [] : flagged(layerState().sel[j].flags);
}

export function memberCount(sel) {
  const j = S.selections.indexOf(sel);
  return j < 0 ? 0 : layerState().sel[j].count;
}

export function intersection() {
  return flagged(layerState().gold);
}

// Sets the active selection's predicate (null empties it).
export function setActivePredicate(pred) {
  const sel = S.selections[S.active];
  if (!sel) return Promise.resolve();
  sel.pred = pred;
  S.selRev += 1;
  return update();
}

// The active selection holds exactly these ids, whatever arrives later.
export function setActiveIds(ids) {
  return setActivePredicate(ids && ids.length ? { kind: 'ids', ids: [...ids] } : null);
}

// The ids each selection holds among the current candidates.
export function memberSets() {
  return S.selections.map((sel) => new Set(members(sel).map((s) => s.id)));
}
