#!/usr/bin/env node
// Benchmark (not a test): main-thread load of the console during a realtime run, over CDP.
//
//   node tests/bench/web/mainthread.mjs [--matbench build/server/matbench] [--web web]
//        [--seconds 20] [--width 1366 --height 768] [--window 20] [--freeze] [--eval JS] [--trace FILE]
//        [--cpuprofile FILE] [--eval-after JS]
//
// Starts `matbench serve` on a free port with a temporary database and the console from --web
// (pass an older checkout's web/ to compare before/after), opens it in headless Chromium
// (/usr/bin/chromium), starts a realtime paper-dry-wet run with "constant", waits until it
// runs, then measures for --seconds: main-thread busy = Δ TaskDuration / Δ wall time (CDP
// Performance.getMetrics), frames per second from a requestAnimationFrame counter in the page,
// and layouts (Δ LayoutCount). Prints one JSON line. Targets (issue 10): busy ≤ 25 %, ≥ 58 fps.
import { spawn } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../..');
const arg = (name, def) => { const i = process.argv.indexOf(`--${name}`); return i > 0 ? process.argv[i + 1] : def; };
const bin = arg('matbench', path.join(repo, 'build/server/matbench'));
const web = path.resolve(arg('web', path.join(repo, 'web')));
const seconds = Number(arg('seconds', '20'));
const width = Number(arg('width', '1366')), height = Number(arg('height', '768'));
const windowS = arg('window', '20');
const require = createRequire(path.join(repo, 'web/package.json'));
const { chromium } = require('playwright-core');

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'matbench-bench-'));
const server = spawn(bin, ['serve', '--port', '0', '--db', path.join(tmp, 'b.db'), '--web', web], { stdio: ['ignore', 'pipe', 'inherit'] });
const base = await new Promise((resolve, reject) => {
  let buf = '';
  server.on('exit', (c) => reject(new Error(`server exited (${c})`)));
  server.stdout.on('data', (d) => { buf += d; const m = buf.match(/listening on (http:\/\/127\.0\.0\.1:\d+)/); if (m) resolve(m[1]); });
});
let browser;
try {
  browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args: ['--headless', '--no-sandbox', '--disable-gpu'] });
  const page = await browser.newPage({ viewport: { width, height } });
  await page.goto(base + '/');
  await page.waitForSelector('body[data-ready="true"]', { timeout: 20000 });
  await page.selectOption('#window', windowS).catch(() => {});
  if (process.argv.includes('--freeze')) await page.check('#freeze');   // stream only, no drawing
  if (arg('eval')) await page.evaluate(arg('eval'));                     // experiments: --eval 'js'
  const r = await fetch(base + '/api/v1/runs', { method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ strategy: 'constant', sequence: 'paper-dry-wet', pace: 'realtime', seed: 1 }) });
  const { id } = await r.json();
  for (let k = 0; k < 300; k++) {   // wait for the running state (arming takes about a second)
    const st = await (await fetch(base + '/api/v1/status')).json();
    if (st.run?.state === 'running' && st.run.t > 1) break;
    await new Promise((res) => setTimeout(res, 100));
  }
  const cdp = await page.context().newCDPSession(page);
  await cdp.send('Performance.enable');
  const metrics = async () => Object.fromEntries((await cdp.send('Performance.getMetrics')).metrics.map((m) => [m.name, m.value]));
  // Redraws of the live torque panel (uPlot's draw hook): what the main-thread time buys.
  await page.evaluate(() => { window.__draws = 0; window.matbench.live.plots[0]?.u.hooks.draw?.push(() => { window.__draws++; }); });
  await page.evaluate(() => { window.__frames = 0; const f = () => { window.__frames++; requestAnimationFrame(f); }; requestAnimationFrame(f); });
  // --trace FILE: a Chromium performance trace of the measured seconds (open it in the
  // devtools' Performance panel, or summarise it with tests/bench/web/trace-summary.mjs).
  const traceFile = arg('trace');
  if (traceFile) await browser.startTracing(page, { path: traceFile, screenshots: false,
    categories: ['devtools.timeline', 'disabled-by-default-devtools.timeline', 'v8.execute', 'blink', 'cc', 'gpu'] });
  // --cpuprofile FILE: the V8 sampling profile of the same seconds (.cpuprofile, devtools).
  const profFile = arg('cpuprofile');
  if (profFile) { await cdp.send('Profiler.enable'); await cdp.send('Profiler.setSamplingInterval', { interval: 200 }); await cdp.send('Profiler.start'); }
  const m0 = await metrics(); const f0 = await page.evaluate(() => window.__frames); const d0 = await page.evaluate(() => window.__draws); const t0 = Date.now();
  await new Promise((res) => setTimeout(res, seconds * 1000));
  const m1 = await metrics(); const f1 = await page.evaluate(() => window.__frames); const d1 = await page.evaluate(() => window.__draws); const wall = (Date.now() - t0) / 1000;
  if (traceFile) await browser.stopTracing();
  if (profFile) fs.writeFileSync(profFile, JSON.stringify((await cdp.send('Profiler.stop')).profile));
  const out = {
    web, run: id, seconds: Number(wall.toFixed(2)), viewport: `${width}x${height}`, window_s: Number(windowS),
    main_thread_busy_pct: Number((100 * (m1.TaskDuration - m0.TaskDuration) / wall).toFixed(1)),
    // CPU time of the main thread / of the renderer process (less inflated than the wall-time
    // task durations above when other processes compete for the cores)
    main_thread_cpu_pct: Number((100 * (m1.ThreadTime - m0.ThreadTime) / wall).toFixed(1)),
    renderer_cpu_pct: Number((100 * (m1.ProcessTime - m0.ProcessTime) / wall).toFixed(1)),
    script_pct: Number((100 * (m1.ScriptDuration - m0.ScriptDuration) / wall).toFixed(1)),
    layout_pct: Number((100 * (m1.LayoutDuration - m0.LayoutDuration) / wall).toFixed(1)),
    fps: Number(((f1 - f0) / wall).toFixed(1)),
    plot_redraws_per_s: Number(((d1 - d0) / wall).toFixed(1)),
    layouts: m1.LayoutCount - m0.LayoutCount, style_recalcs: m1.RecalcStyleCount - m0.RecalcStyleCount,
  };
  console.log(JSON.stringify(out));
  if (arg('eval-after')) console.log(JSON.stringify(await page.evaluate(arg('eval-after'))));   // e.g. micro-timings
  await fetch(`${base}/api/v1/runs/${id}/abort`, { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: '{}' });
} finally {
  await browser?.close();
  server.kill('SIGTERM');
  fs.rmSync(tmp, { recursive: true, force: true });
}
