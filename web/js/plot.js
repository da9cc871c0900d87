// The plot component for live and stored data: the four time panels (channels.js) drawn by
// uPlot with one cursor synchronised across them, zoom (drag a span, mouse wheel) and pan
// (shift-drag), reset (double-click or the Reset button), phase bands and event markers on the
// time axis, red/yellow limit lines, and a read-out table of every channel at the cursor.
//
// Data in: setData(cols, [t0, t1], panels?) with cols in PLOT_CHANNELS order (arrays, null =
// gap); `panels` (indices) repaints only those (the live view paints one or two per frame).
// When the operator zooms, `onRange([t0, t1] | null)` is called (null: back to the full view).
import uPlot from '/node_modules/uplot/dist/uPlot.esm.js';
import { PANELS, PLOT_CHANNELS, LIMIT_COLORS } from './channels.js';
import { el, fmt, onFrame, setText } from './util.js';

const BAND_COLORS = ['rgba(28,100,200,0.07)', 'rgba(43,138,62,0.08)', 'rgba(240,140,0,0.08)', 'rgba(134,142,150,0.10)'];

export class TimePlots {
  constructor(root, { onRange = () => {}, syncKey = 'mb', readoutHz = Infinity } = {}) {
    this.root = root;
    // Without a cursor on a plot the read-out shows the newest sample; live, at readoutHz at
    // most (its text changing on every redraw cost a page layout and paint each time).
    this.readoutMs = 1000 / readoutHz;
    this.readoutAt = -Infinity;
    this.readoutTimer = null;
    this.onRange = onRange;
    this.panels = [];
    this.phases = [];     // [{name, t0, t1}]
    this.markers = [];    // [{t, label, kind}]
    this.zoom = null;     // [t0, t1] chosen by the operator, or null
    this.view = [0, 20];  // x range shown when not zoomed
    this.cols = PLOT_CHANNELS.map(() => []);
    this.ticks = {};      // panel id -> the y tick labels drawn last (for the tests)
    this.limits = {};     // panel id -> [{v, level, label}] (limits.js, from the server's schema)
    const sync = uPlot.sync(syncKey);
    for (const def of PANELS) {
      const fig = el('figure', { class: 'plot', id: `plot-${def.id}`, 'data-panel': def.id });
      const legend = el('figcaption', {}, el('b', { text: def.title }), ' ',
        ...def.series.map((s) => el('span', { class: 'lg' },
          el('i', { class: 'sw', style: `border-color:${s.color};border-style:${s.dash ? 'dashed' : 'solid'}` }), s.label)));
      fig.append(legend);
      root.append(fig);
      const idx = def.series.map((s) => PLOT_CHANNELS.indexOf(s.ch));
      const self = this;
      const opts = {
        width: 400, height: 180,
        scales: { x: { time: false, auto: false, range: () => self.xRange() },
          y: { range: (u, lo, hi) => yRange(lo, hi, def.minSpan) } },
        legend: { show: false },
        cursor: { sync: { key: sync.key, setSeries: false }, drag: { x: true, y: false, setScale: false } },
        select: { show: true },
        axes: [
          { label: 't [s]', size: 30, labelSize: 14, font: '11px system-ui', labelFont: '11px system-ui' },
          { label: `${def.title} [${def.unit}]`, size: 46, labelSize: 14, font: '11px system-ui', labelFont: '11px system-ui',
            values: (u, splits, ax, space, incr) => (self.ticks[def.id] = tickLabels(splits, incr)) },
        ],
        series: [{ label: 't' }, ...def.series.map((s) => ({
          // 1 px: a hairline is what Chromium's software raster draws fastest; at 1.25 px the
          // four panels' traces cost 9 ms of raster per repaint against 2 ms (measured in-page).
          label: s.label, stroke: s.color, width: 1, dash: s.dash, spanGaps: false, points: { show: false },
        }))],
        hooks: {
          drawClear: [(u) => self.drawBands(u)],
          draw: [(u) => self.drawOverlay(u, def)],
          setSelect: [(u) => self.onSelect(u)],
          setCursor: [(u) => self.onCursor(u)],
        },
      };
      const u = new uPlot(opts, [[], ...def.series.map(() => [])], fig);
      this.panels.push({ def, u, fig, idx });
      this.attachGestures(u);
    }
    this.readout = el('table', { class: 'readout', 'aria-label': 'Values at the cursor' });
    root.append(el('section', { class: 'plot readout-box', id: 'plot-readout' },
      el('h3', { text: 'At the cursor' }), this.readout,
      el('p', { class: 'hint', text: 'Drag or wheel: zoom · shift-drag: pan · double-click: reset · on a focused plot: + − ← → 0' })));
    this.renderReadout(null);
  }

