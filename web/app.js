// matbench operator console. Plain ES module, no build step: the server serves web/ as its
// root, uPlot comes from web/node_modules (pinned in package.json).
//
// Contract: REST under /api/v1 and the live WebSocket /api/v1/live (issue 4).
import uPlot from '/node_modules/uplot/dist/uPlot.esm.js';

const API = '/api/v1';
const $ = (sel, root = document) => root.querySelector(sel);

// ---------------------------------------------------------------------------------------------
// REST helper: resolves to {status, ok, body} and never throws on HTTP errors (network errors
// come back as status 0 with {error}).
async function api(method, path, body) {
  const init = { method, headers: {} };
  if (body !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = typeof body === 'string' ? body : JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(API + path, init);
  } catch (e) {
    return { status: 0, ok: false, body: { error: `server unreachable (${e.message})` } };
  }
  const text = await res.text();
  let parsed = null;
  try { parsed = text ? JSON.parse(text) : null; } catch { parsed = { error: text }; }
  return { status: res.status, ok: res.ok, body: parsed };
}

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

const fmt = (v, digits = 3) =>
  v === null || v === undefined || (typeof v === 'number' && !Number.isFinite(v))
    ? '–' : typeof v === 'number' ? Number(v.toPrecision(digits)).toString() : String(v);

function showBanner(text, kind = 'error') {
  const b = $('#banner');
  if (!text) { b.hidden = true; return; }
  b.textContent = text;
  b.dataset.kind = kind;
  b.hidden = false;
}

// A list that may come bare or wrapped ({strategies:[…]}, {items:[…]}, …).
function listOf(body, ...keys) {
  if (Array.isArray(body)) return body;
  for (const k of [...keys, 'items', 'data']) if (body && Array.isArray(body[k])) return body[k];
  return [];
}

// ---------------------------------------------------------------------------------------------
// Status header (GET /status every second).
const state = {
  activeRun: null,      // {id, phase, t} from /status
  strategies: [],
  sequences: [],
  lastRunSeen: null,
};

// Searches a nested object for the first numeric value whose key matches re; returns [key, v].
function findNumber(obj, re, depth = 0) {
  if (!obj || typeof obj !== 'object' || depth > 4) return null;
  for (const [k, v] of Object.entries(obj)) if (re.test(k) && typeof v === 'number') return [k, v];
  for (const [k, v] of Object.entries(obj)) {
    if (v && typeof v === 'object') {
      if (re.test(k) && typeof v.p99 === 'number') return [k + '.p99', v.p99];
      const r = findNumber(v, re, depth + 1);
      if (r) return [k + '.' + r[0], r[1]];
    }
  }
  return null;
}
function sumNumbers(obj, re, depth = 0, under = false) {
  let s = 0;
  if (!obj || typeof obj !== 'object' || depth > 4) return 0;
  for (const [k, v] of Object.entries(obj)) {
    const hit = under || re.test(k);
    if (typeof v === 'number' && hit) s += v;
    else if (v && typeof v === 'object') s += sumNumbers(v, re, depth + 1, hit);
  }
  return s;
}
// A duration given under a key that says its unit (…_s, …_ms, …_us, …_ns), shown in µs/ms.
function fmtDuration(key, v) {
  let s = v;
  if (/_ns\b|ns$/.test(key)) s = v * 1e-9;
  else if (/_us\b|us$/.test(key)) s = v * 1e-6;
  else if (/_ms\b|ms$/.test(key)) s = v * 1e-3;
  if (Math.abs(s) < 1e-3) return `${(s * 1e6).toFixed(0)} µs`;
  return `${(s * 1e3).toFixed(2)} ms`;
}

function renderStatus(st) {
  const rig = st.rig ?? {};
  $('#st-rig').textContent = typeof rig === 'string' ? rig : (rig.kind ?? st.rig_kind ?? '–');
  const rstate = (typeof rig === 'object' && rig.state) || st.state || '–';
  $('#st-state').textContent = st.run?.state && st.run.state !== rstate ? `${rstate} · ${st.run.state}` : rstate;
  $('#st-state').dataset.state = rstate;
  const run = st.run ?? null;
  state.activeRun = run;
  $('#st-run').textContent = run ? `#${run.id}` : 'none';
  $('#st-phase').textContent = run ? (run.phase || '–') : '–';
  $('#st-t').textContent = run && typeof run.t === 'number' ? `${run.t.toFixed(1)} s` : '–';
  $('#abort').disabled = !run;
  const timing = st.loop ?? st.timing ?? st;
  const p99 = findNumber(timing, /p99/i) ?? findNumber(timing, /latency|wake/i);
  $('#st-p99').textContent = p99 ? fmtDuration(p99[0], p99[1]) : '–';
  const over = findNumber(timing, /overrun/i);
  const drops = sumNumbers(st.drops ?? st.queue_drops ?? st.queues ?? {}, /drop/i, 0, !!(st.drops || st.queue_drops))
    || sumNumbers(st, /drop/i);
  $('#st-drops').textContent = `${drops}` + (over ? ` · ${over[1]} overruns` : '');
  $('#st-drops').classList.toggle('warn', drops > 0);
  if (state.lastRunSeen && (!run || run.id !== state.lastRunSeen)) loadHistory();
  state.lastRunSeen = run ? run.id : null;
}

