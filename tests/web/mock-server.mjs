#!/usr/bin/env node
// A small stand-in for `matbench serve`, used only to develop the console while the C++ server
// is being written: same command line (`serve --port 0 --db FILE --web DIR`), same startup line
// (`listening on http://127.0.0.1:PORT`), the REST and WebSocket contract of issue 4 with a toy
// rig. The real browser test runs against the real binary; point MATBENCH_BIN at this file to
// try the console without it.
import http from 'node:http';
import crypto from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';

const args = process.argv.slice(2);
const opt = (name, def) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : def; };
const port = Number(opt('--port', 8080));
const webRoot = path.resolve(opt('--web', 'web'));

const CHANNELS = [
  ['t', 's'], ['state', '-'], ['phase', '-'], ['torque_ref', 'N*m'], ['torque_cmd', 'N*m'],
  ['torque_est', 'N*m'], ['v_wheel', 'm/s'], ['v_roller', 'm/s'], ['v_slip_ref', 'm/s'],
  ['v_slip', 'm/s'], ['mu_hat', '-'], ['mu_true', '-'], ['mu_peak', '-'], ['v_peak', 'm/s'],
  ['wetness', '-'], ['slip_active', '-'],
].map(([name, unit]) => ({ name, unit }));

const STRATEGIES = [
  { id: 'constant', title: 'Constant slip velocity', params: [
    { name: 'v_slip_ref', unit: 'm/s', default: 1.0, min: 0.05, max: 3.0, description: 'slip-velocity set point', group: 'strategy' },
    { name: 'kp', unit: 'N*m/(m/s)', default: 4, min: 0, max: 100, description: 'slip PI proportional gain', group: 'slip' }] },
  { id: 'po', title: 'MAT perturb and observe', params: [
    { name: 'delta_a', unit: 'm/s^2', default: 0.5, min: 0.01, max: 10, description: 'perturbation step of the wheel acceleration' },
    { name: 'period_s', unit: 's', default: 0.05, min: 0.001, max: 1, description: 'perturbation period' },
    { name: 'kp', unit: 'N*m/(m/s)', default: 4, min: 0, max: 100, description: 'slip PI proportional gain', group: 'slip' }] },
];
const SEQUENCES = [
  { name: 'paper-dry-wet', duration_s: 75, normal_force_N: 450, steps: [{ at_s: 5, action: 'torque_ramp', target_Nm: 10, rate_Nm_per_s: 5, phase: 'dry' }] },
  { name: 'paper-sim', duration_s: 22, normal_force_N: 450, steps: [] },
];

const runs = new Map();
let nextId = 1;
let active = null;           // {id, t, phase, timer, stop}
const clients = new Set();

function send(res, status, body) {
  const data = JSON.stringify(body);
  res.writeHead(status, { 'Content-Type': 'application/json', 'Content-Length': Buffer.byteLength(data) });
  res.end(data);
}
const bad = (res, error, field) => send(res, 400, { error, field });

function readBody(req) {
  return new Promise((resolve) => {
    let s = '';
    req.on('data', (c) => { s += c; });
    req.on('end', () => resolve(s));
  });
}

function validateSequence(seq) {
  if (typeof seq === 'string') {
    if (!SEQUENCES.some((s) => s.name === seq)) return { error: `unknown sequence '${seq}'`, field: 'sequence' };
    return null;
  }
  if (!seq || typeof seq !== 'object') return { error: 'sequence must be a name or an object', field: 'sequence' };
  if (!(seq.duration_s > 0 && seq.duration_s <= 3600)) return { error: `duration_s = ${seq.duration_s} is out of range (0, 3600] s`, field: 'sequence.duration_s' };
  if (!Array.isArray(seq.steps)) return { error: 'steps must be an array', field: 'sequence.steps' };
  return null;
}

function broadcast(obj) {
  const s = JSON.stringify(obj);
  for (const c of clients) wsSend(c, s);
}

