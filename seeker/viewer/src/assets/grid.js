// The plot grid's structure: its shape, the elements of each row (the points
// figure, the highlight canvas, the top figure and the hover label), plotly's
// axis names of each plot, and the scale from an axis' data to its pixels.

import { S } from './state.js';
import { $, el } from './dom.js';

export function axisIds(i) {
  const n = i === 0 ? '' : String(i + 1);
  return { n, x: 'x' + n, y: 'y' + n, xKey: 'xaxis' + n, yKey: 'yaxis' + n };
}

export function gridShape() {
  const n = S.layout.plots.length;
  const cols = Math.max(1, Math.min(S.layout.cols, n || 1));
  return { cols, rows: Math.ceil(n / cols) };
}

// Row r of the grid: the points figure, the highlight canvas and the top
// figure, stacked in that order; the canvas lets the pointer through.
export function rowBox(r) {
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

export const parts = (r) => {
  const row = $('plots').children[r];
  return row ? { row, points: row.children[0], canvas: row.children[1], top: row.children[2], tip: row.children[3] } : null;
};

export function figureOf(r) {
  const p = parts(r);
  return p ? p.top : null;
}

export function glPixelRatio() {
  return Math.min(4, Math.max(1, window.devicePixelRatio || 1));
}

// An axis' scale: the figure pixel of a position on it.
export function scaleOf(ax, vertical) {
  const r0 = Number(ax.range[0]);
  const k = ax._length / (Number(ax.range[1]) - r0);
  const off = ax._offset;
  const len = ax._length;
  return vertical ? (c) => off + len - (c - r0) * k : (c) => off + (c - r0) * k;
}

// Where plot `i` and its axes are: its top figure and plotly's axis names.
export function plotAxes(i) {
  const { cols } = gridShape();
  const div = figureOf(Math.floor(i / cols));
  const ax = axisIds(i % cols);
  if (!div || !div._fullLayout) throw new Error('no plot ' + i);
  return { div, xa: div._fullLayout[ax.xKey], ya: div._fullLayout[ax.yKey] };
}