let statusTicket = 0;
async function refreshStatus() {
  const ticket = ++statusTicket;
  const r = await api('GET', '/status');
  if (ticket !== statusTicket) return;   // a newer answer is on its way
  if (r.ok && r.body) {
    renderStatus(r.body);
    $('#st-link').dataset.rest = 'up';
  } else {
    $('#st-rig').textContent = 'unreachable';
    $('#st-link').dataset.rest = 'down';
  }
}
async function pollStatus() {
  await refreshStatus();
  setTimeout(pollStatus, 1000);
}

$('#estop').addEventListener('click', async () => {
  const r = await api('POST', '/estop', {});
  showBanner(r.ok ? 'E-STOP sent: torque to zero, wheel drive disabled.'
                  : `E-STOP failed: ${r.body?.error ?? r.status}`, r.ok ? 'warn' : 'error');
});
$('#abort').addEventListener('click', async () => {
  const run = state.activeRun;
  if (!run) return;
  const r = await api('POST', `/runs/${encodeURIComponent(run.id)}/abort`, {});
  showBanner(r.ok ? `Abort requested for run #${run.id}.` : `Abort failed: ${r.body?.error ?? r.status}`,
             r.ok ? 'warn' : 'error');
});

// ---------------------------------------------------------------------------------------------
// Start panel: strategies and their parameter forms, sequences, pace, seed.
function paramSpecs(strategy) {
  return listOf(strategy.params ?? strategy.parameters ?? strategy.schema ?? [], 'params');
}
const specDefault = (p) => p.default ?? p.default_value ?? p.value;

function renderParamForm() {
  const s = state.strategies.find((x) => x.id === $('#strategy').value);
  const box = $('#param-fields');
  box.replaceChildren();
  if (!s) return;
  $('#strategy-desc').textContent = s.description ?? '';
  // The server tags each parameter with its group ("strategy" or "slip" for the slip-control
  // block shared by every strategy); show them under separate headings.
  const GROUP_TITLES = { strategy: `${s.id} parameters`, slip: 'slip controller (all strategies)' };
  const groups = new Map();
  for (const p of paramSpecs(s)) {
    const g = p.group ?? 'strategy';
    if (!groups.has(g)) groups.set(g, []);
    groups.get(g).push(p);
  }
  for (const k of ['slip', 'common', 'slip_params', 'shared']) {
    if (s[k] && !groups.has(k)) groups.set(k, listOf(s[k], 'params'));
  }
  const multi = groups.size > 1;
  for (const [group, specs] of groups) {
    if (multi) box.append(el('h4', { text: GROUP_TITLES[group] ?? group }));
    for (const p of specs) {
      const id = `param-${p.name}`;
      const d = specDefault(p);
      // Arrow-key step: about a hundredth of the range, rounded to a power of ten.
      const span = Number(p.max) - Number(p.min);
      const step = p.step ?? (Number.isFinite(span) && span > 0
        ? Number((10 ** Math.floor(Math.log10(span / 100))).toPrecision(1)) : 'any');
      const input = el('input', {
        id, type: 'number', name: p.name, value: d, step,
        min: p.min, max: p.max, 'data-default': d, 'data-field': `params.${p.name}`,
        title: p.description ?? '', 'aria-describedby': `${id}-range`,
      });
      box.append(el('div', { class: 'param' },
        el('label', { for: id, title: p.description ?? '' }, p.name),
        input,
        el('span', { class: 'unit' }, p.unit && p.unit !== '-' ? p.unit : ''),
        el('span', { class: 'range', id: `${id}-range` },
          `${fmt(p.min, 4)} … ${fmt(p.max, 4)}${p.description ? ' — ' + p.description : ''}`)));
    }
  }
  if (!box.children.length) box.append(el('p', { class: 'hint', text: 'No parameters.' }));
}

async function loadStrategies() {
  const r = await api('GET', '/strategies');
  state.strategies = listOf(r.body, 'strategies');
  const sel = $('#strategy');
  const fsel = $('#f-strategy');
  sel.replaceChildren(...state.strategies.map((s) =>
    el('option', { value: s.id, text: s.title ? `${s.title} (${s.id})` : s.id })));
  fsel.replaceChildren(el('option', { value: '', text: 'all' }),
    ...state.strategies.map((s) => el('option', { value: s.id, text: s.id })));
  if (!r.ok) showBanner(`Could not load strategies: ${r.body?.error ?? r.status}`);
  renderParamForm();
}