  // The x range drawn: the operator's zoom, else the view the data source set.
  xRange() { return this.zoom ?? this.view; }

  setPhases(p) { this.phases = p ?? []; this.redraw(); }
  setMarkers(m) { this.markers = m ?? []; this.redraw(); }
  setLimits(l) { this.limits = l ?? {}; this.redraw(); }
  setData(cols, view, panels = null) {
    this.cols = cols;
    if (view) this.view = view;
    for (const k of panels ?? this.panels.keys()) {
      const { u, idx } = this.panels[k];
      u.setData([cols[0], ...idx.map((i) => cols[i] ?? [])], false);
      u.setScale('x', { min: this.xRange()[0], max: this.xRange()[1] });
    }
    if (this.cursorT === null || this.cursorT === undefined) this.latestReadout();
  }
  latestReadout() {
    const wait = this.readoutAt + this.readoutMs - performance.now();
    if (wait > 0) {
      this.readoutTimer ??= setTimeout(() => { this.readoutTimer = null; this.latestReadout(); }, wait);
      return;
    }
    this.readoutAt = performance.now();
    if (this.cursorT === null || this.cursorT === undefined) this.renderReadout(this.cols[0].length - 1);
  }
  redraw() { for (const { u } of this.panels) u.redraw(false); }
  resize(width, height) {
    for (const { u } of this.panels) u.setSize({ width, height });
  }
  setZoom(range) {
    this.zoom = range;
    for (const { u } of this.panels) u.setScale('x', { min: this.xRange()[0], max: this.xRange()[1] });
    this.onRange(range);
    this.root.dataset.zoomed = range ? 'true' : 'false';
  }
  resetZoom() { this.setZoom(null); }

  onSelect(u) {
    if (u.select.width < 4) return;
    const t0 = u.posToVal(u.select.left, 'x'), t1 = u.posToVal(u.select.left + u.select.width, 'x');
    u.setSelect({ left: 0, width: 0, top: 0, height: 0 }, false);
    if (t1 - t0 > 1e-4) this.setZoom([t0, t1]);
  }

