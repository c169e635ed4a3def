// `window.seekerViewer`: the page's state and actions for notebooks and the
// browser tests to query and drive.

import { S, update } from './state.js';
import { $ } from './dom.js';
import { plotAxes } from './grid.js';
import { validLayout } from './layout.js';
import { newSelection, layerState, members, memberCount, setActiveIds, setActivePredicate } from './selections.js';
import { undo, redo, goTo, narrowToSelection, narrowToIntersection, addConstraint } from './narrowing.js';
import { renderTable, csv } from './table.js';
import { layoutChanged } from './controls.js';
import { setDragmode, resetAxes } from './modes.js';
import { inspect, pin, unpin, shownIds, preferredCsv, exportPreferred, preferredColumns, setPreferredColumns } from './inspector.js';

export function installApi() {
  window.seekerViewer = {
    get ready() { return S.ready; },
    get version() { return S.version; },
    get renders() { return S.renders; },
    get lastRenderMs() { return S.lastRenderMs; },
    // Brushes drawn so far, and the last one's times (performance.now()).
    get brushes() { return S.brushes; },
    get lastBrush() { return S.lastBrush && Object.assign({}, S.lastBrush); },
    get polls() { return S.polls; },
    get dragmode() { return S.dragmode; },
    get status() { return S.status; },
    get funnel() { return S.funnel && JSON.parse(JSON.stringify(S.funnel)); },
    get pollingStopped() { return S.pollingStopped; },
    setDragmode,
    resetAxes,
    // The inspector: the candidate shown, the pinned ones, and the
    // preferred designs' table.
    get inspected() { return S.inspected; },
    get pinned() { return S.pinned.slice(); },
    shownIds,
    inspect,
    pin,
    unpin,
    preferredCsv,
    exportPreferred,
    preferredColumns,
    setPreferredColumns,
    get timings() { return Object.assign({}, S.timings); },
    // Figures built, and highlight redraws while a brush was dragged.
    get figures() { return S.figures; },
    get previews() { return S.previews; },
    get overlayMs() { return S.overlayMs; },
    plotDivs: () => [...$('plots').children].map((row) => row.children[2]),
    // Screen position of data on plot i's linear axes: screen_x = x0 + kx * x,
    // screen_y = y0 + ky * y.
    axisMap(i) {
      const { div, xa, ya } = plotAxes(i);
      const b = div.getBoundingClientRect();
      const x0 = b.left + xa._offset + xa.l2p(0);
      const y0 = b.top + ya._offset + ya.l2p(0);
      return [x0, b.left + xa._offset + xa.l2p(1) - x0, y0, b.top + ya._offset + ya.l2p(1) - y0];
    },
    axisRanges(i) {
      const { xa, ya } = plotAxes(i);
      return { x: xa.range.slice(), y: ya.range.slice() };
    },
    counts() {
      return {
        survivors: S.survivors.length,
        candidates: S.candidates.length,
        active: S.active,
        selections: S.selections.map((sel) => ({ name: sel.name, color: sel.color, count: memberCount(sel) })),
        intersection: layerState().goldCount,
        historyPos: S.pos,
        historyLength: S.steps.length,
      };
    },
    // How many points each layer draws in plot `i`: {base, gold, selections: [...]}.
    highlighted(i) {
      const g = S.geom[i];
      const out = { base: 0, gold: 0, selections: [] };
      if (!g) return out;
      const count = (flags) => {
        let n = 0;
        for (let k = 0; k < g.idx.length; k++) if (flags[g.idx[k]]) n += 1;
        return n;
      };
      const L = layerState();
      out.base = g.idx.length;
      out.selections = L.sel.map((l) => count(l.flags));
      out.gold = count(L.gold);
      return out;
    },
    candidateIds: () => S.candidates.map((s) => s.id),
    selectionIds: (j) => (S.selections[j] ? members(S.selections[j]).map((s) => s.id) : []),
    layout: () => JSON.parse(JSON.stringify(S.layout)),
    setLayout(l) {
      const v = validLayout(l);
      if (!v) throw new Error('not a layout');
      S.layout = v;
      layoutChanged();
    },
    newSelection,
    setActive(j) { S.active = j; update(); },
    selectIds: setActiveIds,
    // The predicate of selection j (predicates.js), and setting the active
    // one's.
    selectionPredicate: (j) => (S.selections[j] ? JSON.parse(JSON.stringify(S.selections[j].pred)) : null),
    setPredicate: setActivePredicate,
    parcoordsDiv: () => $('parcoords'),
    historyLabels: () => [...document.querySelectorAll('#history li')].map((li) => li.textContent),
    narrowToSelection,
    narrowToIntersection,
    undo,
    redo,
    goTo,
    addConstraint,
    csv,
    sortBy(col, dir) { S.sort = { col, dir: dir < 0 ? -1 : 1 }; renderTable(); },
  };
}
