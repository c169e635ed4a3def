// Small helpers for the page's elements: finding and building them, filling
// a <select>, showing an error, and formatting values for display.

export const $ = (id) => document.getElementById(id);

export function showError(msg) {
  $('error').textContent = msg || '';
}

// Fills `select` with `groups` of columns ([title, columns] pairs), each
// shown by its label, with `current` chosen.
export function options(select, groups, current) {
  select.innerHTML = '';
  for (const [title, cols] of groups) {
    const g = document.createElement('optgroup');
    g.label = title;
    for (const c of cols) {
      const o = document.createElement('option');
      o.value = c.name;
      o.textContent = c.label || c.name;
      o.title = c.name;
      if (c.name === current) o.selected = true;
      g.appendChild(o);
    }
    select.appendChild(g);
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