  attachGestures(u) {
    const over = u.over;
    over.addEventListener('wheel', (e) => {
      e.preventDefault();
      const [a, b] = this.xRange();
      const rect = over.getBoundingClientRect();
      const frac = Math.min(1, Math.max(0, (e.clientX - rect.left) / rect.width));
      const at = a + frac * (b - a);
      const k = e.deltaY > 0 ? 1.25 : 0.8;
      const span = Math.max(1e-3, (b - a) * k);
      this.setZoom([at - frac * span, at + (1 - frac) * span]);
    }, { passive: false });
    over.addEventListener('dblclick', () => this.resetZoom());
    // shift-drag pans: uPlot's own drag selects (zooms), so the shift gesture is taken first.
    let pan = null;
    over.addEventListener('mousedown', (e) => {
      if (!e.shiftKey) return;
      e.stopPropagation(); e.preventDefault();
      pan = { x: e.clientX, range: this.xRange(), w: over.getBoundingClientRect().width };
    }, true);
    window.addEventListener('mousemove', (e) => {
      if (!pan) return;
      const dt = ((e.clientX - pan.x) / pan.w) * (pan.range[1] - pan.range[0]);
      this.setZoom([pan.range[0] - dt, pan.range[1] - dt]);
    });
    window.addEventListener('mouseup', () => { pan = null; });
    // Keyboard, on a focused panel: + / − zoom around the middle, ← / → pan, 0 resets.
    const fig = over.closest('figure');
    fig.tabIndex = 0;
    fig.setAttribute('aria-label', `${fig.querySelector('b')?.textContent ?? 'plot'}: + and − zoom, arrows pan, 0 resets`);
    fig.addEventListener('keydown', (e) => {
      const [a, b] = this.xRange(), span = b - a, mid = (a + b) / 2;
      const k = { '+': 0.8, '=': 0.8, '-': 1.25 }[e.key];
      if (k) this.setZoom([mid - (span * k) / 2, mid + (span * k) / 2]);
      else if (e.key === 'ArrowLeft' || e.key === 'ArrowRight') {
        const d = (e.key === 'ArrowLeft' ? -0.2 : 0.2) * span;
        this.setZoom([a + d, b + d]);
      } else if (e.key === '0') this.resetZoom();
      else return;
      e.preventDefault();
    });
  }

  // The read-out follows the cursor's time, looked up in the newest columns: live, the panels
  // are repainted at different moments, so an index into one panel's data is not one into cols.
  onCursor(u) {
    const i = u.cursor.idx;
    this.cursorT = i === null || i === undefined ? null : u.data[0][i];
    onFrame('plot-readout', () => this.renderReadout(this.cursorT === null ? this.cols[0].length - 1 : indexAt(this.cols[0], this.cursorT)));
  }

  // The table is built once; each update rewrites only the cells whose text changed.
  renderReadout(i) {
    const c = this.cols;
    if (!this.cells) {
      this.cells = [];
      const row = (label, swatch) => {
        const td = el('td', { class: 'num', text: '–' });
        this.readout.append(el('tr', {}, el('th', { scope: 'row' }, swatch, label), td));
        this.cells.push(td);
      };
      row('t');
      for (const { def } of this.panels) for (const s of def.series) row(s.label, el('i', { class: 'sw', style: `border-color:${s.color}` }));
      row('phase');
    }
    const has = i !== null && i !== undefined && i >= 0 && i < (c[0]?.length ?? 0);
    const texts = [has ? `${fmt(c[0][i], 5)} s` : '–'];
    for (const { def, idx } of this.panels) {
      def.series.forEach((s, k) => {
        const v = has ? c[idx[k]]?.[i] : null;
        texts.push(v === null || v === undefined ? '–' : `${fmt(v, 4)}${def.unit !== '–' ? ' ' + def.unit : ''}`);
      });
    }
    texts.push((has ? this.phaseAt(c[0][i]) : null) ?? '–');
    texts.forEach((t, k) => setText(this.cells[k], t));
  }

  phaseAt(t) {
    for (const p of this.phases) if (t >= p.t0 && t < p.t1) return p.name;
    return null;
  }

  // Phase bands behind the traces, with the phase name in the top lane of the panel. The
  // text boxes drawn in a redraw are kept (u.labels) so the limit labels drawn after the
  // traces avoid them (at 1920×1080 "torque limit … ↑" was drawn over "coast").
  drawBands(u) {
    u.labels = [];
    if (!this.phases.length) return;
    const { ctx, bbox } = u;
    const dpr = devicePixelRatio, h = LANE * dpr;
    ctx.save();
    ctx.font = `${Math.round(10 * dpr)}px system-ui`;
    ctx.textBaseline = 'top'; ctx.textAlign = 'left';
    this.phases.forEach((p, k) => {
      const x0 = Math.max(bbox.left, u.valToPos(p.t0, 'x', true));
      const x1 = Math.min(bbox.left + bbox.width, u.valToPos(p.t1, 'x', true));
      if (!(x1 > x0)) return;
      ctx.fillStyle = BAND_COLORS[k % BAND_COLORS.length];
      ctx.fillRect(x0, bbox.top, x1 - x0, bbox.height);
      // The name only where it fits inside its band (a narrow band's name ran into the next one).
      const box = { x: x0 + 3 * dpr, y: bbox.top + 2 * dpr, w: textWidth(ctx, p.name), h };
      if (box.x + box.w > x1 - 2 * dpr || u.labels.some((b) => overlaps(b, box))) return;
      halo(ctx, box);
      ctx.fillStyle = '#5c6370';
      ctx.fillText(p.name, box.x, box.y);
      u.labels.push(box);
    });
    ctx.restore();
  }

