// μ–slip view: the trajectory (μ̂ as orange dots, μ true as green rings, so neither hides the
// other; the last second drawn larger and opaque) over the adhesion curve(s) in force: the
// blend at the current wetness solid, the pure dry and wet curves dashed, the peak marked.
import { curveFn, curvesAt, sampleCurve } from './adhesion.js';

export class MuSlipPlot {
  constructor(canvas) {
    this.canvas = canvas;
    this.sequence = null;  // sequence JSON (its adhesion curves)
    this.identified = [];   // curves identified from a stored run: [{phase, model, v_peak, mu_peak, slip_range}]
    this.drawn = { curves: [], points: 0, peak: null };
  }
  setSequence(seq) { this.sequence = seq ?? null; }
  // GET /runs/{id} "identifications" ({phase: {model, mu_peak, v_peak, slip_range, …}}, or an
  // {phase, error} where a fit failed): drawn over the sequence's curves in their own colours.
  setIdentified(ids) {
    this.identified = Object.entries(ids ?? {}).map(([phase, x]) => ({ phase, ...x }))
      .filter((x) => x.model && curveFn(x.model));
  }
  // Setting a canvas's size clears it, even to the same size: only on a real change, and
  // redrawn at once from the last data (no blank frame while the layout settles).
  resize(w, h) {
    if (this.canvas.width === w && this.canvas.height === h) return;
    this.canvas.width = w; this.canvas.height = h;
    if (this.lastCols) this.draw(this.lastCols);
  }

