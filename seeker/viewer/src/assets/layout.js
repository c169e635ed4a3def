// The plot layout (which plots, on which columns, in how many grid columns):
// the default one for a run, checking one that comes from outside, and
// keeping it in the URL hash so that a view can be shared.

import { S, plotColumns, naturalFlip } from './state.js';
import { showError } from './dom.js';

export function defaultLayout() {
  const metrics = S.cols.filter((c) => c.kind === 'metric');
  let crit = metrics.filter((c) => c.sense);
  if (crit.length < 2) crit = metrics;
  if (crit.length < 2) crit = plotColumns();
  const plots = [];
  for (let i = 0; i + 1 < crit.length && plots.length < 4; i += 2) {
    plots.push(scatterSpec(crit[i], crit[i + 1]));
  }
  if (crit.length % 2 === 1 && crit.length > 2 && plots.length < 4) {
    plots.push(scatterSpec(crit[crit.length - 1], crit[0]));
  }
  if (plots.length === 0 && crit.length === 1) plots.push({ type: 'hist', x: crit[0].name });
  return { cols: 2, plots };
}

// Better to the left and down: a criterion to maximise is drawn with its
// axis flipped.
function scatterSpec(x, y) {
  return { type: 'scatter', x: x.name, y: y.name, flipX: naturalFlip(x), flipY: naturalFlip(y) };
}

export function validLayout(l) {
  if (!l || !Array.isArray(l.plots)) return null;
  const plots = [];
  for (const p of l.plots) {
    if (!p || !S.colByName.has(p.x)) continue;
    if (p.type === 'hist') plots.push({ type: 'hist', x: p.x });
    else if (p.type === 'scatter' && S.colByName.has(p.y)) {
      // A layout that does not say how an axis runs gets the criterion's
      // better end first.
      const flip = (v, col) => (v === undefined ? naturalFlip(S.colByName.get(col)) : !!v);
      plots.push({ type: 'scatter', x: p.x, y: p.y, flipX: flip(p.flipX, p.x), flipY: flip(p.flipY, p.y) });
    }
  }
  const cols = Math.min(6, Math.max(1, Math.round(Number(l.cols) || 2)));
  return { cols, plots };
}

export function layoutFromHash() {
  const h = new URLSearchParams(location.hash.slice(1)).get('layout');
  if (!h) return null;
  try {
    return validLayout(JSON.parse(h));
  } catch (e) {
    showError('the layout in the URL is not valid: ' + e.message);
    return null;
  }
}

export function writeHash() {
  const hash = '#layout=' + encodeURIComponent(JSON.stringify(S.layout));
  history.replaceState(null, '', location.pathname + location.search + hash);
}