  // Event markers (phase changes, alarms, run end) and the limit lines over the traces. A
  // limit's label goes right-aligned above its line, else below it, else in the first free
  // lane under the phase names; one whose limit is off scale says where it is (↑) in those
  // lanes rather than squash the traces. No label is drawn over another or over a phase name.
  drawOverlay(u, def) {
    const { ctx, bbox } = u;
    const dpr = devicePixelRatio, h = LANE * dpr;
    const boxes = u.labels ?? [];
    ctx.save();
    ctx.beginPath(); ctx.rect(bbox.left, bbox.top, bbox.width, bbox.height); ctx.clip();
    ctx.font = `${Math.round(10 * dpr)}px system-ui`;
    // uPlot leaves the context right- or centre-aligned after its axes: the labels below are
    // placed by their top-left corner (they were drawn a label's width left of the plot's edge).
    ctx.textAlign = 'left'; ctx.textBaseline = 'top';
    const ymin = u.scales.y.min, ymax = u.scales.y.max;
    const right = bbox.left + bbox.width - 4 * dpr;
    for (const L of this.limits[def.id] ?? []) {
      const inRange = L.v >= ymin && L.v <= ymax;
      ctx.strokeStyle = LIMIT_COLORS[L.level];
      ctx.fillStyle = LIMIT_COLORS[L.level];
      ctx.lineWidth = 1.5 * dpr;
      ctx.setLineDash([4 * dpr, 3 * dpr]);
      let text = null, wish = [];
      if (inRange) {
        const y = u.valToPos(L.v, 'y', true);
        ctx.beginPath(); ctx.moveTo(bbox.left, y); ctx.lineTo(bbox.left + bbox.width, y); ctx.stroke();
        text = L.label;
        wish = [y - h - 1 * dpr, y + 2 * dpr];
      } else if (L.label && L.v > ymax) {
        text = `${L.label} ↑`;
      }
      if (!text) continue;
      const w = textWidth(ctx, text);
      const box = placeLabel(boxes, { x: right - w, w, h }, wish, bbox, h);
      if (!box) continue;   // no free lane left in a very small panel: nothing rather than an overlap
      halo(ctx, box);
      ctx.fillStyle = LIMIT_COLORS[L.level];
      ctx.fillText(text, box.x, box.y);
      boxes.push(box);
    }
    ctx.setLineDash([]);
    for (const m of this.markers) {
      const x = u.valToPos(m.t, 'x', true);
      if (x < bbox.left || x > bbox.left + bbox.width) continue;
      ctx.strokeStyle = m.kind === 'alarm' ? LIMIT_COLORS.red : '#343a40';
      ctx.lineWidth = (m.kind === 'alarm' ? 2 : 1) * dpr;
      ctx.beginPath(); ctx.moveTo(x, bbox.top); ctx.lineTo(x, bbox.top + bbox.height); ctx.stroke();
    }
    ctx.restore();
    u.labels = boxes;
  }

  // For the tests and devtools: what is drawn, per panel.
  summary() {
    return this.panels.map(({ def, u }) => ({ id: def.id, points: u.data[0].length, x: [u.scales.x.min, u.scales.x.max],
      series: u.series.slice(1).map((s) => s.label) }));
  }
}