const CUSTOM = '__custom__';
async function loadSequences() {
  const r = await api('GET', '/sequences');
  state.sequences = listOf(r.body, 'sequences').map((s) => (typeof s === 'string' ? { name: s } : s));
  const sel = $('#sequence');
  sel.replaceChildren(
    ...state.sequences.map((s) => {
      const id = s.id ?? s.name;
      const dur = s.duration_s ?? s.sequence?.duration_s;
      return el('option', { value: id, text: dur ? `${id} (${dur} s)` : id });
    }),
    el('option', { value: CUSTOM, text: 'Paste JSON…' }));
}

function seqOnChange() {
  $('#seq-custom').hidden = $('#sequence').value !== CUSTOM;
}

function builtinTemplate() {
  const s = state.sequences[0];
  if (!s) return null;
  return s.sequence ?? s.definition ?? (s.steps ? s : null);
}

function clearFieldErrors() {
  for (const e of document.querySelectorAll('[aria-invalid="true"]')) {
    e.removeAttribute('aria-invalid');
  }
}

// Marks the input that the server's {"field"} names: "params.v_slip_ref", "seed", "pace",
// "strategy", "sequence…".
function highlightField(field) {
  if (!field) return null;
  const f = String(field);
  let target = null;
  const pname = f.replace(/^params\./, '').replace(/^strategy\.params\./, '');
  if (f.startsWith('params.') || document.getElementById(`param-${pname}`)) {
    target = document.getElementById(`param-${pname}`);
  }
  if (!target && f.startsWith('sequence')) target = $('#sequence').value === CUSTOM ? $('#seq-json') : $('#sequence');
  if (!target && /^(strategy|pace|seed)$/.test(f)) target = document.getElementById(f);
  if (target) {
    target.setAttribute('aria-invalid', 'true');
    target.focus();
  }
  return target;
}

function parseCustomSequence() {
  try {
    return { value: JSON.parse($('#seq-json').value) };
  } catch (e) {
    return { error: `sequence JSON does not parse: ${e.message}` };
  }
}

$('#seq-load').addEventListener('click', () => {
  const t = builtinTemplate();
  if (t) $('#seq-json').value = JSON.stringify(t, null, 2);
  else $('#seq-result').textContent = 'The server did not send the built-in definitions.';
});
$('#seq-validate').addEventListener('click', async () => {
  clearFieldErrors();
  const out = $('#seq-result');
  const p = parseCustomSequence();
  if (p.error) { out.textContent = p.error; out.dataset.kind = 'error'; return; }
  const r = await api('POST', '/sequences/validate', p.value);
  if (r.ok) {
    const seq = r.body?.sequence ?? {};
    let ph = listOf(r.body?.phases ?? seq.phases ?? []).map((x) => x.name ?? x);
    if (!ph.length && Array.isArray(seq.steps)) {
      ph = seq.steps.filter((st) => st.phase).map((st) => `${st.phase} from ${st.at_s} s`);
    }
    out.textContent = `Valid${seq.duration_s ? `: ${seq.duration_s} s` : ''}.` +
      (ph.length ? ` Phases: ${ph.join(', ')}.` : ' No metrics phase.');
    out.dataset.kind = 'ok';
  } else {
    out.textContent = `${r.body?.error ?? 'invalid'}${r.body?.field ? ` (field ${r.body.field})` : ''}`;
    out.dataset.kind = 'error';
    $('#seq-json').setAttribute('aria-invalid', 'true');
  }
});

function collectRunBody() {
  const params = {};
  for (const input of $('#param-fields').querySelectorAll('input')) {
    if (input.value === '') continue;
    // Send what the operator typed; the server owns the range check (and names the field).
    params[input.name] = Number(input.value);
  }
  let sequence = $('#sequence').value;
  if (sequence === CUSTOM) {
    const p = parseCustomSequence();
    if (p.error) return { error: p.error, field: 'sequence' };
    sequence = p.value;
  }
  const body = { strategy: $('#strategy').value, params, sequence, pace: $('#pace').value };
  const seed = $('#seed').value;
  if (seed !== '') body.seed = Number(seed);
  return { body };
}

$('#start-form').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  clearFieldErrors();
  const out = $('#start-result');
  const c = collectRunBody();
  if (c.error) {
    out.textContent = c.error; out.dataset.kind = 'error'; highlightField(c.field); return;
  }
  $('#start').disabled = true;
  out.textContent = 'Starting…'; out.dataset.kind = '';
  const r = await api('POST', '/runs', c.body);
  $('#start').disabled = false;
  if (r.status === 201 || r.ok) {
    out.textContent = `Run #${r.body?.id} started.`;
    out.dataset.kind = 'ok';
    live.expectRun(r.body?.id);
    loadHistory();
  } else if (r.status === 409) {
    out.textContent = `The rig is busy: ${r.body?.error ?? 'another run holds it'}. Wait for it or abort it.`;
    out.dataset.kind = 'error';
  } else {
    const field = r.body?.field;
    out.textContent = `Not started: ${r.body?.error ?? `HTTP ${r.status}`}${field ? ` [${field}]` : ''}`;
    out.dataset.kind = 'error';
    highlightField(field);
  }
});

