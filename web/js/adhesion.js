// Adhesion curves μ(v_slip) as the sequence describes them (domain.md §2; plant/adhesion.h):
// double exponential, Polach, table. The simulated rig blends the dry and the wet curve with the
// contact wetness s: μ = (1 − s)·μ_dry + s·μ_wet. Odd-symmetric in v_slip.

export function curveFn(m) {
  if (!m || typeof m !== 'object') return null;
  switch (m.model) {
    case 'double_exponential': {
      const { a, b, c } = m;
      return (v) => Math.sign(v) * c * (Math.exp(-a * Math.abs(v)) - Math.exp(-b * Math.abs(v)));
    }
    case 'polach': {
      const { mu0, A, B, kA, kS } = m;
      const Kv = m.Kv ?? 55;
      return (v) => {
        const w = Math.abs(v);
        const muf = mu0 * ((1 - A) * Math.exp(-B * w) + A);
        const e = (Kv * w) / muf;
        return Math.sign(v) * muf * (2 / Math.PI) * ((kA * e) / (1 + (kA * e) ** 2) + Math.atan(kS * e));
      };
    }
    case 'table': {
      // Linear between the points (the rig uses PCHIP; at plot resolution the two agree).
      const pts = (m.points ?? []).map((p) => (Array.isArray(p) ? p : [p.v_slip ?? p.v, p.mu])).sort((x, y) => x[0] - y[0]);
      if (!pts.length) return null;
      return (v) => {
        const w = Math.abs(v);
        if (w <= pts[0][0]) return Math.sign(v) * pts[0][1] * (pts[0][0] > 0 ? w / pts[0][0] : 1);
        for (let i = 1; i < pts.length; i++) {
          if (w <= pts[i][0]) {
            const [x0, y0] = pts[i - 1], [x1, y1] = pts[i];
            return Math.sign(v) * (y0 + ((y1 - y0) * (w - x0)) / (x1 - x0));
          }
        }
        return Math.sign(v) * pts[pts.length - 1][1];
      };
    }
    default: return null;
  }
}

// The dry and wet curves in force at sequence time t (set_adhesion steps replace one of them).
export function curvesAt(sequence, t) {
  const cur = { dry: sequence?.adhesion?.dry ?? null, wet: sequence?.adhesion?.wet ?? null };
  for (const s of [...(sequence?.steps ?? [])].sort((a, b) => a.at_s - b.at_s)) {
    if (s.at_s > t) break;
    if (s.action === 'set_adhesion' && s.model) cur[s.target === 'wet' ? 'wet' : 'dry'] = s.model;
  }
  return cur;
}

// Samples a curve on [0, vmax] (n points) and finds its peak.
export function sampleCurve(fn, vmax, n = 200) {
  const xs = [], ys = [];
  let peak = { v: 0, mu: -Infinity };
  for (let i = 0; i <= n; i++) {
    const v = (vmax * i) / n, mu = fn(v);
    xs.push(v); ys.push(mu);
    if (mu > peak.mu) peak = { v, mu };
  }
  return { xs, ys, peak };
}
