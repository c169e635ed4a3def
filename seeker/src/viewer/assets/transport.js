// Talking to the server: the JSON API's requests with the page's token, and
// the polling that brings in new and evicted survivors.

import { S, update } from './state.js';
import { showError, $ } from './dom.js';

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

export async function poll() {
  try {
    const meta = await getJson('api/meta');
    if (meta) {
      S.meta = meta;
      $('status').textContent = meta.status;
    }
    const body = await getJson('api/survivors?since=' + encodeURIComponent(S.version));
    S.polls += 1;
    if (body) {
      setData(body);
      await update();
    }
    showError('');
  } catch (e) {
    showError(e.message);
  }
  setTimeout(poll, pollMs);
}