$('#strategy').addEventListener('change', renderParamForm);
$('#params-reset').addEventListener('click', () => {
  for (const i of $('#param-fields').querySelectorAll('input')) i.value = i.dataset.default;
  clearFieldErrors();
});
$('#sequence').addEventListener('change', seqOnChange);

// ---------------------------------------------------------------------------------------------
// Live data: a bounded ring of buckets per channel. Each bucket the server sends carries min and
// max (so peaks survive decimation); we store it as two points, (t_min, min) and (t_max, max),
// which draws the envelope.
const PLOTS = [
  { id: 'plot-torque', series: ['torque_ref', 'torque_cmd', 'torque_est'], colors: ['#444', '#d9480f', '#1c7ed6'] },
  { id: 'plot-speed', series: ['v_wheel', 'v_roller'], colors: ['#d9480f', '#1c7ed6'] },
  { id: 'plot-slip', series: ['v_slip_ref', 'v_slip'], colors: ['#444', '#d9480f'] },
  { id: 'plot-mu', series: ['mu_hat', 'mu_true'], colors: ['#d9480f', '#2b8a3e'] },
];
const CAPACITY = 24000; // points kept (2 per bucket); at 50 msg/s of ~20 buckets that is > 80 s

class Ring {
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
  last(name) { return this.len ? this.cols[name][(this.start + this.len - 1) % this.cap] : NaN; }
  // Plain arrays of the points with t >= t0, nulls for NaN (uPlot draws gaps).
  window(names, t0) {
    const tcol = this.cols.t;
    let lo = 0, hi = this.len;                      // binary search on the (monotonic) t column
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (tcol[(this.start + mid) % this.cap] < t0) lo = mid + 1; else hi = mid;
    }
    const n = this.len - lo;
    const out = names.map(() => new Array(n));
    for (let k = 0; k < n; k++) {
      const idx = (this.start + lo + k) % this.cap;
      for (let j = 0; j < names.length; j++) {
        const v = this.cols[names[j]][idx];
        out[j][k] = Number.isFinite(v) ? v : null;
      }
    }
    return out;
  }
}

