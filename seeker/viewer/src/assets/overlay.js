// The highlight canvases between each row's two figures: every selection's
// points in its color and the intersection's in gold, written straight into
// the canvas' pixels for scatter plots and drawn as bars for histograms.

import { S, GOLD } from './state.js';
import { axisIds, gridShape, parts, glPixelRatio, scaleOf } from './grid.js';
import { layerState } from './selections.js';

// The highlight layers in drawing order: the selections, then their
// intersection on top.
function highlightLayers() {
  const L = layerState();
  const out = L.sel.map((s, j) => ({ flags: s.flags, count: s.count, color: S.selections[j].color, alpha: 0.55 }));
  out.push({ flags: L.gold, count: L.goldCount, color: GOLD, alpha: 0.9 });
  return out;
}

function rgba32(hex) {
  const n = parseInt(hex.slice(1), 16);
  // Canvas pixels are RGBA bytes, so one little-endian 32-bit word is ABGR.
  return ((255 << 24) | ((n & 0xff) << 16) | (n & 0xff00) | ((n >> 16) & 0xff)) >>> 0;
}

// Draws the highlights of row r's plots on its canvas, on the axes of its
// top figure.
export function drawOverlay(r) {
  const p = parts(r);
  const fl = p && p.top._fullLayout;
  if (!fl || !fl._size) return;
  const t0 = performance.now();
  const canvas = p.canvas;
  const ratio = glPixelRatio();
  const w = Math.round(fl.width * ratio);
  const h = Math.round(fl.height * ratio);
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w;
    canvas.height = h;
    canvas.style.width = fl.width + 'px';
    canvas.style.height = fl.height + 'px';
    p.row.pixels = null;
  }
  const ctx = canvas.getContext('2d');
  const layers = highlightLayers();
  if (!layers.some((ly) => ly.count > 0)) {
    ctx.clearRect(0, 0, w, h);
    S.overlayMs = performance.now() - t0;
    return;
  }
  if (!p.row.pixels) p.row.pixels = ctx.createImageData(w, h);
  const img = p.row.pixels;
  const px = new Uint32Array(img.data.buffer);
  px.fill(0);
  const { cols } = gridShape();
  const hists = [];
  for (let c = 0; c < cols; c++) {
    const g = S.geom[r * cols + c];
    if (!g) break;
    const ax = axisIds(c);
    const xa = fl[ax.xKey];
    const ya = fl[ax.yKey];
    if (!xa || !ya) continue;
    if (g.type === 'scatter') drawMarks(px, w, h, ratio, g, xa, ya, layers);
    else hists.push({ g, xa, ya });
  }
  ctx.putImageData(img, 0, 0);
  for (const hs of hists) drawBars(ctx, ratio, hs, layers);
  S.overlayMs = performance.now() - t0;
}

// Scratch space of drawMarks, kept between draws so that brushing does
// not churn the garbage collector.
let lastLayer = new Int32Array(0);

// Each highlighted point as an "x", 7 px across and 2 px thick, clipped
// to its plot's area, in the color of the last layer that holds it. Each
// point is drawn once, layer by layer so that the later layers' marks
// cover the earlier ones where they overlap.
function drawMarks(px, w, h, ratio, g, xa, ya, layers) {
  // Device pixels of a position: bx + x * mx across, by + y * my down.
  const rx = Number(xa.range[0]);
  const ry = Number(ya.range[0]);
  const mx = (xa._length / (Number(xa.range[1]) - rx)) * ratio;
  const my = (-ya._length / (Number(ya.range[1]) - ry)) * ratio;
  const bx = xa._offset * ratio - rx * mx;
  const by = (ya._offset + ya._length) * ratio - ry * my;
  const left = Math.max(0, Math.floor(xa._offset * ratio));
  const right = Math.min(w, Math.ceil((xa._offset + xa._length) * ratio));
  const top = Math.max(0, Math.floor(ya._offset * ratio));
  const bottom = Math.min(h, Math.ceil((ya._offset + ya._length) * ratio));
  const half = Math.round(3 * ratio);
  const thick = Math.max(2, Math.round(1.5 * ratio));
  const shift = thick >> 1;
  const n = g.idx.length;
  const used = [];
  layers.forEach((ly, j) => { if (ly.count) used.push(j); });
  // The last layer that holds each point, or -1.
  if (lastLayer.length < n) lastLayer = new Int32Array(n);
  for (let k = 0; k < n; k++) {
    const c = g.idx[k];
    lastLayer[k] = -1;
    for (let a = used.length - 1; a >= 0; a--) {
      if (layers[used[a]].flags[c]) { lastLayer[k] = used[a]; break; }
    }
  }
  for (const j of used) {
    const color = rgba32(layers[j].color);
    for (let k = 0; k < n; k++) {
      if (lastLayer[k] !== j) continue;
      const cx = Math.round(bx + g.x[k] * mx);
      const cy = Math.round(by + g.y[k] * my);
      const x0 = cx - half - shift;
      const x1 = cx + half - shift + thick;
      if (x1 <= left || x0 >= right || cy + half < top || cy - half >= bottom) continue;
      if (x0 >= left && x1 <= right && cy - half >= top && cy + half < bottom) {
        // Wholly inside: no clipping.
        for (let t = -half; t <= half; t++) {
          const a = (cy + t) * w + cx + t - shift;
          const b = (cy - t) * w + cx + t - shift;
          for (let d = 0; d < thick; d++) { px[a + d] = color; px[b + d] = color; }
        }
        continue;
      }
      for (let t = -half; t <= half; t++) {
        const y1 = cy + t;
        const y2 = cy - t;
        const row1 = y1 >= top && y1 < bottom ? y1 * w : -1;
        const row2 = y2 >= top && y2 < bottom ? y2 * w : -1;
        for (let d = 0; d < thick; d++) {
          const x = cx + t + d - shift;
          if (x < left || x >= right) continue;
          if (row1 >= 0) px[row1 + x] = color;
          if (row2 >= 0) px[row2 + x] = color;
        }
      }
    }
  }
}

// Each layer's count per bar of a histogram, over the grey bar of all
// candidates.
function drawBars(ctx, ratio, hs, layers) {
  const { g, xa, ya } = hs;
  const sx = scaleOf(xa, false);
  const sy = scaleOf(ya, true);
  const b = g.bins;
  ctx.save();
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  ctx.beginPath();
  ctx.rect(xa._offset, ya._offset, xa._length, ya._length);
  ctx.clip();
  for (const ly of layers) {
    if (!ly.count) continue;
    const counts = new Array(b.count).fill(0);
    for (let k = 0; k < g.idx.length; k++) if (ly.flags[g.idx[k]]) counts[b.of(g.x[k])] += 1;
    ctx.globalAlpha = ly.alpha;
    ctx.fillStyle = ly.color;
    counts.forEach((n, j) => {
      if (!n) return;
      const x0 = sx(b.start + j * b.size);
      const x1 = sx(b.start + (j + 1) * b.size);
      const y0 = sy(0);
      const y1 = sy(n);
      ctx.fillRect(Math.min(x0, x1), Math.min(y0, y1), Math.abs(x1 - x0), Math.abs(y1 - y0));
    });
  }
  ctx.restore();
}
