#!/usr/bin/env node
// Browser test of the operator console (web/) against the real `matbench serve`.
//
//   node tests/web/console.test.mjs [MATBENCH_BIN]
//
// Starts the server on a free port with a temporary database, drives the page in headless
// Chromium (/usr/bin/chromium through playwright-core; no browser download) and checks what an
// operator relies on: the strategy forms come from the server's schema, a bad parameter is
// refused with the server's message naming the field and nothing starts, a fast paper-dry-wet
// run streams live data and completes, the run is in the history with metrics per phase, the
// exports download, and Abort stops a realtime run. Exit code 0 only if every check passed;
// the last line is `web: N passed, M failed`.
import { spawn } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
const bin = process.argv[2] || process.env.MATBENCH_BIN || path.join(repo, 'build/server/matbench');
const screenshot = process.env.MATBENCH_SCREENSHOT || '/tmp/console.png';
const require = createRequire(path.join(repo, 'web/package.json'));
const { chromium } = require('playwright-core');

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'matbench-web-'));
let server = null, context = null, base = null;
const serverLog = [];
let passed = 0, failed = 0;

class Fail extends Error {}
function check(cond, what) { if (!cond) throw new Fail(what); }
function eq(a, b, what) { if (a !== b) throw new Fail(`${what}: expected ${JSON.stringify(b)}, got ${JSON.stringify(a)}`); }

async function test(name, fn) {
  const t0 = Date.now();
  try {
    await fn();
    passed++;
    console.log(`ok - ${name} (${Date.now() - t0} ms)`);
  } catch (e) {
    failed++;
    console.log(`not ok - ${name}: ${e instanceof Fail ? e.message : e.stack}`);
  }
}

function startServer() {
  return new Promise((resolve, reject) => {
    const args = ['serve', '--port', '0', '--db', path.join(tmp, 't.db'), '--web', path.join(repo, 'web')];
    const p = spawn(bin, args, { stdio: ['ignore', 'pipe', 'pipe'] });
    server = p;
    let buf = '';
    const timer = setTimeout(() => reject(new Error(`no 'listening on' line from ${bin} in 30 s`)), 30000);
    p.on('error', (e) => { clearTimeout(timer); reject(new Error(`cannot start ${bin}: ${e.message}`)); });
    p.on('exit', (code, sig) => {
      serverLog.push(`[server exited code=${code} signal=${sig}]`);
      clearTimeout(timer);
      reject(new Error(`server exited early (code ${code}, signal ${sig})`));
    });
    p.stderr.on('data', (d) => serverLog.push(String(d)));
    p.stdout.on('data', (d) => {
      const s = String(d);
      serverLog.push(s);
      buf += s;
      const m = buf.match(/listening on (http:\/\/127\.0\.0\.1:\d+)/);
      if (m && !base) { clearTimeout(timer); resolve(m[1]); }
    });
  });
}

async function stopServer() {
  if (!server || server.exitCode !== null) return;
  const gone = new Promise((r) => server.once('exit', r));
  server.kill('SIGTERM');
  const t = setTimeout(() => server.kill('SIGKILL'), 5000);
  await gone;
  clearTimeout(t);
}

async function rest(method, p, body) {
  const r = await fetch(base + '/api/v1' + p, {
    method, headers: body ? { 'Content-Type': 'application/json' } : {},
    body: body ? JSON.stringify(body) : undefined,
  });
  const text = await r.text();
  let json = null;
  try { json = JSON.parse(text); } catch { /* not JSON */ }
  return { status: r.status, json, text };
}
const listOf = (b, k) => (Array.isArray(b) ? b : b?.[k] ?? b?.items ?? []);
const specsOf = (s) => listOf(s.params ?? s.parameters ?? [], 'params');
const defaultOf = (p) => p.default ?? p.default_value;

async function waitFor(fn, what, timeoutMs = 30000, everyMs = 100) {
  const t0 = Date.now();
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() - t0 > timeoutMs) throw new Fail(`timed out after ${timeoutMs} ms waiting for ${what}`);
    await new Promise((r) => setTimeout(r, everyMs));
  }
}

