// What a drag in the plots does, always at hand above the grid: box or
// lasso selection, zoom or pan, the same for every plot, and a way back from
// a zoom or pan (Reset axes, and Escape for selecting again). The page draws
// this toolbar instead of plotly's mode bar, which offers no box or lasso
// for a figure whose traces are empty (the scatter plots' points live in the
// figure below), so that after a zoom nothing but a reload gave selection
// back.

import { S } from './state.js';
import { $ } from './dom.js';
import { axisIds, gridShape, figureOf } from './grid.js';
import { rangesOf } from './plots.js';

export const MODES = ['select', 'lasso', 'zoom', 'pan'];

const NOTES = {
  zoom: 'a drag zooms: Box select, Lasso select or Esc to select again',
  pan: 'a drag pans: Box select, Lasso select or Esc to select again',
};

// The top figures of every row take the mode; the toolbar shows it.
export function setDragmode(mode) {
  if (!MODES.includes(mode)) throw new Error('no such drag mode: ' + mode);
  S.dragmode = mode;
  const { rows } = gridShape();
  for (let r = 0; r < rows; r++) {
    const top = figureOf(r);
    if (top && top._fullLayout && top._fullLayout.dragmode !== mode) {
      S.rendering += 1;
      Plotly.relayout(top, { dragmode: mode }).finally(() => { S.rendering -= 1; });
    }
  }
  renderModes();
}

export function renderModes() {
  for (const m of MODES) $('mode-' + m).setAttribute('aria-pressed', String(S.dragmode === m));
  $('mode-note').textContent = NOTES[S.dragmode] || '';
}

// Every plot back to the span of its candidates, undoing zooms and pans.
export function resetAxes() {
  const { cols, rows } = gridShape();
  const done = [];
  for (let r = 0; r < rows; r++) {
    const top = figureOf(r);
    if (!top || !top._fullLayout) continue;
    const update = {};
    for (let c = 0; c < cols; c++) {
      const g = S.geom[r * cols + c];
      if (!g) continue;
      const ax = axisIds(c);
      const range = rangesOf(g);
      update[ax.xKey + '.range'] = range.x;
      update[ax.yKey + '.range'] = range.y;
    }
    done.push(Plotly.relayout(top, update));
  }
  return Promise.all(done);
}

export function bindModes() {
  for (const m of MODES) $('mode-' + m).onclick = () => setDragmode(m);
  $('reset-axes').onclick = () => resetAxes();
  document.addEventListener('keydown', (ev) => {
    if (ev.key === 'Escape' && (S.dragmode === 'zoom' || S.dragmode === 'pan')) setDragmode('select');
  });
  renderModes();
}
