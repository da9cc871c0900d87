// Live stream client: the WebSocket /api/v1/live?format=binary (server/http/hub.h): samples
// come as binary Float32 frames (no JSON parse of ~20 kB per message), hello and events as
// JSON text. Keeps a bounded ring of
// points per channel for the current run, says at once when the link drops (onclose), and
// reconnects within a second. No DOM here: the app subscribes to its events
// ('live:hello', 'live:samples', 'live:event', 'live:link', 'live:dropped', 'live:run').
import { API, emit, listOf } from './util.js';
import { Ring } from './ring.js';

const CAPACITY = 24000; // points kept (2 per bucket); at 50 msg/s of ~20 buckets that is > 80 s
const BIN_MAGIC = 0x314C424D; // "MBL1", the first u32 of a binary samples frame
const BIN_HEADER = 56;        // [bytes] before its f32 arrays
const isColumn = (x) => Array.isArray(x) || ArrayBuffer.isView(x);

export const live = {
  ws: null, hello: null, channels: [], ring: null, samples: 0, dropped: 0, droppedBase: 0,
  runId: null, plots: [], rateWin: [], lastT: -Infinity, link: 'connecting', retryMs: 500,
  drawHz: 10,   // live plot redraws per second at most (livepanel.js)

  expectRun(id) { if (id !== undefined && id !== null && id !== this.runId) this.resetRun(id); },
  resetRun(id) {
    this.runId = id ?? null;
    this.ring?.clear();
    this.samples = 0; this.lastT = -Infinity; this.rateWin = [];
    emit('live:run', this.runId);
  },

  connect() {
    const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}${API}/live?format=binary`;
    let ws;
    try { ws = new WebSocket(url); } catch { setTimeout(() => this.connect(), this.retryMs); return; }
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    ws.onopen = () => { this.wasOpen = true; this.setLink('up'); };
    ws.onmessage = (m) => this.onMessage(m.data);
    ws.onclose = () => {
      if (this.ws !== ws) return;
      this.setLink('down');
      this.wasOpen = false;
      // Retry quickly: an operator needs the console back as soon as the server is.
      setTimeout(() => this.connect(), this.retryMs);
    };
    ws.onerror = () => { /* onclose follows and reconnects */ };
  },
  setLink(s) {
    if (this.link === s) return;
    this.link = s;
    emit('live:link', s);
  },

  onMessage(data) {
    if (data instanceof ArrayBuffer) { this.onBinary(data); return; }
    let msg;
    try { msg = JSON.parse(data); } catch { return; }
    switch (msg.type) {
      case 'hello': this.onHello(msg); break;
      case 'samples': this.onSamples(msg); break;
      case 'event': this.onEvent(msg); break;
      case 'dropped': this.noteDropped(msg); break;
      default: break; // unknown types are ignored on purpose (forward compatible)
    }
  },

  onHello(msg) {
    this.hello = msg;
    this.droppedBase = this.dropped;
    this.channels = listOf(msg.channels, 'channels').map((c) => (typeof c === 'string' ? { name: c, unit: '' } : c));
    const names = this.channels.map((c) => c.name);
    if (!names.includes('t')) names.unshift('t');
    this.ring = new Ring(names, CAPACITY);
    // What the server says now replaces whatever this page showed before the link dropped.
    const run = msg.run ?? msg.active_run ?? null;
    const id = run && typeof run === 'object' ? run.id : typeof run === 'number' && run > 0 ? run : null;
    this.resetRun(id);
    emit('live:hello', msg);
  },

  noteDropped(msg) {
    // A samples message carries what this session lost so far (cumulative, from 0 at each
    // connection: droppedBase keeps the earlier sessions' losses); a "dropped" message an increment.
    const total = msg.dropped_total ?? msg.total ?? (msg.type === 'samples' ? msg.dropped : undefined);
    if (typeof total === 'number') this.dropped = this.droppedBase + total;
    else this.dropped += msg.count ?? msg.dropped ?? msg.samples ?? msg.dropped_samples ?? 0;
    emit('live:dropped', this.dropped);
  },

  // Turns a JSON samples message into bucket rows. Accepted layouts (the hello may name one):
  //  {min:[[…per channel…],…], max:[[…]]}     row-major, channel order of the hello
  //  {min:{ch:[…]}, max:{ch:[…]}}              column-major
  //  {buckets:[{min:[…]|{}, max:[…]|{}}…]}
  //  {rows:[[…]]} / {data:[[…]]} / {columns:{ch:[…]}}   undecimated
  bucketsOf(msg) {
    const names = this.channels.map((c) => c.name);
    const asRow = (r) => (Array.isArray(r) ? Object.fromEntries(names.map((n, i) => [n, r[i]])) : r);
    const colsToRows = (c) => {
      const keys = Object.keys(c);
      const n = keys.length ? c[keys[0]].length : 0;
      const rows = [];
      for (let i = 0; i < n; i++) rows.push(Object.fromEntries(keys.map((k) => [k, c[k][i]])));
      return rows;
    };
    const pick = (x) => (x == null ? [] : Array.isArray(x) ? x.map(asRow) : colsToRows(x));
    // server/http/hub.h: {"t":[t_k], "columns":{"min":[[channel c over buckets k]…], "max":…}}
    // with channels in hello order; t_k is the time of bucket k's first sample.
    const cm = msg.columns;
    if (cm && Array.isArray(cm.min) && Array.isArray(cm.min[0])) {
      const mx = Array.isArray(cm.max) ? cm.max : cm.min;
      const k = cm.min[0].length;
      const per = msg.bucket_samples ?? this.hello?.decimation?.bucket_samples ?? 1;
      const out = new Array(k);
      for (let b = 0; b < k; b++) {
        const mn = {}, mxr = {};
        for (let c = 0; c < names.length; c++) {
          mn[names[c]] = cm.min[c]?.[b] ?? null;
          mxr[names[c]] = mx[c]?.[b] ?? null;
        }
        if (Array.isArray(msg.t) && msg.t[b] !== undefined && mn.t === null) mn.t = msg.t[b];
        out[b] = { min: mn, max: mxr, n: per };
      }
      return out;
    }
    const src = msg.data && !Array.isArray(msg.data) && (msg.data.min || msg.data.max) ? msg.data : msg;
    if (src.min || src.max) {
      const mins = pick(src.min), maxs = pick(src.max ?? src.min);
      return mins.map((mn, i) => ({ min: mn, max: maxs[i] ?? mn, n: src.n?.[i] ?? src.count?.[i] }));
    }
    if (Array.isArray(src.buckets)) {
      return src.buckets.map((b) => ({ min: asRow(b.min ?? b), max: asRow(b.max ?? b.min ?? b), n: b.n }));
    }
    const rows = src.rows ?? (Array.isArray(src.data) ? src.data : null);
    if (rows) return rows.map((r) => { const o = asRow(r); return { min: o, max: o, n: 1 }; });
    if (src.columns) return colsToRows(src.columns).map((o) => ({ min: o, max: o, n: 1 }));
    return [];
  },


  // Binary samples frame (the hello's "binary" layout, server/http/hub.h): a 56-byte little-
  // endian header (magic "MBL1", dropped, run, n, bucket_samples, channels: u32; t0: f64;
  // pub_ns oldest/newest: i64; samples_in_batch, 0: u32), then f32 dt[n] (t_k - t0), min[channels][n], max[channels][n].
  // Decoded into the same column-major message as the JSON one, with views, not copies.
  onBinary(buf) {
    if (!this.ring || buf.byteLength < BIN_HEADER) return;
    const dv = new DataView(buf);
    if (dv.getUint32(0, true) !== BIN_MAGIC) return;
    const n = dv.getUint32(12, true), nc = dv.getUint32(20, true);
    if (buf.byteLength < BIN_HEADER + 4 * n * (1 + 2 * nc)) return;
    const f = new Float32Array(buf, BIN_HEADER, n * (1 + 2 * nc));
    const t0 = dv.getFloat64(24, true);
    const t = new Float64Array(n);
    for (let k = 0; k < n; k++) t[k] = t0 + f[k];
    const min = new Array(nc), max = new Array(nc);
    for (let c = 0; c < nc; c++) {
      min[c] = f.subarray(n * (1 + c), n * (2 + c));
      max[c] = f.subarray(n * (1 + nc + c), n * (2 + nc + c));
    }
    // Time at full precision: t0 (f64) plus the f32 offsets; a bucket's last time from its span.
    const ti = this.channels.findIndex((c) => c.name === 't');
    if (ti >= 0 && ti < nc) {
      const t1 = new Float64Array(n);
      for (let k = 0; k < n; k++) t1[k] = t[k] + (max[ti][k] - min[ti][k]);
      min[ti] = t;
      max[ti] = t1;
    }
    this.onSamples({
      type: 'samples', run: dv.getUint32(8, true), dropped: dv.getUint32(4, true), n,
      bucket_samples: dv.getUint32(16, true), samples_in_batch: dv.getUint32(48, true), t, columns: { min, max },
    });
  },
  onSamples(msg) {
    if (!this.ring) return;
    if (msg.run !== undefined && msg.run !== null) this.expectRun(typeof msg.run === 'object' ? msg.run.id : msg.run);
    if (msg.dropped || msg.dropped_total) this.noteDropped(msg);
    const count = msg.samples_in_batch ?? msg.count ?? null;
    let sum = 0;
    const cm = msg.columns;
    if (cm && Array.isArray(cm.min) && isColumn(cm.min[0])) {
      sum = this.pushColumns(msg, cm);
      this.noteBatch(typeof count === 'number' ? count : sum);
      return;
    }
    const buckets = this.bucketsOf(msg);
    for (const b of buckets) {
      const t0 = b.min.t ?? b.max.t, t1 = b.max.t ?? t0;
      if (t0 < this.lastT - 1.0) this.resetRun(this.runId);        // time went back: new run
      this.ring.push({ ...b.min, t: t0 });
      if (b.max !== b.min) this.ring.push({ ...b.max, t: Math.max(t1, t0) });
      this.lastT = Math.max(this.lastT, t1);
      sum += b.n ?? 1;
    }
    this.noteBatch(typeof count === 'number' ? count : sum);
  },
  // The server's layout (server/http/hub.h) straight into the ring's typed columns: the
  // per-point objects of bucketsOf() were most of the stream's script time at 50 messages/s.
  pushColumns(msg, cm) {
    const names = this.channels.map((c) => c.name);
    const mx = Array.isArray(cm.max) ? cm.max : cm.min;
    const cols = this.ring.colsOf(names);
    const ti = names.indexOf('t');
    const k = cm.min[0].length;
    for (let b = 0; b < k; b++) {
      const t0 = (ti >= 0 ? cm.min[ti]?.[b] : null) ?? msg.t?.[b];
      const t1 = Math.max((ti >= 0 ? mx[ti]?.[b] : null) ?? t0, t0);
      if (t0 < this.lastT - 1.0) this.resetRun(this.runId);        // time went back: new run
      this.ring.pushColumn(cols, cm.min, b, t0);
      if (mx !== cm.min) this.ring.pushColumn(cols, mx, b, t1);
      this.lastT = Math.max(this.lastT, t1);
    }
    return k * (msg.bucket_samples ?? this.hello?.decimation?.bucket_samples ?? 1);
  },
  noteBatch(n) {
    this.samples += n;
    this.rateWin.push([performance.now(), this.lastT]);
    if (this.rateWin.length > 200) this.rateWin.splice(0, 100);
    emit('live:samples');
  },

  onEvent(msg) {
    const kind = msg.event ?? msg.kind ?? msg.name ?? 'event';
    const runId = msg.run ?? msg.run_id ?? msg.id;
    if (kind === 'run_start' || kind === 'run_started') this.expectRun(runId);
    emit('live:event', { ...msg, kind, run: runId });
  },
};