function startRun(body) {
  const strat = STRATEGIES.find((s) => s.id === body.strategy);
  const params = {};
  for (const p of strat.params) params[p.name] = body.params?.[p.name] ?? p.default;
  const seqName = typeof body.sequence === 'string' ? body.sequence : body.sequence.name ?? 'custom';
  const duration = typeof body.sequence === 'string' ? SEQUENCES.find((s) => s.name === seqName).duration_s : body.sequence.duration_s;
  const id = nextId++;
  const run = { id, strategy: body.strategy, params, sequence: { name: seqName, duration_s: duration },
    pace: body.pace ?? 'realtime', seed: body.seed ?? 1, status: 'running', reason: '',
    created_at: new Date().toISOString(), ended_at: '', metrics: [], sample_count: 0, samples: [] };
  runs.set(id, run);
  const speedup = run.pace === 'fast' ? 25 : 1;
  const dt = 1e-3;
  let t = 0; let vW = 1.571; let torque = 0;
  active = { id, t: 0, phase: '' };
  broadcast({ type: 'event', event: 'state', run: id, t: 0, state: 'running' });
  const tick = () => {
    const steps = Math.round((20e-3 * speedup) / dt);
    const bucket = 10; let rows = []; const mins = []; const maxs = [];
    for (let k = 0; k < steps && t < duration; k++) {
      t += dt;
      const wet = t > 35 ? 1 : 0;
      const phase = t < 5 ? -1 : wet ? 1 : 0;
      const name = phase === 0 ? 'dry' : phase === 1 ? 'wet' : '';
      if (name !== active.phase) { active.phase = name; broadcast({ type: 'event', event: 'phase', run: id, t, phase: name }); }
      const tref = t < 5 ? 0 : t < 65 ? Math.min(10, (t - 5) * 5) : Math.max(0, 10 - (t - 65) * 20);
      const vs = t < 5 ? 0 : Math.min(params.v_slip_ref ?? 1, (t - 5) * 0.3);
      const mu = (wet ? 0.4465 * (Math.exp(-1.083 * vs) - Math.exp(-5.951 * vs))
                      : 0.6511 * (Math.exp(-0.264 * vs) - Math.exp(-16.901 * vs)));
      torque += (Math.min(tref, mu * 450 * 0.125 / 3.75) - torque) * 0.05;
      vW = 1.571 + vs + 0.01 * Math.sin(t * 40);
      const row = [t, 2, phase, tref, torque, torque + 0.05 * Math.sin(t * 90), vW, 1.571, params.v_slip_ref ?? 1,
        vW - 1.571, mu + 0.01 * Math.sin(t * 13), mu, wet ? 0.25 : 0.6, wet ? 0.35 : 0.25, wet, t >= 5 ? 1 : 0];
      rows.push(row); run.samples.push(row);
      if (rows.length === bucket) {
        mins.push(rows[0].map((_, j) => Math.min(...rows.map((r) => r[j]))));
        maxs.push(rows[0].map((_, j) => Math.max(...rows.map((r) => r[j]))));
        rows = [];
      }
    }
    active.t = t;
    run.sample_count = run.samples.length;
    // Layout of server/http/hub.h: columns.min[c][k], channel order of the hello.
    if (mins.length) {
      const col = (rs) => CHANNELS.map((_, c) => rs.map((r) => r[c]));
      broadcast({ dropped: 0, type: 'samples', run: id, n: mins.length, bucket_samples: bucket, t0: mins[0][0],
        t: mins.map((r) => r[0]), columns: { min: col(mins), max: col(maxs) } });
    }
    if (t >= duration || active.stop) {
      const status = active.stop ?? 'completed';
      run.status = status; run.reason = active.stop ? 'abort_requested' : '';
      run.ended_at = new Date().toISOString();
      run.metrics = [
        { name: 'dry', t_start: 5, t_end: 35, mu_hat: 0.5, mu_true: 0.5, mu_peak: 0.6, utilisation: 0.83, search_time_s: 2.1,
          ripple_pp: 0.05, ripple_std: 0.01, slip_mean: 1.0, slip_max: 1.02, slip_peak: 0.25, slip_error: 0.75 },
        { name: 'wet', t_start: 35, t_end: 75, mu_hat: 0.15, mu_true: 0.15, mu_peak: 0.25, utilisation: 0.6, search_time_s: null,
          ripple_pp: 0.07, ripple_std: 0.02, slip_mean: 1.0, slip_max: 1.05, slip_peak: 0.35, slip_error: 0.65 }];
      broadcast({ type: 'event', event: 'run_end', run: id, t, status });
      active = null;
      return;
    }
    setTimeout(tick, 20);
  };
  setTimeout(tick, 50);
  return id;
}