// Reduces columns (cols[0] = t) to about `maxPoints` points, keeping each group's min (at its
// first t) and max (at its last t), so peaks survive and the drawing cost no longer grows with
// the window length: about two points per pixel column is all a plot can show.
function decimate(cols, maxPoints) {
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

const live = {
  ws: null, hello: null, channels: [], ring: null, samples: 0, dropped: 0, droppedBase: 0, backoff: 500,
  runId: null, plots: [], dirty: false, rateWin: [], lastT: -Infinity,

  expectRun(id) { if (id !== undefined && id !== this.runId) this.resetRun(id); },
  resetRun(id) {
    this.runId = id ?? null;
    this.ring?.clear();
    this.samples = 0; this.lastT = -Infinity;
    $('#live-run').textContent = id !== null && id !== undefined ? `run #${id}` : 'no run';
    $('#sample-count').value = '0';
    this.dirty = true;
  },

  connect() {
    const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}${API}/live`;
    const ws = new WebSocket(url);
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    setLink('connecting');
    ws.onopen = () => { this.backoff = 500; this.wasOpen = true; setLink('up'); };
    ws.onmessage = (m) => this.onMessage(m.data);
    ws.onclose = () => {
      setLink('down');
      if (this.wasOpen) logEvent({ kind: 'link', text: 'live stream lost, reconnecting…' });
      this.wasOpen = false;
      const wait = this.backoff;
      this.backoff = Math.min(this.backoff * 2, 10000);
      setTimeout(() => this.connect(), wait);
    };
    ws.onerror = () => { /* onclose follows and reconnects */ };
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
    this.dirty = true;
    const run = msg.run ?? msg.active_run ?? null;
    if (run && typeof run === 'object' && run.id) this.expectRun(run.id);
    else if (typeof run === 'number' && run > 0) this.expectRun(run);
    logEvent({ kind: 'link', text: `connected to server ${msg.version ?? ''} (session ${msg.session ?? msg.session_id ?? '?'})` });
  },

  noteDropped(msg) {
    // A samples message carries what this session lost so far (cumulative, from 0 at each
    // connection: droppedBase keeps the earlier sessions' losses); a "dropped" message an increment.
    const total = msg.dropped_total ?? msg.total ?? (msg.type === 'samples' ? msg.dropped : undefined);
    if (typeof total === 'number') this.dropped = this.droppedBase + total;
    else {
      const inc = msg.count ?? msg.dropped ?? msg.samples ?? msg.dropped_samples ?? 0;
      this.dropped += inc;
    }
    const d = $('#live-dropped');
    d.hidden = !(this.dropped > 0);
    d.textContent = `dropped ${this.dropped} samples`;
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

  onSamples(msg) {
    if (!this.ring) return;
    if (msg.run !== undefined && msg.run !== null) {
      const id = typeof msg.run === 'object' ? msg.run.id : msg.run;
      this.expectRun(id);
    }
    if (msg.dropped || msg.dropped_total) this.noteDropped(msg);
    const buckets = this.bucketsOf(msg);
    let count = msg.samples_in_batch ?? msg.count ?? null;
    let sum = 0;
    for (const b of buckets) {
      const t0 = b.min.t ?? b.max.t, t1 = b.max.t ?? t0;
      if (t0 < this.lastT - 1.0) this.resetRun(this.runId);        // time went back: new run
      this.ring.push({ ...b.min, t: t0 });
      if (b.max !== b.min) this.ring.push({ ...b.max, t: Math.max(t1, t0) });
      this.lastT = Math.max(this.lastT, t1);
      sum += b.n ?? 1;
    }
    this.samples += typeof count === 'number' ? count : sum;
    $('#sample-count').value = String(this.samples);
    this.rateWin.push([performance.now(), this.lastT]);
    this.dirty = true;
  },

  // Binary frame: little-endian float64, layout described in the hello
  // ({binary:{dtype:"f64", header:"…", fields:["min","max"]}}): header of `header_doubles`
  // values then rows of the hello's channels (for min/max, all min rows then all max rows
  // unless `interleaved`).
  onBinary(buf) {
    const lay = this.hello?.binary ?? this.hello?.frame;
    if (!lay || typeof lay !== 'object') return;   // no layout announced: nothing to decode
    const f32 = /32/.test(lay.dtype ?? lay.type ?? '');
    const bytes = f32 ? 4 : 8;
    const hdrBytes = lay.header_bytes ?? (lay.header_doubles ?? 0) * bytes;
    const dv = new DataView(buf, hdrBytes);
    const nv = Math.floor(dv.byteLength / bytes);
    const vals = new Array(nv);
    for (let i = 0; i < nv; i++) vals[i] = f32 ? dv.getFloat32(i * bytes, true) : dv.getFloat64(i * bytes, true);
    const nc = this.channels.length;
    const mm = (lay.fields ?? ['min', 'max']).length === 2 && !lay.plain;
    const rows = [];
    for (let i = 0; i + nc <= nv; i += nc) rows.push(vals.slice(i, i + nc));
    let msg;
    if (!mm) msg = { rows };
    else if (lay.interleaved) msg = { min: rows.filter((_, i) => i % 2 === 0), max: rows.filter((_, i) => i % 2 === 1) };
    else msg = { min: rows.slice(0, rows.length / 2), max: rows.slice(rows.length / 2) };
    this.onSamples(msg);
  },

  onEvent(msg) {
    const kind = msg.event ?? msg.kind ?? msg.name ?? 'event';
    const runId = msg.run ?? msg.run_id ?? msg.id;
    let text;
    switch (kind) {
      case 'state': text = `state ${msg.from ? msg.from + ' → ' : ''}${msg.state ?? msg.to ?? ''}`; break;
      case 'phase': text = `phase ${msg.phase ?? msg.name ?? ''}`; break;
      case 'alarm': text = `ALARM ${msg.alarm ?? msg.reason ?? ''} ${msg.message ?? ''}`; break;
      case 'run_start': case 'run_started': text = `run #${runId} started`; this.expectRun(runId); break;
      case 'run_end': case 'run_ended':
        text = `run #${runId ?? '?'} ended: ${msg.status ?? msg.state ?? '?'}${msg.reason || msg.alarm ? ` (${msg.reason ?? msg.alarm})` : ''}`;
        $('#live-run').textContent = `run #${runId ?? this.runId} ${msg.status ?? 'ended'}`;
        $('#live-run').dataset.status = msg.status ?? '';
        setTimeout(loadHistory, 200);
        break;
      default: text = `${kind} ${JSON.stringify(msg)}`;
    }
    logEvent({ kind, text, t: msg.t, status: msg.status });
    refreshStatus();   // the header follows state changes at once, not at the next poll
  },
};

function setLink(s) {
  const d = $('#st-link');
  d.dataset.link = s;
  d.textContent = s === 'up' ? 'live' : s === 'down' ? 'reconnecting…' : 'connecting…';
}

function logEvent({ kind, text, t, status }) {
  const list = $('#events');
  const when = new Date().toLocaleTimeString();
  const li = el('li', { class: `ev ev-${kind}`, 'data-kind': kind, 'data-status': status ?? '' },
    el('time', { text: when }), ' ',
    typeof t === 'number' ? el('span', { class: 'ev-t', text: `t=${t.toFixed(2)} s ` }) : null,
    text);
  list.prepend(li);
  while (list.children.length > 200) list.lastChild.remove();
}

