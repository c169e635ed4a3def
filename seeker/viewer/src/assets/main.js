// The Viewer page's entry point. The page loads the run and its survivors
// from the JSON API, keeps the exploration state (plot layout, named
// selections, narrowing history, table sort), draws the plot grid with
// plotly.js and the linked highlights of the selections on canvases over it,
// and polls for new and evicted survivors; `window.seekerViewer` exposes the
// state so that notebooks and the browser tests can query and drive it. This
// module owns the first load and the redraw that every change asks for, and
// starts the rest.

import { S, setRedraw, columnsFrom, columnGroups } from './state.js';
import { $, showError, options } from './dom.js';
import { getJson, setData, poll, pollMs, pollFunnel } from './transport.js';
import { showStatus } from './funnel.js';
import { defaultLayout, layoutFromHash, writeHash } from './layout.js';
import { computeCandidates } from './narrowing.js';
import { newSelection } from './selections.js';
import { renderPlots } from './plots.js';
import { scheduleTable } from './table.js';
import { renderControls, renderConstraintInputs, renderCounts, bindControls } from './controls.js';
import { installApi } from './api.js';
import { bindModes } from './modes.js';
import { bindInspector } from './inspector.js';
import { saveState, restoreState } from './persist.js';
import { bindParcoords } from './parcoords.js';

// Brings the page up to date with the state. The plots come first: the
// table waits two frames, until the highlights of a brush have been
// painted, so that they are not held up by a thousand table rows.
function update() {
  computeCandidates();
  renderCounts();
  renderControls();
  const drawn = renderPlots();
  scheduleTable();
  saveState();
  return drawn;
}

async function start() {
  try {
    // Times in ms: when the script started after the page's navigation
    // began, and the steps after that.
    const t0 = performance.now();
    S.timings.start = t0;
    const meta = await getJson('api/meta');
    S.meta = meta;
    S.cols = columnsFrom(meta);
    S.colByName = new Map(S.cols.map((c) => [c.name, c]));
    $('run').textContent = meta.run;
    showStatus(meta.status, false);
    setData(await getJson('api/survivors'));
    await pollFunnel();
    S.timings.fetch = performance.now() - t0;
    S.layout = layoutFromHash() || defaultLayout();
    writeHash();
    // The selections and history of the last visit, or a first selection.
    if (!restoreState()) newSelection();
    options($('constraint-column'), columnGroups(), null);
    bindParcoords();
    renderConstraintInputs();
    S.timings.beforeRender = performance.now() - t0;
    await update();
    S.timings.ready = performance.now() - t0;
    requestAnimationFrame(() => requestAnimationFrame(() => { S.timings.painted = performance.now() - t0; }));
    S.ready = true;
    setTimeout(poll, pollMs);
  } catch (e) {
    showError(e.message);
  }
}

setRedraw(update);
installApi();
bindControls();
bindModes();
bindInspector();
start();
