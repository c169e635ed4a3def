// Selections and narrowing steps as predicates over a candidate's values,
// not lists of ids: a box or lasso in its plot's two columns, the bars of a
// histogram, a range or a set of names of one column, or all of several.
// A predicate is plain JSON (so that the page can keep it in local storage)
// and is applied again to whatever the survivors are: a design that arrives
// inside a box drawn earlier is in the selection, one evicted leaves it.
//
// Kinds:
// - {kind: 'ids', ids: [...]}: exactly these candidates (the notebook API's
//   selectIds);
// - {kind: 'box', dims: [dim, ...]}: every dim holds, a dim being
//   {col, min, max} or {col, ranges: [[min, max], ...]} on a number, or
//   {col, values: [...]} on a name;
// - {kind: 'lasso', x, y, xs, ys, xcats, ycats}: inside the polygon of
//   (xs, ys) in the plot's positions; `xcats`/`ycats` name the categories
//   of a textual column in their order on the axis, or are null;
// - {kind: 'bins', col, start, size, bins: [...]}: a number whose histogram
//   bar floor((v - start) / size) is one of `bins`;
// - {kind: 'all', preds: [...]}: every predicate holds.

import { S, value } from './state.js';

function colOf(name) {
  return S.colByName.get(name) || null;
}

export function insidePolygon(xs, ys, x, y) {
  let inside = false;
  for (let a = 0, b = xs.length - 1; a < xs.length; b = a++) {
    if ((ys[a] > y) !== (ys[b] > y) && x < xs[a] + ((y - ys[a]) / (ys[b] - ys[a])) * (xs[b] - xs[a])) inside = !inside;
  }
  return inside;
}

function numberOf(s, name) {
  const col = colOf(name);
  if (!col) return null;
  const v = value(s, col);
  return typeof v === 'number' && Number.isFinite(v) ? v : null;
}

function position(s, name, cats) {
  const col = colOf(name);
  if (!col) return null;
  const v = value(s, col);
  if (v === null) return null;
  if (cats) {
    const k = cats.indexOf(String(v));
    return k < 0 ? null : k;
  }
  return typeof v === 'number' && Number.isFinite(v) ? v : null;
}

function dimKeeps(d, s) {
  if (Array.isArray(d.ranges)) {
    const v = numberOf(s, d.col);
    return v !== null && d.ranges.some(([lo, hi]) => v >= lo && v <= hi);
  }
  if (Array.isArray(d.values)) {
    const col = colOf(d.col);
    const v = col ? value(s, col) : null;
    return v !== null && d.values.includes(String(v));
  }
  const v = numberOf(s, d.col);
  return v !== null && v >= d.min && v <= d.max;
}

// Compiles `pred` into a test of one candidate; null holds nobody.
export function compile(pred) {
  if (!pred) return () => false;
  switch (pred.kind) {
    case 'ids': {
      const set = new Set(pred.ids);
      return (s) => set.has(s.id);
    }
    case 'box':
      return (s) => pred.dims.every((d) => dimKeeps(d, s));
    case 'lasso': {
      const xs = pred.xs.map(Number);
      const ys = pred.ys.map(Number);
      return (s) => {
        const x = position(s, pred.x, pred.xcats);
        const y = position(s, pred.y, pred.ycats);
        return x !== null && y !== null && insidePolygon(xs, ys, x, y);
      };
    }
    case 'bins': {
      const set = new Set(pred.bins);
      return (s) => {
        const v = numberOf(s, pred.col);
        return v !== null && set.has(Math.floor((v - pred.start) / pred.size));
      };
    }
    case 'all': {
      const parts = pred.preds.map(compile);
      return (s) => parts.every((f) => f(s));
    }
    default:
      return () => false;
  }
}

// Whether a predicate read from storage or a notebook has a known shape.
export function validPredicate(p) {
  if (!p || typeof p !== 'object') return false;
  switch (p.kind) {
    case 'ids': return Array.isArray(p.ids);
    case 'box': return Array.isArray(p.dims) && p.dims.every((d) => d && typeof d.col === 'string');
    case 'lasso': return typeof p.x === 'string' && typeof p.y === 'string' && Array.isArray(p.xs) && Array.isArray(p.ys);
    case 'bins': return typeof p.col === 'string' && Array.isArray(p.bins) && p.size > 0;
    case 'all': return Array.isArray(p.preds) && p.preds.every(validPredicate);
    default: return false;
  }
}
