// Bounded column store of live points (two per min/max bucket) and the min/max decimation that
// keeps drawing cost independent of the window length.

export class Ring {
  constructor(names, cap) {
    this.names = names; this.cap = cap;
    this.cols = Object.fromEntries(names.map((n) => [n, new Float64Array(cap)]));
    this.start = 0; this.len = 0;
  }
  clear() { this.start = 0; this.len = 0; }
  push(row) {            // row: {name: value}
    const i = (this.start + this.len) % this.cap;
    for (const n of this.names) this.cols[n][i] = row[n] ?? NaN;
    if (this.len < this.cap) this.len++; else this.start = (this.start + 1) % this.cap;
  }
  // The column store of each name (undefined for a name it does not keep).
  colsOf(names) { return names.map((n) => this.cols[n]); }
  // Appends point b of a column-major batch (src[c][b] is channel c, the order of `cols`) at
  // time t, without building an object per point (the server's layout, server/http/hub.h).
  pushColumn(cols, src, b, t) {
    const i = (this.start + this.len) % this.cap;
    for (let c = 0; c < cols.length; c++) {
      const col = cols[c];
      if (!col) continue;
      const v = src[c]?.[b];
      col[i] = v === null || v === undefined ? NaN : v;
    }
    this.cols.t[i] = t;
    if (this.len < this.cap) this.len++; else this.start = (this.start + 1) % this.cap;
  }
  // Indices [lo, end) of the points with t0 <= t <= t1 (binary search on the monotonic t column).
  range(t0, t1 = Infinity) {
    const tcol = this.cols.t;
    const at = (k) => tcol[(this.start + k) % this.cap];
    let lo = 0, hi = this.len;
    while (lo < hi) { const mid = (lo + hi) >> 1; if (at(mid) < t0) lo = mid + 1; else hi = mid; }
    let end = this.len;
    if (Number.isFinite(t1)) {
      let a = lo, b = this.len;
      while (a < b) { const mid = (a + b) >> 1; if (at(mid) <= t1) a = mid + 1; else b = mid; }
      end = a;
    }
    return [lo, end];
  }
  // The points of [t0, t1] as plot columns (names[0] = 't'), reduced to two per time bucket
  // of width (t1 - t0) / groups when there are more than 2·groups: each bucket's minimum at
  // its first t and maximum at its last t, per channel, so peaks survive. Buckets sit on
  // multiples of their width, not on t0: a sliding window keeps the same envelope while it
  // scrolls (buckets anchored at t0 re-split the data on every redraw and the traces
  // shimmered). One pass over the typed columns, no per-point arrays; null for a bucket with
  // no finite value (uPlot draws a gap).
  decimated(names, t0, t1, groups) {
    const [lo, end] = this.range(t0, t1);
    const nc = names.length, cols = this.colsOf(names), tc = this.cols.t;
    const out = names.map(() => []);
    const idx = (k) => (this.start + k) % this.cap;
    const fin = (v) => (Number.isFinite(v) ? v : null);
    if (end - lo <= 2 * groups) {
      for (let k = lo; k < end; k++) {
        const i = idx(k);
        for (let c = 0; c < nc; c++) out[c].push(cols[c] ? fin(cols[c][i]) : null);
      }
      return out;
    }
    const w = (t1 - t0) / groups;
    const mn = new Float64Array(nc), mx = new Float64Array(nc);
    for (let k = lo; k < end;) {
      const first = tc[idx(k)], g = Math.floor(first / w);
      let last = first;
      mn.fill(Infinity); mx.fill(-Infinity);
      for (; k < end; k++) {
        const i = idx(k), t = tc[i];
        if (Math.floor(t / w) !== g) break;
        last = t;
        for (let c = 1; c < nc; c++) {
          const v = cols[c]?.[i];                  // NaN (missing) fails both comparisons
          if (v < mn[c]) mn[c] = v;
          if (v > mx[c]) mx[c] = v;
        }
      }
      out[0].push(first, last);
      for (let c = 1; c < nc; c++) out[c].push(mn[c] === Infinity ? null : mn[c], mx[c] === -Infinity ? null : mx[c]);
    }
    return out;
  }
  last(name) { return this.len ? this.cols[name][(this.start + this.len - 1) % this.cap] : NaN; }
  // Plain arrays of the points with t0 <= t (<= t1), nulls for NaN (uPlot draws gaps).
  window(names, t0, t1 = Infinity) {
    const [lo, end] = this.range(t0, t1);
    const n = end - lo;
    const out = names.map(() => new Array(n));
    for (let k = 0; k < n; k++) {
      const idx = (this.start + lo + k) % this.cap;
      for (let j = 0; j < names.length; j++) {
        const v = this.cols[names[j]]?.[idx];
        out[j][k] = Number.isFinite(v) ? v : null;
      }
    }
    return out;
  }
}

// Reduces columns (cols[0] = t) to about `maxPoints` points, keeping each group's min (at its
// first t) and max (at its last t), so peaks survive: about two points per pixel column is all
// a plot can show.
export function decimate(cols, maxPoints) {
  const n = cols[0].length;
  if (n <= maxPoints) return cols;
  const groups = Math.max(1, Math.floor(maxPoints / 2));
  const g = Math.ceil(n / groups);
  const out = cols.map(() => []);
  for (let s = 0; s < n; s += g) {
    const e = Math.min(n, s + g);
    out[0].push(cols[0][s], cols[0][e - 1]);
    for (let j = 1; j < cols.length; j++) {
      const c = cols[j];
      let lo = null, hi = null;
      for (let i = s; i < e; i++) {
        const v = c[i];
        if (v === null) continue;
        if (lo === null || v < lo) lo = v;
        if (hi === null || v > hi) hi = v;
      }
      out[j].push(lo, hi);
    }
  }
  return out;
}

// Server buckets (GET /runs/{id}/samples?points=N, db/buckets.h) as plot columns: each bucket
// becomes two points, (t_first, min) and (t_last, max), which draws the envelope.
export function bucketsToColumns(b, names) {
  const idx = Object.fromEntries(b.channels.map((c, i) => [c.name, i]));
  const k = b.n.length;
  const out = names.map(() => new Array(b.full ? k : 2 * k));
  for (let j = 0; j < names.length; j++) {
    const c = idx[names[j]];
    const mn = c === undefined ? null : b.min[c], mx = c === undefined ? null : b.max[c];
    for (let i = 0; i < k; i++) {
      if (b.full) out[j][i] = mn ? mn[i] : null;
      else { out[j][2 * i] = mn ? mn[i] : null; out[j][2 * i + 1] = mx ? mx[i] : null; }
    }
  }
  return out;
}