function makePlots() {
  for (const p of PLOTS) {
    const box = document.getElementById(p.id);
    const opts = {
      width: 400, height: 200,
      scales: { x: { time: false } },
      legend: { live: true },
      cursor: { drag: { x: false, y: false } },
      axes: [{ label: 't [s]', size: 36 }, { size: 60 }],
      series: [{ label: 't' }, ...p.series.map((name, i) => ({
        label: name, stroke: p.colors[i], width: 1,
        dash: name.endsWith('_ref') ? [6, 3] : undefined, spanGaps: false,
        value: (u, v) => fmt(v, 4),
      }))],
    };
    const u = new uPlot(opts, [[], ...p.series.map(() => [])], box);
    live.plots.push({ def: p, u, box });
  }
  const resize = () => {
    for (const { u, box } of live.plots) {
      const w = Math.max(240, box.clientWidth - 8);
      u.setSize({ width: w, height: Math.round(Math.min(220, Math.max(150, w * 0.45))) });
    }
    const sc = $('#scatter'); const w = Math.max(240, sc.parentElement.clientWidth - 8);
    sc.width = w; sc.height = Math.round(Math.min(220, Math.max(150, w * 0.45)));
    if (live.lastScatter) drawScatter(...live.lastScatter);   // resizing cleared the canvas
    live.dirty = true;
  };
  new ResizeObserver(resize).observe($('.plots'));
  resize();
}

function drawScatter(slip, muHat, muTrue) {
  live.lastScatter = [slip, muHat, muTrue];
  const c = $('#scatter'); const g = c.getContext('2d');
  const W = c.width, H = c.height, L = 40, B = 24, R = 8, T = 8;
  g.clearRect(0, 0, W, H);
  let xmax = 0.5;
  for (const v of slip) if (v !== null && Math.abs(v) > xmax) xmax = Math.abs(v);
  xmax = Math.ceil(xmax * 4) / 4;
  const ymax = 0.8;
  const X = (v) => L + (v / xmax) * (W - L - R), Y = (m) => H - B - (m / ymax) * (H - B - T);
  g.strokeStyle = '#bbb'; g.lineWidth = 1; g.fillStyle = '#555'; g.font = '11px sans-serif';
  g.beginPath(); g.moveTo(L, T); g.lineTo(L, H - B); g.lineTo(W - R, H - B); g.stroke();
  for (let k = 0; k <= 4; k++) {
    const m = (ymax * k) / 4; g.fillText(m.toFixed(1), 8, Y(m) + 4);
    const v = (xmax * k) / 4; g.fillText(v.toFixed(2), X(v) - 10, H - 8);
  }
  g.fillText('v_slip [m/s]', W - 80, H - B - 6);
  const dots = (ys, color) => {
    g.fillStyle = color;
    for (let i = 0; i < slip.length; i++) {
      const x = slip[i], y = ys[i];
      if (x === null || y === null || x < 0) continue;
      g.fillRect(X(x) - 1, Y(y) - 1, 2, 2);
    }
  };
  dots(muTrue, 'rgba(43,138,62,0.5)');
  dots(muHat, 'rgba(217,72,15,0.6)');
}

function renderLive() {
  requestAnimationFrame(renderLive);
  if (!live.dirty || !live.ring || $('#freeze').checked) return;
  const now = performance.now();
  // ≤ 10 redraws/s is plenty for a person; on a slow machine draw less often still, so that
  // drawing never starves the socket (messages would queue in the browser and the plots lag).
  if (now - (live.lastDraw ?? 0) < Math.max(100, 4 * (live.drawCost ?? 0))) return;
  live.lastDraw = now; live.dirty = false;
  const win = Number($('#window').value);
  const tEnd = live.ring.len ? live.lastT : win;
  const t0 = Math.max(0, tEnd - win);
  for (const { def, u } of live.plots) {
    const names = ['t', ...def.series].map((n) => (live.ring.names.includes(n) ? n : null));
    const cols = decimate(live.ring.window(names.map((n) => n ?? 't'), t0), 2 * Math.max(100, u.width));
    for (let j = 1; j < names.length; j++) if (!names[j]) cols[j] = cols[j].map(() => null);
    u.batch(() => {
      u.setData(cols, false);
      u.setScale('x', { min: t0, max: Math.max(t0 + win, tEnd) });
    });
    // While the pointer is not over the plot, the legend shows the newest values.
    if (u.cursor.left < 0 && cols[0].length) u.setLegend({ idx: cols[0].length - 1 }, false);
  }
  if (live.ring.names.includes('v_slip') && live.ring.names.includes('mu_hat')) {
    const muTrue = live.ring.names.includes('mu_true') ? 'mu_true' : 'mu_hat';
    const [s, mh, mt] = live.ring.window(['v_slip', 'mu_hat', muTrue], t0);
    drawScatter(s, mh, mt);
  }
  // uPlot draws in a microtask after setData: measure up to the next task.
  setTimeout(() => { live.drawCost = 0.7 * (live.drawCost ?? 0) + 0.3 * (performance.now() - now); }, 0);
  // Stream rate in simulated seconds per wall second (fast pace runs far above 1).
  const rw = live.rateWin.filter(([w]) => now - w < 2000);
  live.rateWin = rw;
  if (rw.length > 1) {
    const dt = (rw[rw.length - 1][0] - rw[0][0]) / 1000, ds = rw[rw.length - 1][1] - rw[0][1];
    $('#live-rate').textContent = dt > 0 ? `×${(ds / dt).toFixed(1)} real time · t=${live.lastT.toFixed(1)} s` : '–';
  }
}
$('#window').addEventListener('change', () => { live.dirty = true; });
$('#freeze').addEventListener('change', () => { live.dirty = true; });