const LANE = 12;   // height of a label lane [CSS px]

// Label widths, measured once per font and text (each panel measured every label on every repaint).
const widths = new Map();
function textWidth(ctx, text) {
  const key = `${ctx.font}|${text}`;
  let w = widths.get(key);
  if (w === undefined) { w = ctx.measureText(text).width; if (widths.size > 500) widths.clear(); widths.set(key, w); }
  return w;
}

// A pale box behind a label, so that it reads over a trace or a grid line under it.
function halo(ctx, b) {
  const fill = ctx.fillStyle;
  ctx.fillStyle = 'rgba(255,255,255,0.8)';
  ctx.fillRect(b.x - 2, b.y, b.w + 4, b.h);
  ctx.fillStyle = fill;
}

const overlaps = (a, b) => a.x < b.x + b.w && b.x < a.x + a.w && a.y < b.y + b.h && b.y < a.y + a.h;

// The first of the wished tops `ys` where a label of size {w, h} at x fits inside bbox without
// touching the boxes already drawn, else the first free lane from the top down; null if none.
export function placeLabel(boxes, { x, w, h }, ys, bbox, lane) {
  const fits = (y) => {
    const b = { x, y, w, h };
    return y >= bbox.top && y + h <= bbox.top + bbox.height && !boxes.some((o) => overlaps(o, b)) ? b : null;
  };
  for (const y of ys) { const b = fits(y); if (b) return b; }
  for (let y = bbox.top + 2; y + h <= bbox.top + bbox.height; y += lane) { const b = fits(y); if (b) return b; }
  return null;
}

// Index of the point of the sorted array `ts` nearest to t.
function indexAt(ts, t) {
  let lo = 0, hi = ts.length - 1;
  if (hi < 0) return -1;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (ts[mid] < t) lo = mid + 1; else hi = mid; }
  return lo > 0 && Math.abs(ts[lo - 1] - t) <= Math.abs(ts[lo] - t) ? lo - 1 : lo;
}

// y range of a panel: the data's, padded, and never narrower than the panel's minSpan (a
// constant signal would otherwise be drawn over 1e-6 of its unit, noise as a full-height wall).
function yRange(lo, hi, minSpan = 0) {
  if (lo === null || hi === null || !Number.isFinite(lo) || !Number.isFinite(hi)) return [0, 1];
  if (hi - lo < minSpan) { const mid = (lo + hi) / 2; lo = mid - minSpan / 2; hi = mid + minSpan / 2; }
  return uPlot.rangeNum(lo, hi, 0.1, true);
}

// Tick labels with as many decimals as it takes for neighbours to differ (uPlot's defaults
// printed "0.429 0.429" at small spans) and never "-0".
export function tickLabels(splits, incr) {
  let d = Number.isFinite(incr) && incr > 0 ? Math.max(0, Math.min(10, -Math.floor(Math.log10(incr) + 1e-9))) : 0;
  const fmt1 = (v, k) => {
    const x = Math.abs(v) < (incr || 1) * 1e-9 ? 0 : v;
    const t = x.toFixed(k);
    return Number(t) === 0 ? t.replace(/^-/, '') : t;
  };
  for (;; d++) {
    const out = splits.map((v) => fmt1(v, d));
    if (d >= 10 || new Set(out).size === out.length) return out;
  }
}

// Phase bands of a sequence: each step that names a metrics phase starts it; it lasts until the
// next one or the end of the sequence.
export function phasesOf(sequence) {
  const steps = (sequence?.steps ?? []).filter((s) => s.phase).sort((a, b) => a.at_s - b.at_s);
  const end = sequence?.duration_s ?? (steps.length ? steps[steps.length - 1].at_s + 10 : 0);
  return steps.map((s, i) => ({ name: s.phase, t0: s.at_s, t1: i + 1 < steps.length ? steps[i + 1].at_s : end }));
}
export { setText };