async function main() {
  base = await startServer();
  console.log(`# server ${bin} at ${base}`);
  context = await chromium.launchPersistentContext(path.join(tmp, 'profile'), {
    executablePath: '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-quic',
      '--no-first-run', '--disable-component-update', '--disable-sync'],
    viewport: { width: 1400, height: 1000 },
  });
  const page = context.pages()[0] ?? await context.newPage();
  const offsite = [];
  const pageErrors = [];
  page.on('request', (r) => { if (!r.url().startsWith(base) && !r.url().startsWith('data:')) offsite.push(r.url()); });
  page.on('pageerror', (e) => pageErrors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error' && !/Failed to load resource/.test(m.text())) pageErrors.push(`console: ${m.text()}`); });
  page.on('dialog', (d) => d.accept());

  const strategies = listOf((await rest('GET', '/strategies')).json, 'strategies');

  await test('the page loads with the strategy list and parameter forms of GET /api/v1/strategies', async () => {
    await page.goto(base + '/');
    await page.waitForSelector('body[data-ready="true"]', { timeout: 15000 });
    check(strategies.length > 0, 'GET /strategies returned no strategy');
    const options = await page.$$eval('#strategy option', (os) => os.map((o) => o.value));
    eq(JSON.stringify(options), JSON.stringify(strategies.map((s) => s.id)), 'strategy options');
    check(strategies.some((s) => s.id === 'constant'), 'no "constant" strategy');
    for (const s of strategies) {
      await page.selectOption('#strategy', s.id);
      for (const p of specsOf(s)) {
        const f = await page.$eval(`[id="param-${p.name}"]`, (i) => ({
          value: i.value, min: i.min, max: i.max, title: i.title, type: i.type,
          label: document.querySelector(`label[for="${i.id}"]`)?.textContent,
          unit: i.parentElement.querySelector('.unit')?.textContent,
        })).catch(() => null);
        check(f, `strategy ${s.id}: no input for parameter ${p.name}`);
        eq(f.type, 'number', `${s.id}.${p.name} input type`);
        eq(Number(f.value), defaultOf(p), `${s.id}.${p.name} default`);
        eq(Number(f.min), p.min, `${s.id}.${p.name} min`);
        eq(Number(f.max), p.max, `${s.id}.${p.name} max`);
        eq(f.label, p.name, `${s.id}.${p.name} label`);
        if (p.unit && p.unit !== '-') eq(f.unit, p.unit, `${s.id}.${p.name} unit`);
        if (p.description) eq(f.title, p.description, `${s.id}.${p.name} tooltip`);
      }
    }
    const seqs = await page.$$eval('#sequence option', (os) => os.map((o) => o.value));
    check(seqs.includes('paper-dry-wet'), `sequence list lacks paper-dry-wet: ${seqs}`);
    check(await page.locator('.uplot canvas').count() >= 4, 'fewer than four uPlot canvases');
    await page.waitForSelector('#st-link[data-link="up"]', { timeout: 10000 });
  });

  await test('an out-of-range parameter shows the server error naming the field and starts nothing', async () => {
    await page.selectOption('#strategy', 'constant');
    const spec = specsOf(strategies.find((s) => s.id === 'constant'))[0];
    check(spec, 'constant has no parameter');
    const bad = spec.max + Math.max(1, Math.abs(spec.max));
    await page.fill(`[id="param-${spec.name}"]`, String(bad));
    await page.selectOption('#sequence', 'paper-dry-wet');
    await page.selectOption('#pace', 'fast');
    await page.click('#start');
    await page.waitForSelector('#start-result[data-kind="error"]', { timeout: 10000 });
    const text = await page.textContent('#start-result');
    const direct = await rest('POST', '/runs', { strategy: 'constant', params: { [spec.name]: bad }, sequence: 'paper-dry-wet', pace: 'fast' });
    eq(direct.status, 400, 'server status for the same request');
    check(String(direct.json?.field ?? '').includes(spec.name), `server field ${direct.json?.field} does not name ${spec.name}`);
    check(text.includes(direct.json.error), `page shows "${text}", server said "${direct.json.error}"`);
    check(text.includes(spec.name), `page error "${text}" does not name ${spec.name}`);
    eq(await page.getAttribute(`[id="param-${spec.name}"]`, 'aria-invalid'), 'true', 'highlighted field');
    const runs = listOf((await rest('GET', '/runs')).json, 'runs');
    eq(runs.length, 0, 'runs recorded after a refused start');
    eq((await rest('GET', '/status')).json?.run ?? null, null, 'active run after a refused start');
    await page.click('#params-reset');
    eq(Number(await page.inputValue(`[id="param-${spec.name}"]`)), defaultOf(spec), 'value after reset');
  });

  let runId = null;
  await test('a fast paper-dry-wet run with "constant" streams live data and completes', async () => {
    // Record every value the sample counter shows.
    await page.evaluate(() => {
      window.__counts = [];
      const o = document.getElementById('sample-count');
      new MutationObserver(() => window.__counts.push(Number(o.textContent))).observe(o, { childList: true, characterData: true, subtree: true });
    });
    await page.selectOption('#strategy', 'constant');
    await page.selectOption('#sequence', 'paper-dry-wet');
    await page.selectOption('#pace', 'fast');
    await page.fill('#seed', '7');
    await page.click('#start');
    await page.waitForSelector('#start-result[data-kind="ok"]', { timeout: 10000 });
    const m = (await page.textContent('#start-result')).match(/#(\d+)/);
    check(m, 'start result shows no run id');
    runId = Number(m[1]);
    // The screenshot of a run in progress (a fast run lasts a second or two).
    await waitFor(() => page.evaluate(() => Number(document.getElementById('sample-count').textContent) > 10000
      || !!document.querySelector('#events li[data-kind="run_end"]')), 'live samples', 60000, 10);
    await page.screenshot({ path: screenshot });
    // A fast run may end while the capture is being taken: say what the picture shows.
    const ended = !!(await page.$('#events li[data-kind="run_end"]'));
    console.log(`# screenshot ${screenshot} (${ended ? 'the fast run ended during the capture' : 'run in progress'})`);
    const end = await waitFor(() => page.$(`#events li[data-kind="run_end"]`), 'the run_end event', 180000, 200);
    eq(await end.getAttribute('data-status'), 'completed', 'run_end status');
    const counts = await page.evaluate(() => window.__counts);
    const positive = [...new Set(counts.filter((c) => c > 0))];
    check(positive.length >= 2, `sample counter did not move (values ${counts.slice(0, 10)})`);
    const pts = await page.evaluate(() => window.matbench.live.ring?.len ?? 0);
    check(pts > 0, 'no samples in the live buffer');
    await page.waitForTimeout(300);
    const series = await page.evaluate(() => window.matbench.live.plots.map((p) => p.u.data[0].length));
    check(series.every((n) => n > 0), `a plot has no data: ${series}`);
    check(await page.locator('.uplot canvas').count() >= 4, 'uPlot canvases missing');
    const st = (await rest('GET', `/runs/${runId}`)).json;
    eq((st.run ?? st).status, 'completed', 'GET /runs/{id} status');
  });

  await test('the run is in the history table and its details show metrics per phase', async () => {
    check(runId !== null, 'no run from the previous test');
    // Locators, not element handles: the table re-renders whenever a run ends or the status changes.
    const row = page.locator(`#runs tbody tr[data-id="${runId}"][data-status="completed"]`);
    await waitFor(async () => {
      await page.click('#hist-refresh');
      return (await row.count()) === 1;
    }, `history row of run ${runId}`, 15000, 500);
    const cells = await row.locator('td').allTextContents();
    eq(cells[2], 'constant', 'strategy column');
    eq(cells[3], 'paper-dry-wet', 'sequence column');
    // The dry/wet μ columns show the stored metrics of this run (the UI's 3 decimals).
    const rec = (await rest('GET', `/runs/${runId}`)).json;
    const mu = (name) => rec.metrics.find((m) => m.name === name).mu_hat;
    check(Math.abs(parseFloat(cells[6]) - mu('dry')) < 0.0015, `dry μ cell ${cells[6]} vs stored ${mu('dry')}`);
    check(Math.abs(parseFloat(cells[7]) - mu('wet')) < 0.0015, `wet μ cell ${cells[7]} vs stored ${mu('wet')}`);
    await row.locator('button:has-text("Details")').click();
    await page.waitForSelector('#details:not([hidden]) #metrics tbody tr[data-phase]');
    const phases = await page.$$eval('#metrics tbody tr[data-phase]', (rs) => rs.map((r) => r.dataset.phase));
    check(phases.includes('dry') && phases.includes('wet'), `phases shown: ${phases}`);
    const dryMu = await page.$eval('#metrics tbody tr[data-phase="dry"] td', (td) => td.textContent);
    check(/\d/.test(dryMu), `dry t_start cell empty: ${dryMu}`);
  });

  await test('the export links (csv, json, mat) return 200', async () => {
    const links = await page.$$eval('#exports a.export', (as) => as.map((a) => ({ f: a.dataset.format, href: a.href })));
    eq(links.map((l) => l.f).join(','), 'csv,json,mat', 'export formats');
    for (const { f, href } of links) {
      check(href.startsWith(base), `export link ${href} leaves the server`);
      const r = await fetch(href);
      eq(r.status, 200, `export ${f} status`);
      const body = Buffer.from(await r.arrayBuffer());
      check(body.length > 0, `export ${f} is empty`);
      if (f === 'csv') check(body.toString('utf8', 0, 200).split('\n')[0].split(',').includes('t'), 'CSV header lacks t');
      if (f === 'json') JSON.parse(body.toString());
    }
  });

  await test('Abort in the header stops a realtime run', async () => {
    await page.selectOption('#strategy', 'constant');
    await page.selectOption('#sequence', 'paper-dry-wet');
    await page.selectOption('#pace', 'realtime');
    await page.click('#start');
    await page.waitForSelector('#start-result[data-kind="ok"]', { timeout: 10000 });
    const id = Number((await page.textContent('#start-result')).match(/#(\d+)/)[1]);
    await waitFor(async () => (await page.textContent('#st-run')) === `#${id}`, 'the header to show the run', 10000);
    await waitFor(() => page.isEnabled('#abort'), 'Abort to be enabled', 5000);
    await page.click('#start');   // a second start while the rig is held
    await page.waitForSelector('#start-result[data-kind="error"]', { timeout: 10000 });
    const busy = await page.textContent('#start-result');
    check(/busy/.test(busy), `second start shows "${busy}", not that the rig is busy`);
    // Once a realtime run gets past arming, its progress makes the better screenshot.
    const progressing = await waitFor(async () => parseFloat(await page.textContent('#st-t')) > 4, 'realtime t > 4 s', 12000, 250)
      .then(() => true, () => false);
    if (progressing) {
      await page.evaluate(() => window.scrollTo(0, 0));
      await page.screenshot({ path: screenshot });
      console.log(`# screenshot ${screenshot} (realtime run in progress)`);
    } else {
      console.log(`# note: realtime run #${id} still at t = ${await page.textContent('#st-t')} after 12 s (arming)`);
    }
    await page.click('#abort');
    await waitFor(() => page.$(`#events li[data-kind="run_end"][data-status="aborted"]`), 'run_end aborted', 30000, 200);
    const r = (await rest('GET', `/runs/${id}`)).json;
    eq((r.run ?? r).status, 'aborted', 'status of the aborted run');
    await waitFor(async () => (await page.textContent('#st-run')) === 'none', 'the header to clear the run', 5000);
  });

  await test('the history filters by status and deletes a run', async () => {
    await page.selectOption('#f-status', 'aborted');
    await waitFor(async () => {
      const st = await page.$$eval('#runs tbody tr[data-id]', (rs) => rs.map((r) => r.dataset.status));
      return st.length === 1 && st[0] === 'aborted';
    }, 'only the aborted run listed', 5000);
    const id = await page.$eval('#runs tbody tr[data-id]', (r) => r.dataset.id);
    await page.click(`#runs tbody tr[data-id="${id}"] button:has-text("Delete")`);  // confirm() is accepted
    await waitFor(async () => !(await page.$(`#runs tbody tr[data-id="${id}"]`)), 'the deleted row to go', 5000);
    eq((await rest('GET', `/runs/${id}`)).status, 404, 'GET of the deleted run');
    await page.selectOption('#f-status', '');
    await waitFor(async () => (await page.$$('#runs tbody tr[data-id]')).length === 1, 'the completed run listed again', 5000);
  });

  await test('a samples message that reports drops shows "dropped N samples"', async () => {
    // Fed through the page's own message handler in the layout of server/http/hub.h (the real
    // server drops only for a client that cannot keep up, which a test cannot force reliably).
    const shown = await page.evaluate(() => {
      const live = window.matbench.live;
      const nc = live.channels.length;
      const col = (v) => Array.from({ length: nc }, (_, c) => [c === 0 ? 1000 + v : v]);
      live.onMessage(JSON.stringify({ dropped: 123, type: 'samples', run: live.runId, n: 1, bucket_samples: 10,
        t: [1000], columns: { min: col(0), max: col(0.01) } }));
      live.onMessage(JSON.stringify({ type: 'no_such_type', x: 1 }));   // ignored
      const d = document.getElementById('live-dropped');
      return d.hidden ? '' : d.textContent;
    });
    check(shown.includes('dropped 123 samples'), `drop notice: "${shown}"`);
  });

  await test('E-STOP is accepted with no run and the page made no off-site request', async () => {
    check(await page.isEnabled('#estop'), 'E-STOP disabled');
    await page.click('#estop');
    await page.waitForSelector('#banner:not([hidden])');
    const b = await page.textContent('#banner');
    check(/E-STOP sent/.test(b), `banner after E-STOP: ${b}`);
    // and the server took it: the rig is in its safe state
    const st = (await rest('GET', '/status')).json;
    eq(st.rig.state, 'safe_stopped', 'rig state after the E-STOP button');
    eq(offsite.length, 0, `off-site requests ${offsite.join(' ')}`);
    eq(pageErrors.length, 0, `page errors ${pageErrors.join(' | ')}`);
  });
}

let crashed = null;
try {
  await main();
} catch (e) {
  crashed = e;
  failed++;
  console.log(`not ok - setup: ${e.stack ?? e}`);
} finally {
  await context?.close().catch(() => {});
  await stopServer().catch(() => {});
  if (failed) console.log('# server output:\n' + serverLog.join('').split('\n').slice(-40).join('\n'));
  fs.rmSync(tmp, { recursive: true, force: true });
}
console.log(`web: ${passed} passed, ${failed} failed`);
process.exit(failed || crashed ? 1 : 0);