// ---------------------------------------------------------------------------------------------
// History and details.
const hist = { offset: 0, total: null, rows: [], ticket: 0 };

// μ̂ of a phase from a run summary, whatever shape the metrics take ({dry:{mu_hat}} or
// [{name:"dry", mu_hat}]).
function phaseMu(run, phase) {
  const m = run.metrics ?? run.phases ?? run.summary?.phases;
  if (!m) return run[`mu_${phase}`] ?? run[`mu_hat_${phase}`];
  if (Array.isArray(m)) return m.find((p) => p.name === phase)?.mu_hat;
  return m[phase]?.mu_hat ?? m[phase];
}
const seqName = (r) => (typeof r.sequence === 'string' ? r.sequence : r.sequence?.name ?? r.sequence_name ?? '–');
function fmtDate(v) {
  if (v === undefined || v === null) return '–';
  const d = typeof v === 'number' ? new Date(v < 1e12 ? v * 1000 : v) : new Date(v);
  return Number.isNaN(d.getTime()) ? String(v) : d.toLocaleString();
}

async function loadHistory() {
  const limit = Number($('#f-limit').value);
  const q = new URLSearchParams({ limit, offset: hist.offset });
  if ($('#f-strategy').value) q.set('strategy', $('#f-strategy').value);
  if ($('#f-status').value) q.set('status', $('#f-status').value);
  const ticket = ++hist.ticket;
  const r = await api('GET', `/runs?${q}`);
  if (ticket !== hist.ticket) return;   // a newer request was sent meanwhile: it renders
  const rows = listOf(r.body, 'runs');
  hist.rows = rows;
  hist.total = r.body?.total ?? null;
  const tbody = $('#runs tbody');
  tbody.replaceChildren(...rows.map((run) => el('tr', { 'data-id': run.id, 'data-status': run.status },
    el('td', {}, el('button', { type: 'button', class: 'link', onclick: () => showDetails(run.id),
      'aria-label': `Details of run ${run.id}` }, `#${run.id}`)),
    el('td', { text: fmtDate(run.created ?? run.created_at ?? run.started_at) }),
    el('td', { text: run.strategy ?? '–' }),
    el('td', { text: seqName(run) }),
    el('td', { text: run.pace ?? '–' }),
    el('td', {}, el('span', { class: `badge s-${run.status}`, text: run.status ?? '–' })),
    el('td', { class: 'num', text: fmt(phaseMu(run, 'dry')) }),
    el('td', { class: 'num', text: fmt(phaseMu(run, 'wet')) }),
    el('td', { class: 'acts' },
      el('button', { type: 'button', onclick: () => showDetails(run.id) }, 'Details'),
      el('button', { type: 'button', class: 'danger', onclick: () => deleteRun(run.id),
        disabled: state.activeRun && state.activeRun.id === run.id ? true : undefined,
        'aria-label': `Delete run ${run.id}` }, 'Delete')))));
  if (!rows.length) tbody.append(el('tr', {}, el('td', { colspan: 9, class: 'hint', text: r.ok ? 'No runs.' : `History unavailable: ${r.body?.error ?? r.status}` })));
  const from = rows.length ? hist.offset + 1 : hist.offset;
  $('#page-info').textContent = `${from}–${hist.offset + rows.length}${hist.total !== null ? ` of ${hist.total}` : ''}`;
  $('#prev').disabled = hist.offset === 0;
  $('#next').disabled = hist.total !== null ? hist.offset + rows.length >= hist.total : rows.length < limit;
}

async function deleteRun(id) {
  if (!confirm(`Delete run #${id} and its samples?`)) return;
  const r = await api('DELETE', `/runs/${encodeURIComponent(id)}`);
  if (!r.ok) showBanner(`Delete failed: ${r.body?.error ?? r.status}`);
  if ($('#details').dataset.id === String(id)) $('#details').hidden = true;
  loadHistory();
}

