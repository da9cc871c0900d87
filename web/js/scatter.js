// μ–slip view: the trajectory (μ̂ as orange dots, μ true as green rings, so neither hides the
// other; the last second drawn larger and opaque) over the adhesion curve(s) in force: the
// blend at the current wetness solid, the pure dry and wet curves dashed, the peak marked.
import { curveFn, curvesAt, sampleCurve } from './adhesion.js';

export class MuSlipPlot {
  constructor(canvas) {
    this.canvas = canvas;
    this.sequence = null;  // sequence JSON (its adhesion curves)
    this.identified = null; // an identified curve {model…} where one exists
    this.drawn = { curves: [], points: 0, peak: null };
  }
  setSequence(seq) { this.sequence = seq ?? null; }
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
    for (let v = 0; v <= xmax + 1e-9; v += step) g.fillText(v.toFixed(step < 0.1 ? 2 : step < 1 ? (step === 0.25 ? 2 : 1) : 0), X(v) - 10, H - B + 14);
    g.fillText('slip velocity v_slip [m/s]', (W - L) / 2, H - 4);
    g.save(); g.translate(12, (H - B) / 2 + 30); g.rotate(-Math.PI / 2); g.fillText('adhesion μ [–]', 0, 0); g.restore();

    // curves in force
    const curves = [];
    const wet = lastFinite(cols.wetness) ?? 0;
    const src = this.identified ? { dry: this.identified, wet: null } : curvesAt(this.sequence, tNow);
    const fd = curveFn(src.dry), fw = curveFn(src.wet);
    const line = (fn, style, width, dash, name) => {
      const s = sampleCurve(fn, xmax);
      g.strokeStyle = style; g.lineWidth = width; g.setLineDash(dash);
      g.beginPath();
      s.xs.forEach((v, i) => (i ? g.lineTo(X(v), Y(s.ys[i])) : g.moveTo(X(v), Y(s.ys[i]))));
      g.stroke(); g.setLineDash([]);
      curves.push({ name, points: s.xs.length, peak: s.peak });
      return s;
    };
    let inForce = null;
    if (fd) line(fd, '#868e96', 1, [4, 3], this.identified ? 'identified' : 'dry');
    if (fw) line(fw, '#74c0fc', 1, [4, 3], 'wet');
    if (fd && fw) inForce = line((v) => (1 - wet) * fd(v) + wet * fw(v), '#343a40', 2, [], `in force (wetness ${wet.toFixed(2)})`);
    else if (fd) inForce = curves[0] && { peak: curves[0].peak };

    // trajectory: older points faint, the last second emphasised
    let count = 0;
    const pts = (ys, draw) => {
      for (let i = 0; i < n; i++) {
        const x = cols.v_slip[i], y = ys[i];
        if (x === null || y === null || x < 0) continue;
        const recent = tNow - cols.t[i] < 1.0;
        draw(X(x), Y(y), recent);
        count++;
      }
    };
    // One path per style (old / recent), stroked or filled once: a canvas call per point
    // was most of this view's cost.
    const paths = { told: new Path2D(), tnew: new Path2D(), hold: new Path2D(), hnew: new Path2D() };
    pts(cols.mu_true, (x, y, r) => {
      const p = r ? paths.tnew : paths.told, rad = r ? 3.5 : 2.5;
      p.moveTo(x + rad, y); p.arc(x, y, rad, 0, 2 * Math.PI);
    });
    pts(cols.mu_hat, (x, y, r) => {
      const s = r ? 3 : 1.6; (r ? paths.hnew : paths.hold).rect(x - s / 2, y - s / 2, s, s);
    });
    g.lineWidth = 1;
    g.strokeStyle = 'rgba(43,138,62,0.35)'; g.stroke(paths.told);
    g.fillStyle = 'rgba(217,72,15,0.35)'; g.fill(paths.hold);
    g.strokeStyle = 'rgba(43,138,62,1)'; g.stroke(paths.tnew);
    g.fillStyle = 'rgba(217,72,15,1)'; g.fill(paths.hnew);

    // peak: the rig's truth when it reports it, else the drawn curve's
    const vp = lastFinite(cols.v_peak), mp = lastFinite(cols.mu_peak);
    const peak = vp !== null && mp !== null ? { v: vp, mu: mp } : inForce?.peak ?? null;
    if (peak) {
      const px = X(peak.v), py = Y(peak.mu);
      g.fillStyle = '#343a40';
      g.beginPath(); g.moveTo(px, py - 6); g.lineTo(px + 5, py); g.lineTo(px, py + 6); g.lineTo(px - 5, py); g.closePath(); g.fill();
      g.fillText(`peak μ ${peak.mu.toFixed(3)} at ${peak.v.toFixed(2)} m/s`, Math.min(px + 8, W - 170), py - 8);
    }
    // legend
    g.font = '11px system-ui';
    const lx = W - R - 150;
    g.fillStyle = 'rgba(217,72,15,1)'; g.fillRect(lx, T + 4, 6, 6); g.fillStyle = '#495057'; g.fillText('μ̂ estimate', lx + 10, T + 11);
    g.strokeStyle = 'rgba(43,138,62,1)'; g.beginPath(); g.arc(lx + 3, T + 22, 3.5, 0, 2 * Math.PI); g.stroke(); g.fillText('μ true', lx + 10, T + 26);
    g.strokeStyle = '#343a40'; g.lineWidth = 2; g.beginPath(); g.moveTo(lx - 2, T + 37); g.lineTo(lx + 8, T + 37); g.stroke();
    g.fillText('curve in force', lx + 10, T + 41);
    this.drawn = { curves, points: count, peak };
    this.canvas.dataset.curves = String(curves.length);
  }
}

function lastFinite(a) {
  if (!a) return null;
  for (let i = a.length - 1; i >= 0; i--) if (a[i] !== null && Number.isFinite(a[i])) return a[i];
  return null;
}
