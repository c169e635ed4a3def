// The run's funnel and progress: how many candidates there are, how many
// are evaluated, failed to evaluate, failed each constraint, are dominated
// and are on the front (GET /api/funnel), with a progress bar, the rate of
// the last polls and the time left while the run goes on; and the run's
// state in the header, which says "run finished" (not an error) once the
// run has ended, also when the seeker then exits and stops answering.

import { S } from './state.js';
import { $, el } from './dom.js';

const STATUS_TEXT = { running: 'running', finished: 'run finished', stopped: 'run stopped' };

// Shows the run's state; `gone` when the server no longer answers.
export function showStatus(status, gone) {
  S.status = status;
  const s = $('status');
  let text = STATUS_TEXT[status] || String(status);
  // A running run whose seeker stopped answering (stopped, killed, or the
  // network) is not said to be running: the page's figures are as they
  // were when it last answered.
  if (gone) {
    text = status === 'running'
      ? 'not answering since ' + (S.silentSince || new Date()).toLocaleTimeString() + ' (the page keeps its last data and tries again)'
      : text + ' (the seeker has exited; the page keeps its last data)';
  }
  s.textContent = text;
  s.className = gone && status === 'running' ? 'gone' : status;
}

function plural(n, one, many) {
  return n + ' ' + (n === 1 ? one : many);
}

// The settled counts of the last polls, for the rate: [time ms, settled].
const seen = [];

function rateLine(f) {
  const settled = f.evaluated + f.errors;
  const now = performance.now();
  seen.push([now, settled]);
  while (seen.length > 2 && now - seen[0][0] > 30000) seen.shift();
  const [t0, n0] = seen[0];
  const pct = f.total ? Math.floor((100 * settled) / f.total) : 0;
  let text = settled + ' of ' + f.total + (f.enumeration_complete ? '' : '+') + ' settled (' + pct + ' %)';
  if (f.status === 'running') {
    text += ', ' + f.running + ' running';
    const dt = (now - t0) / 1000;
    if (dt > 0 && settled > n0) {
      const rate = (settled - n0) / dt;
      text += ', ' + rate.toPrecision(3) + '/s';
      if (f.enumeration_complete) text += ', about ' + Math.ceil((f.total - settled) / rate) + ' s left';
    }
  }
  return text;
}

export function renderFunnel(f) {
  S.funnel = f;
  const settled = f.evaluated + f.errors;
  $('progress').max = Math.max(1, f.total);
  $('progress').value = settled;
  $('progress-text').textContent = rateLine(f);
  const list = $('funnel');
  list.innerHTML = '';
  const item = (text, cls) => list.appendChild(el('li', { className: cls || '' }, [text]));
  item(plural(f.total, 'candidate', 'candidates') + (f.enumeration_complete ? '' : ' so far'));
  item(f.evaluated + ' evaluated' + (f.pending + f.running ? ', ' + (f.pending + f.running) + ' to go' : ''));
  if (f.errors) item(f.errors + ' failed to evaluate');
  item(f.rejected + ' failed the constraints');
  for (const c of f.constraints || []) item(c.failed + ' violate ' + c.constraint, 'sub');
  item(f.dominated + ' dominated');
  item(f.front + ' on the front');
  if (f.checks && f.checks.chosen) renderChecks(item, f.checks);
  if (f.search) renderSearch(list, f.search);
}

// The spot checks: results evaluated again by another worker, which must
// agree bit for bit; a mismatch is shown with what it found, since it means
// a worker was quarantined and its results evaluated again.
function renderChecks(item, c) {
  let text = 'spot checks: ' + c.agreed + ' of ' + c.chosen + ' agreed bit for bit';
  if (c.open) text += ', ' + c.open + ' open' + (c.disputed ? ' (' + c.disputed + ' disputed)' : '');
  if (c.convicted) text += ', ' + plural(c.convicted, 'worker convicted', 'workers convicted');
  if (c.unresolved) text += ', ' + c.unresolved + ' unresolved';
  if (c.unchecked) text += ', ' + c.unchecked + ' unchecked (no other worker)';
  item(text, c.convicted || c.unresolved ? 'checks mismatch' : 'checks');
  for (const n of c.notes || []) item('mismatch: ' + n, 'sub mismatch');
}

// A guided search: its strategy, the evaluations proposed of its budget,
// and the front's hypervolume after each generation as a small line.
function renderSearch(list, s) {
  const hv = s.hypervolume || [];
  const last = hv.length ? ', hypervolume ' + hv[hv.length - 1][1].toPrecision(4) : '';
  const li = el('li', { className: 'search' }, [
    'search: ' + s.strategy + ', ' + s.proposed + ' of ' + s.budget + ' evaluations, ' +
      plural(s.generations, 'generation', 'generations') + last,
  ]);
  if (hv.length > 1) {
    const NS = 'http://www.w3.org/2000/svg';
    const w = 160, h = 32;
    const x0 = hv[0][0], x1 = hv[hv.length - 1][0];
    let y0 = Infinity, y1 = -Infinity;
    for (const p of hv) { y0 = Math.min(y0, p[1]); y1 = Math.max(y1, p[1]); }
    const sx = (x) => (x1 > x0 ? ((x - x0) / (x1 - x0)) * w : 0);
    const sy = (y) => (y1 > y0 ? h - ((y - y0) / (y1 - y0)) * h : h / 2);
    const svg = document.createElementNS(NS, 'svg');
    svg.setAttribute('width', String(w));
    svg.setAttribute('height', String(h));
    svg.setAttribute('aria-label', 'hypervolume over evaluations');
    const line = document.createElementNS(NS, 'polyline');
    line.setAttribute('points', hv.map((p) => sx(p[0]).toFixed(1) + ',' + sy(p[1]).toFixed(1)).join(' '));
    line.setAttribute('fill', 'none');
    line.setAttribute('stroke', 'currentColor');
    svg.appendChild(line);
    li.appendChild(document.createElement('br'));
    li.appendChild(svg);
  }
  list.appendChild(li);
}