const METRIC_COLS = [
  ['t_start', 't start', 's'], ['t_end', 't end', 's'], ['mu_hat', 'μ̂ steady', ''], ['mu_true', 'μ true', ''],
  ['mu_peak', 'μ peak', ''], ['utilisation', 'utilisation', ''], ['search_time_s', 'search time', 's'],
  ['ripple_pp', 'ripple p-p', ''], ['ripple_std', 'ripple std', ''], ['slip_mean', 'slip mean', 'm/s'],
  ['slip_max', 'slip max', 'm/s'], ['slip_peak', 'slip at peak', 'm/s'], ['slip_error', 'slip error', 'm/s'],
  ['tracking', 'tracking', ''], ['recovery_s', 'recovery', 's'],
];

async function showDetails(id) {
  const r = await api('GET', `/runs/${encodeURIComponent(id)}`);
  const box = $('#details');
  box.hidden = false;
  box.dataset.id = String(id);
  $('#det-h').textContent = `Run #${id}`;
  if (!r.ok) {
    $('#det-meta').replaceChildren(el('dt', { text: 'error' }), el('dd', { text: r.body?.error ?? String(r.status) }));
    return;
  }
  const run = r.body.run ?? r.body;
  const meta = [['status', run.status], ['strategy', run.strategy], ['sequence', seqName(run)],
    ['pace', run.pace], ['seed', run.seed], ['created', fmtDate(run.created ?? run.created_at)],
    ['ended', fmtDate(run.ended ?? run.ended_at ?? run.finished_at)], ['reason', run.reason ?? run.alarm],
    ['samples', run.samples ?? run.sample_count]];
  $('#det-meta').replaceChildren(...meta.filter(([, v]) => v !== undefined && v !== null && v !== '' && v !== '–')
    .flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: String(v), 'data-key': k })]));
  let phases = run.metrics ?? run.phases ?? [];
  if (!Array.isArray(phases)) phases = Object.entries(phases).map(([name, m]) => ({ name, ...m }));
  if (phases.phases) phases = phases.phases;
  $('#metrics thead').replaceChildren(el('tr', {}, el('th', { scope: 'col', text: 'phase' }),
    ...METRIC_COLS.map(([, label, unit]) => el('th', { scope: 'col', class: 'num', text: unit ? `${label} [${unit}]` : label }))));
  $('#metrics tbody').replaceChildren(...phases.map((p) => el('tr', { 'data-phase': p.name },
    el('th', { scope: 'row', text: p.name }),
    ...METRIC_COLS.map(([k]) => el('td', { class: 'num', text: fmt(p[k], 4) })))));
  if (!phases.length) $('#metrics tbody').append(el('tr', {}, el('td', { colspan: METRIC_COLS.length + 1, class: 'hint', text: 'No metrics (yet).' })));
  const base = `${API}/runs/${encodeURIComponent(id)}/samples?format=`;
  $('#exports').replaceChildren('Export: ', ...['csv', 'json', 'mat'].map((f) =>
    el('a', { href: base + f, download: `run-${id}.${f}`, class: 'export', 'data-format': f }, f.toUpperCase())));
  const evs = listOf(run.events ?? [], 'events');
  $('#det-events').replaceChildren(...evs.map((e) => {
    const d = e.data ?? {};
    const what = d.state ?? d.phase ?? d.alarm ?? d.status ?? '';
    const extra = d.reason ? ` (${d.reason})` : e.type === 'timing' && d.wake_latency_us
      ? ` p99 ${fmt(d.wake_latency_us.p99)} µs, overruns ${d.overruns ?? 0}` : '';
    return el('li', { class: `ev ev-${e.type}`, 'data-kind': e.type, 'data-status': d.status ?? '' },
      el('span', { class: 'ev-t', text: `t=${fmt(e.t, 4)} s ` }), `${e.type} ${what}${extra}`);
  }));
  $('#det-events-box').hidden = !evs.length;
  $('#det-config').textContent = JSON.stringify({ params: run.params ?? run.parameters, sequence: run.sequence, rig: run.rig, config: run.config }, null, 2);
  box.focus();
}

$('#det-close').addEventListener('click', () => { $('#details').hidden = true; });
$('#hist-refresh').addEventListener('click', loadHistory);
for (const id of ['#f-strategy', '#f-status', '#f-limit']) {
  $(id).addEventListener('change', () => { hist.offset = 0; loadHistory(); });
}
$('#prev').addEventListener('click', () => { hist.offset = Math.max(0, hist.offset - Number($('#f-limit').value)); loadHistory(); });
$('#next').addEventListener('click', () => { hist.offset += Number($('#f-limit').value); loadHistory(); });
document.addEventListener('keydown', (e) => {
  if (e.key === 'Escape' && !$('#details').hidden) $('#details').hidden = true;
});

// ---------------------------------------------------------------------------------------------
async function main() {
  makePlots();
  requestAnimationFrame(renderLive);
  pollStatus();
  live.connect();
  await Promise.all([loadStrategies(), loadSequences()]);
  seqOnChange();
  await loadHistory();
  document.body.dataset.ready = 'true';
}
main();

// For the browser test and for poking at it from the devtools console.
window.matbench = { live, state, api };