const summary = ({ samples, sequence, ...r }) => ({ ...r, sequence_name: sequence.name });

async function handleApi(req, res, url) {
  const p = url.pathname.slice('/api/v1'.length);
  const m = p.match(/^\/runs\/(\d+)(\/\w+)?$/);
  if (req.method === 'GET' && p === '/health') return send(res, 200, { ok: true });
  if (req.method === 'GET' && p === '/status') {
    return send(res, 200, { rig: { kind: 'sim', state: active ? 'running' : 'idle' },
      run: active ? { id: active.id, phase: active.phase, t: active.t } : null,
      loop: { period_s: 1e-3, wake_latency_us: { p50: 12, p99: 48, max: 130 }, overruns: 0 },
      queues: { recorder_dropped: 0, live_dropped: 0, events_lost: 0, live_capacity: 65536 } });
  }
  if (req.method === 'GET' && p === '/strategies') return send(res, 200, { strategies: STRATEGIES });
  if (req.method === 'GET' && p === '/sequences') return send(res, 200, { sequences: SEQUENCES });
  if (req.method === 'POST' && p === '/sequences/validate') {
    let j; try { j = JSON.parse(await readBody(req)); } catch (e) { return bad(res, `malformed JSON: ${e.message}`, 'body'); }
    const err = validateSequence(j);
    return err ? send(res, 400, err) : send(res, 200, { ok: true, phases: [] });
  }
  if (req.method === 'POST' && p === '/estop') {
    if (active) active.stop = 'aborted';
    broadcast({ type: 'event', event: 'alarm', alarm: 'estop', t: active?.t ?? 0 });
    return send(res, 200, { ok: true });
  }
  if (p === '/runs' && req.method === 'POST') {
    let b; try { b = JSON.parse(await readBody(req)); } catch (e) { return bad(res, `malformed JSON: ${e.message}`, 'body'); }
    const strat = STRATEGIES.find((s) => s.id === b.strategy);
    if (!strat) return bad(res, `unknown strategy '${b.strategy}'`, 'strategy');
    for (const [k, v] of Object.entries(b.params ?? {})) {
      const spec = strat.params.find((x) => x.name === k);
      if (!spec) return bad(res, `unknown parameter 'params.${k}'`, `params.${k}`);
      if (!(typeof v === 'number' && Number.isFinite(v))) return bad(res, `params.${k} is not a finite number`, `params.${k}`);
      if (v < spec.min) return bad(res, `params.${k} = ${v} is below the minimum ${spec.min} ${spec.unit}`, `params.${k}`);
      if (v > spec.max) return bad(res, `params.${k} = ${v} is above the maximum ${spec.max} ${spec.unit}`, `params.${k}`);
    }
    const serr = validateSequence(b.sequence); if (serr) return send(res, 400, serr);
    if (b.pace && !['realtime', 'fast'].includes(b.pace)) return bad(res, `unknown pace '${b.pace}'`, 'pace');
    if (active) return send(res, 409, { error: `run ${active.id} holds the rig` });
    return send(res, 201, { id: startRun(b) });
  }
  if (p === '/runs' && req.method === 'GET') {
    const limit = Number(url.searchParams.get('limit') ?? 50), offset = Number(url.searchParams.get('offset') ?? 0);
    const st = url.searchParams.get('strategy'), ss = url.searchParams.get('status');
    const all = [...runs.values()].reverse().filter((r) => (!st || r.strategy === st) && (!ss || r.status === ss));
    return send(res, 200, { runs: all.slice(offset, offset + limit).map(summary), total: all.length });
  }
  if (m) {
    const run = runs.get(Number(m[1]));
    if (!run) return send(res, 404, { error: `run ${m[1]} not found`, field: 'id' });
    if (!m[2] && req.method === 'GET') return send(res, 200, { ...summary(run), sequence: run.sequence });
    if (!m[2] && req.method === 'DELETE') {
      if (active?.id === run.id) return send(res, 409, { error: 'run is active' });
      runs.delete(run.id); return send(res, 200, { ok: true });
    }
    if (m[2] === '/abort' && req.method === 'POST') { if (active?.id === run.id) active.stop = 'aborted'; return send(res, 200, { ok: true }); }
    if (m[2] === '/samples' && req.method === 'GET') {
      const f = url.searchParams.get('format') ?? 'csv';
      if (f === 'csv') {
        res.writeHead(200, { 'Content-Type': 'text/csv' });
        res.end(CHANNELS.map((c) => c.name).join(',') + '\n' + run.samples.slice(0, 1000).map((r) => r.join(',')).join('\n'));
        return;
      }
      if (f === 'json') return send(res, 200, { channels: CHANNELS, rows: run.samples.slice(0, 1000) });
      if (f === 'mat') { res.writeHead(200, { 'Content-Type': 'application/x-matlab-data' }); res.end(Buffer.alloc(128)); return; }
      return bad(res, `unknown format '${f}'`, 'format');
    }
  }
  return send(res, 404, { error: `no route ${req.method} ${p}` });
}

