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
  if (gone) text += status === 'running' ? '' : ' (the seeker has exited; the page keeps its last data)';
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
}
