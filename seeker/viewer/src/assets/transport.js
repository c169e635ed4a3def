// Talking to the server: the JSON API's requests with the page's token, and
// the polling that brings in new and evicted survivors, the run's state and
// its funnel.

import { S, update } from './state.js';
import { showError } from './dom.js';
import { renderFunnel, showStatus } from './funnel.js';

const params = new URLSearchParams(location.search);

const token = params.get('token');

export const pollMs = Math.max(100, Number(params.get('poll')) || 2000);

function authHeaders() {
  return token ? { Authorization: 'Bearer ' + token } : {};
}

export async function getJson(path) {
  const resp = await fetch(path, { headers: authHeaders(), cache: 'no-store' });
  if (resp.status === 304) return null;
  const body = await resp.json().catch(() => ({ error: 'response is not JSON' }));
  if (!resp.ok) throw new Error(path + ': ' + (body.error || resp.status));
  return body;
}

export function setData(body) {
  const ok = Array.isArray(body.survivors);
  if (!ok) throw new Error('api/survivors: no survivors list');
  S.survivors = body.survivors;
  S.version = body.version;
  S.candRev += 1;
}

// Reads the funnel; a source that cannot give one leaves the panel as it is.
export async function pollFunnel() {
  const f = await getJson('api/funnel');
  if (f) renderFunnel(f);
  return f;
}

// One round of polling: the run's state, its survivors when they changed,
// and the funnel. Once the run has finished and the page holds its last
// survivors, polling stops. A server that stops answering after the run
// ended (`seeker start` exits when its run is done) is the end of the run,
// said so, not an error; while the run goes on it is an error, and the page
// keeps trying.
export async function poll() {
  try {
    const meta = await getJson('api/meta');
    if (meta) {
      S.meta = meta;
      showStatus(meta.status, false);
    }
    const body = await getJson('api/survivors?since=' + encodeURIComponent(S.version));
    S.polls += 1;
    if (body) {
      setData(body);
      await update();
    }
    await pollFunnel();
    showError('');
    S.silentSince = null;
    if (meta && meta.status === 'finished' && !body) {
      S.pollingStopped = true;
      return;
    }
  } catch (e) {
    if (S.status === 'finished' || S.status === 'stopped') {
      showStatus(S.status, true);
      showError('');
      S.pollingStopped = true;
      return;
    }
    if (!S.silentSince) S.silentSince = new Date();
    showStatus(S.status || 'running', true);
    showError('the seeker is not answering (since ' + S.silentSince.toLocaleTimeString() + '; still trying): ' + e.message);
  }
  // While the seeker is silent the page asks less often, up to every 10 s,
  // rather than failing a request every poll.
  const silentMs = S.silentSince ? Date.now() - S.silentSince.getTime() : 0;
  setTimeout(poll, S.silentSince ? Math.min(10000, Math.max(pollMs, silentMs / 2)) : pollMs);
}