const MIME = { '.html': 'text/html', '.js': 'text/javascript', '.mjs': 'text/javascript', '.css': 'text/css', '.json': 'application/json' };
const server = http.createServer(async (req, res) => {
  const url = new URL(req.url, 'http://x');
  if (url.pathname.startsWith('/api/v1/')) return handleApi(req, res, url);
  const rel = url.pathname === '/' ? '/index.html' : decodeURIComponent(url.pathname);
  const file = path.join(webRoot, rel);
  if (!file.startsWith(webRoot)) { res.writeHead(403); res.end(); return; }
  fs.readFile(file, (err, data) => {
    if (err) { res.writeHead(404); res.end('not found'); return; }
    res.writeHead(200, { 'Content-Type': MIME[path.extname(file)] ?? 'application/octet-stream' });
    res.end(data);
  });
});

// Minimal RFC 6455 server side: text frames out, close/ping handled in.
function wsSend(sock, text) {
  const payload = Buffer.from(text);
  const n = payload.length;
  const head = n < 126 ? Buffer.from([0x81, n]) : n < 65536
    ? Buffer.from([0x81, 126, n >> 8, n & 255]) : (() => { const b = Buffer.alloc(10); b[0] = 0x81; b[1] = 127; b.writeBigUInt64BE(BigInt(n), 2); return b; })();
  if (!sock.destroyed) sock.write(Buffer.concat([head, payload]));
}
server.on('upgrade', (req, sock) => {
  if (!req.url.startsWith('/api/v1/live')) { sock.destroy(); return; }
  const accept = crypto.createHash('sha1').update(req.headers['sec-websocket-key'] + '258EAFA5-E914-47DA-95CA-C5AB0DC85B11').digest('base64');
  sock.write(`HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Accept: ${accept}\r\n\r\n`);
  clients.add(sock);
  wsSend(sock, JSON.stringify({ type: 'hello', version: 'mock-0', session: crypto.randomUUID(), channels: CHANNELS,
    decimation: { mode: 'minmax', bucket_samples: 10, max_messages_per_s: 50 }, run: active ? { id: active.id } : null }));
  sock.on('data', (buf) => {
    const op = buf[0] & 0x0f;
    if (op === 8) { sock.end(Buffer.from([0x88, 0])); clients.delete(sock); }
  });
  sock.on('close', () => clients.delete(sock));
  sock.on('error', () => clients.delete(sock));
});

server.listen(port, '127.0.0.1', () => {
  console.log(`listening on http://127.0.0.1:${server.address().port}`);
});
for (const s of ['SIGINT', 'SIGTERM']) process.on(s, () => process.exit(0));