  // cols: {t, v_slip, mu_hat, mu_true, wetness, mu_peak, v_peak} arrays (null = missing).
  draw(cols) {
    this.lastCols = cols;
    const c = this.canvas, g = c.getContext('2d');
    const W = c.width, H = c.height, L = 46, B = 34, R = 10, T = 10;
    g.clearRect(0, 0, W, H);
    const n = cols.t.length;
    const tNow = n ? cols.t[n - 1] : 0;
    let xmax = 0.6;
    for (const v of cols.v_slip) if (v !== null && v > xmax) xmax = v;
    xmax = Math.min(3.2, Math.ceil(xmax * 4) / 4);
    const ymax = 0.8;
    const X = (v) => L + (v / xmax) * (W - L - R), Y = (m) => H - B - (Math.max(-0.05, m) / ymax) * (H - B - T);
    // axes, ticks, labels with units
    g.strokeStyle = '#adb5bd'; g.lineWidth = 1; g.fillStyle = '#495057'; g.font = '11px system-ui';
    g.beginPath(); g.moveTo(L, T); g.lineTo(L, H - B); g.lineTo(W - R, H - B); g.stroke();
    for (let k = 0; k <= 4; k++) { const m = (ymax * k) / 4; g.fillText(m.toFixed(1), L - 24, Y(m) + 4); }
    const step = [0.05, 0.1, 0.2, 0.25, 0.5, 1].find((s) => xmax / s <= 6) ?? 1;
    for (let v = 0; v <= xmax + 1e-9; v += step) { const txt = v.toFixed(step < 0.1 ? 2 : step < 1 ? (step === 0.25 ? 2 : 1) : 0); g.fillText(txt, Math.min(X(v) - 10, W - g.measureText(txt).width - 1), H - B + 14); }
    g.fillText('slip velocity v_slip [m/s]', (W - L) / 2, H - 4);
    g.save(); g.translate(12, (H - B) / 2 + 30); g.rotate(-Math.PI / 2); g.fillText('adhesion μ [–]', 0, 0); g.restore();

    // curves in force
    const curves = [];
    const wet = lastFinite(cols.wetness) ?? 0;
    const src = curvesAt(this.sequence, tNow);
    const fd = curveFn(src.dry), fw = curveFn(src.wet);
    // A curve's path is rebuilt only when what it depends on changes (the models, the plot's
    // size and x range, the wetness to 0.01): sampling three curves on every redraw was about
    // half of this view's cost.
    const key = [W, H, xmax, wet.toFixed(2)].join('|');
    const cache = this.curveCache ?? (this.curveCache = new Map());
    if (cache.key !== key) { cache.clear(); cache.key = key; }
    const line = (fn, style, width, dash, name, deps) => {
      let c = cache.get(name);
      if (!c || c.deps.some((d, i) => d !== deps[i])) {
        const s = sampleCurve(fn, xmax);
        const path = new Path2D();
        s.xs.forEach((v, i) => (i ? path.lineTo(X(v), Y(s.ys[i])) : path.moveTo(X(v), Y(s.ys[i]))));
        c = { deps, path, points: s.xs.length, peak: s.peak };
        cache.set(name, c);
      }
      g.strokeStyle = style; g.lineWidth = width; g.setLineDash(dash);
      g.stroke(c.path); g.setLineDash([]);
      curves.push({ name, points: c.points, peak: c.peak, color: style, width, dash });
      return c;
    };
    let inForce = null;
    if (fd) line(fd, '#868e96', 1, [4, 3], 'dry', [src.dry]);
    if (fw) line(fw, '#74c0fc', 1, [4, 3], 'wet', [src.wet]);
    if (fd && fw) inForce = line((v) => (1 - wet) * fd(v) + wet * fw(v), '#343a40', 2, [], `in force (wetness ${wet.toFixed(2)})`, [src.dry, src.wet]);
    else if (fd) inForce = curves[0] && { peak: curves[0].peak };
    // Identified curves: violet, dash-dot, each with its peak as an open circle; their peaks
    // are listed under the legend (beside the peaks, close curves' labels overlapped).
    const fits = [];
    this.identified.forEach((x, k) => {
      const color = IDENT_COLORS[k % IDENT_COLORS.length];
      const c = line(curveFn(x.model), color, 2, [7, 3, 2, 3], `identified ${x.phase}`, [x.model]);
      const pv = x.v_peak ?? c.peak.v, pm = x.mu_peak ?? c.peak.mu;
      g.strokeStyle = color; g.lineWidth = 1.5;
      g.beginPath(); g.arc(X(pv), Y(pm), 5, 0, 2 * Math.PI); g.stroke();
      curves[curves.length - 1].fitted_peak = { v: pv, mu: pm };
      fits.push({ color, text: `${x.phase} fit: μ ${pm.toFixed(3)} at ${pv.toFixed(2)} m/s` });
    });

    // trajectory: older points faint, the last second emphasised
    // A point whose pixel already holds one of the same style is counted, not drawn again: at
    // an operating point hundreds of them coincide, and each costs path building and raster.
    let count = 0;
    const cells = this.cells?.length === W * H ? this.cells : (this.cells = new Uint8Array(W * H));
    cells.fill(0);
    const pts = (ys, bit, draw) => {
      for (let i = 0; i < n; i++) {
        const x = cols.v_slip[i], y = ys[i];
        if (x === null || y === null || x < 0) continue;
        count++;
        const recent = tNow - cols.t[i] < 1.0;
        const px = X(x), py = Y(y);
        const cell = Math.min(H - 1, Math.max(0, py | 0)) * W + Math.min(W - 1, Math.max(0, px | 0));
        const b = recent ? bit << 1 : bit;
        if (cells[cell] & b) continue;
        cells[cell] |= b;
        draw(px, py, recent);
      }
    };
    // One path per style (old / recent), stroked or filled once: a canvas call per point
    // was most of this view's cost.
    const paths = { told: new Path2D(), tnew: new Path2D(), hold: new Path2D(), hnew: new Path2D() };
    pts(cols.mu_true, 1, (x, y, r) => {
      const p = r ? paths.tnew : paths.told, rad = r ? 3.5 : 2.5;
      p.moveTo(x + rad, y); p.arc(x, y, rad, 0, 2 * Math.PI);
    });
    pts(cols.mu_hat, 4, (x, y, r) => {
      const s = r ? 3 : 1.6; (r ? paths.hnew : paths.hold).rect(x - s / 2, y - s / 2, s, s);
    });
    g.lineWidth = 1;
    g.strokeStyle = 'rgba(43,138,62,0.35)'; g.stroke(paths.told);
    g.fillStyle = 'rgba(217,72,15,0.35)'; g.fill(paths.hold);
    g.strokeStyle = 'rgba(43,138,62,1)'; g.stroke(paths.tnew);
    g.fillStyle = 'rgba(217,72,15,1)'; g.fill(paths.hnew);

    // legend (and the fitted peaks under it) on a pale box, so it reads over curves and points
    g.font = '11px system-ui';
    const lx = W - R - 150;
    const legend = { x: (this.identified.length ? lx - 44 : lx - 8), y: T, w: 0, h: this.identified.length ? 62 + 13 * fits.length : 46 };
    legend.w = W - R - legend.x;
    g.fillStyle = 'rgba(255,255,255,0.8)'; g.fillRect(legend.x, legend.y, legend.w, legend.h);
    g.fillStyle = 'rgba(217,72,15,1)'; g.fillRect(lx, T + 4, 6, 6); g.fillStyle = '#495057'; g.fillText('μ̂ estimate', lx + 10, T + 11);
    g.strokeStyle = 'rgba(43,138,62,1)'; g.beginPath(); g.arc(lx + 3, T + 22, 3.5, 0, 2 * Math.PI); g.stroke(); g.fillText('μ true', lx + 10, T + 26);
    g.strokeStyle = '#343a40'; g.lineWidth = 2; g.beginPath(); g.moveTo(lx - 2, T + 37); g.lineTo(lx + 8, T + 37); g.stroke();
    g.fillText('curve in force', lx + 10, T + 41);
    if (this.identified.length) {
      g.strokeStyle = IDENT_COLORS[0]; g.lineWidth = 2; g.setLineDash([7, 3, 2, 3]);
      g.beginPath(); g.moveTo(lx - 6, T + 52); g.lineTo(lx + 8, T + 52); g.stroke(); g.setLineDash([]);
      g.fillStyle = '#495057'; g.fillText('identified (stored fit)', lx + 10, T + 56);
      fits.forEach((f, k) => { g.fillStyle = f.color; g.fillText(f.text, lx - 40, T + 71 + 13 * k); });
    }

    // peak: the rig's truth when it reports it, else the drawn curve's; its label right of it,
    // else under it, else left of it: wherever it does not run into the legend
    const vp = lastFinite(cols.v_peak), mp = lastFinite(cols.mu_peak);
    const peak = vp !== null && mp !== null ? { v: vp, mu: mp } : inForce?.peak ?? null;
    if (peak) {
      const px = X(peak.v), py = Y(peak.mu);
      g.fillStyle = '#343a40';
      g.beginPath(); g.moveTo(px, py - 6); g.lineTo(px + 5, py); g.lineTo(px, py + 6); g.lineTo(px - 5, py); g.closePath(); g.fill();
      const text = `peak μ ${peak.mu.toFixed(3)} at ${peak.v.toFixed(2)} m/s`;
      const w = g.measureText(text).width, h = 13;
      const at = [[Math.min(px + 8, W - R - w), py - 8], [Math.min(px + 8, W - R - w), py + 20], [Math.max(L + 2, px - 8 - w), py - 8]]
        .map(([x, y]) => ({ x, y: y - 10, w, h })).find((b) => !overlaps(b, legend) && b.y >= 0 && b.y + h <= H - B) ?? null;
      if (at) {
        g.fillStyle = 'rgba(255,255,255,0.8)'; g.fillRect(at.x - 2, at.y, at.w + 4, at.h);
        g.fillStyle = '#343a40'; g.fillText(text, at.x, at.y + 10);
      }
    }
    this.drawn = { curves, points: count, peak };
    if (this.canvas.dataset) this.canvas.dataset.curves = String(curves.length);   // none on an OffscreenCanvas
  }
}

const IDENT_COLORS = ['#9c36b5', '#5f3dc4', '#c2255c'];

const overlaps = (a, b) => a.x < b.x + b.w && b.x < a.x + a.w && a.y < b.y + b.h && b.y < a.y + a.h;

function lastFinite(a) {
  if (!a) return null;
  for (let i = a.length - 1; i >= 0; i--) if (a[i] !== null && Number.isFinite(a[i])) return a[i];
  return null;
}
