// Small helpers for the page's elements: finding and building them, filling
// a <select>, showing an error, and formatting values for display.

export const $ = (id) => document.getElementById(id);

export function showError(msg) {
  $('error').textContent = msg || '';
}

export function options(select, cols, current) {
  select.innerHTML = '';
  for (const c of cols) {
    const o = document.createElement('option');
    o.value = c.name;
    o.textContent = c.name;
    if (c.name === current) o.selected = true;
    select.appendChild(o);
  }
}

export function el(tag, attrs, children) {
  const e = document.createElement(tag);
  Object.assign(e, attrs || {});
  (children || []).forEach((c) => e.appendChild(typeof c === 'string' ? document.createTextNode(c) : c));
  return e;
}

export function fmt(v) {
  if (v === null) return '';
  if (typeof v === 'number') return Number.isInteger(v) ? String(v) : String(Number(v.toPrecision(6)));
  return String(v);
}

export function escapeHtml(s) {
  return s.replace(/[&<>"']/g, (ch) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[ch]));
}
