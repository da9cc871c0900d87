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
import { spawn, spawnSync } from 'node:child_process';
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

function startServer(port = 0) {
  return new Promise((resolve, reject) => {
    const args = ['serve', '--port', String(port), '--db', path.join(tmp, 't.db'), '--web', path.join(repo, 'web')];
    const p = spawn(bin, args, { stdio: ['ignore', 'pipe', 'pipe'] });
    server = p;
    let buf = '';
    const timer = setTimeout(() => reject(new Error(`no 'listening on' line from ${bin} in 30 s`)), 30000);
    p.on('error', (e) => { clearTimeout(timer); reject(new Error(`cannot start ${bin}: ${e.message}`)); });
    p.on('exit', (code, sig) => {
      serverLog.push(`[server exited code=${code} signal=${sig}]`);
      if (p.killedOnPurpose) return;
      clearTimeout(timer);
      reject(new Error(`server exited early (code ${code}, signal ${sig})`));
    });
    p.stderr.on('data', (d) => serverLog.push(String(d)));
    p.stdout.on('data', (d) => {
      const s = String(d);
      serverLog.push(s);
      buf += s;
      const m = buf.match(/listening on (http:\/\/127\.0\.0\.1:\d+)/);
      if (m) { clearTimeout(timer); resolve(m[1]); }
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

// Screenshots for the operator's eye (not compared): build/web-screens/<view>-<width>.png.
const shotsDir = path.join(repo, 'build', 'web-screens');
async function shoot(page, name) {
  fs.mkdirSync(shotsDir, { recursive: true });
  for (const [w, h] of [[1920, 1080], [1366, 768]]) {
    await page.setViewportSize({ width: w, height: h });
    await page.waitForTimeout(400);   // the plots refit to the new size in the next frames
    const file = path.join(shotsDir, `${name}-${w}.png`);
    await page.screenshot({ path: file });
    console.log(`# screenshot ${file}`);
  }
}
// Acknowledges every alarm banner, one at a time (the list re-renders in the next frame).
async function acknowledgeAll(page) {
  for (;;) {
    const n = await page.locator('.alarm button.ack').count();
    if (!n) return;
    await page.locator('.alarm button.ack').first().click();
    await waitFor(async () => (await page.locator('.alarm button.ack').count()) < n, 'a banner to go once acknowledged', 3000);
  }
}
// Is the element's box entirely inside the viewport?
const inViewport = (page, sel) => page.$eval(sel, (e) => {
  const r = e.getBoundingClientRect();
  return r.width > 0 && r.height > 0 && r.top >= 0 && r.left >= 0 && r.bottom <= innerHeight && r.right <= innerWidth;
});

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

  await test('the preset selector lists the strategy\'s presets and fills the form with their values', async () => {
    const flc = strategies.find((s) => s.id === 'flc');
    const paper = listOf(flc?.presets ?? [], 'presets').find((p) => p.name === 'paper');
    check(paper, 'GET /strategies lists no paper preset for flc');
    await page.selectOption('#strategy', 'flc');
    const names = await page.$$eval('#preset option', (os) => os.map((o) => o.value));
    eq(JSON.stringify(names), JSON.stringify(['default', 'paper']), 'flc presets');
    await page.selectOption('#preset', 'paper');
    for (const [k, v] of Object.entries(paper.values)) eq(Number(await page.inputValue(`[id="param-${k}"]`)), v, `paper ${k}`);
    await page.selectOption('#preset', 'default');
    const probe = specsOf(flc).find((p) => p.name === 'probe_mps');
    eq(Number(await page.inputValue('[id="param-probe_mps"]')), defaultOf(probe), 'default probe_mps');
    await page.selectOption('#strategy', 'es');
    eq(JSON.stringify(await page.$$eval('#preset option', (os) => os.map((o) => o.value))), '["default"]', 'es presets');
  });

  await test('an idle live view requests no animation frames (redraws are scheduled by new data, not polled)', async () => {
    // Counted from the page's first script on: the old draw loop asked for a frame 60 times a
    // second whether or not anything had changed.
    const p2 = await context.newPage();
    await p2.addInitScript(() => {
      window.__raf = 0;
      const raf = window.requestAnimationFrame.bind(window);
      window.requestAnimationFrame = (f) => { window.__raf++; return raf(f); };
    });
    await p2.goto(base + '/');
    await p2.waitForSelector('body[data-ready="true"]');
    await p2.waitForSelector('#st-link[data-link="up"]');
    await p2.waitForTimeout(500);   // the first draws and the layout settle
    const n0 = await p2.evaluate(() => window.__raf);
    await p2.waitForTimeout(2000);
    const n = (await p2.evaluate(() => window.__raf)) - n0;
    await p2.close();
    // The status poll (1 Hz) may schedule a header update: a few frames, not 120.
    check(n <= 8, `${n} animation frames requested in 2 s with no run`);
  });

  await test('y tick labels at tiny ranges have the digits to differ and never read "-0"', async () => {
    // A constant torque of -1e-7 N·m and a speed of 0.4290 ± 1e-5 m/s (the screenshots showed
    // "-0 -0 -0" and "0.429 0.429"), drawn with the live stream frozen.
    await page.check('#freeze');
    const ticks = await page.evaluate(async () => {
      const v = window.matbench.live.view;
      const n = 200, t = Array.from({ length: n }, (_, i) => i * 0.1);
      const cols = v.cols.map(() => new Array(n).fill(null));
      const at = (name) => ['t', 'torque_ref', 'torque_cmd', 'torque_est', 'v_wheel', 'v_roller'].indexOf(name);
      cols[0] = t;
      for (const ch of ['torque_ref', 'torque_cmd', 'torque_est']) cols[at(ch)] = t.map(() => -1e-7);
      cols[at('v_wheel')] = t.map((_, i) => 0.429 + (i % 2 ? 1e-5 : 0));
      cols[at('v_roller')] = t.map(() => 0.429);
      v.setData(cols, [0, 20]);
      await new Promise((r) => setTimeout(r, 100));
      await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
      return Object.fromEntries(v.panels.slice(0, 2).map((p) => [p.def.id, p.u.axes[1]._values]));
    });
    await page.uncheck('#freeze');
    for (const [id, labels] of Object.entries(ticks)) {
      check(Array.isArray(labels) && labels.length >= 2, `${id}: tick labels ${JSON.stringify(labels)}`);
      eq(new Set(labels).size, labels.length, `${id}: distinct tick labels in ${JSON.stringify(labels)}`);
      check(!labels.some((l) => /^-0(\.0*)?$/.test(String(l))), `${id}: "-0" among ${JSON.stringify(labels)}`);
    }
  });

  await test('the limit lines come from GET /schema, not from numbers in the page', async () => {
    const sc = (await rest('GET', '/schema')).json;
    check(sc && Array.isArray(sc.safety) && Array.isArray(sc.rig), `GET /schema: ${JSON.stringify(sc)?.slice(0, 200)}`);
    const d = (list) => Object.fromEntries(list.map((p) => [p.name, p.default]));
    const safety = d(sc.safety), rig = d(sc.rig);
    const lim = await page.evaluate(() => window.matbench.live.view.limits);
    const red = (id) => (lim[id] ?? []).filter((l) => l.level === 'red').map((l) => l.v);
    const near = (a, b) => Math.abs(a - b) < 1e-9;
    check(red('torque').some((v) => near(v, Math.min(rig.T_rated_W, safety.max_torque_Nm))), `torque limits ${red('torque')}`);
    check(red('speed').some((v) => near(v, safety.max_wheel_speed_rad_s * rig.r_W / rig.Rg_W)), `overspeed ${red('speed')}`);
    check(red('slip').some((v) => near(v, safety.max_slip_mps)), `slip trip ${red('slip')}`);
    const slipDefault = (await rest('GET', '/strategies')).json.slip_params.find((p) => p.name === 'detect_mps').default;
    check((lim.slip ?? []).some((l) => l.level === 'yellow' && near(l.v, slipDefault)), `slip detection ${JSON.stringify(lim.slip)}`);
  });

  await test('an out-of-range parameter shows the server error naming the field and starts nothing', async () => {
    await page.selectOption('#strategy', 'constant');
    const spec = specsOf(strategies.find((s) => s.id === 'constant'))[0];
    check(spec, 'constant has no parameter');
    const bad = spec.max + Math.max(1, Math.abs(spec.max));
    await page.$eval('#params-drawer', (d) => { d.open = true; });   // parameters live in a drawer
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
    // ...and the message is at the field, which is scrolled into view
    const atField = await page.$eval(`[id="param-${spec.name}"]`, (i) => i.closest('.param')?.querySelector('.field-error')?.textContent ?? '');
    check(atField.includes(direct.json.error), `message at the field "${atField}"`);
    check(await inViewport(page, `[id="param-${spec.name}"]`), 'the field with the error is not in view');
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
    // A fast paper-dry-wet run lasts ~30 ms on the adaptive plant and the counter is rewritten at
    // most twice a second, so on an idle machine one value may be all the page shows: it must be
    // a live, non-zero count of the run's samples (any value up to the 75,000 the run records).
    check(positive.length >= 1 && Math.max(...positive) <= 75001,
          `sample counter shows no live count (values ${counts.slice(0, 10)})`);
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
      // The CSV starts with a '#' metadata block (docs/data.md), then the header row.
      if (f === 'csv') check((body.toString('utf8').split('\n').find((l) => !l.startsWith('#')) ?? '').split(',').includes('t'), 'CSV header lacks t');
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
      // While it streams: the read-out under the plots is rewritten at most twice a second
      // (every redraw cost a page layout); each plot repaints at most at its cap (painter.js: about
      // a pixel of scroll per repaint, 8–15 Hz), and no faster than the stream brings data.
      const rates = await page.evaluate(async () => {
        const cells = [...document.querySelectorAll('#live-plots .readout td')];
        const writes = new Map();
        const note = (ms) => { for (const m of ms) { const td = m.target.closest?.('td') ?? m.target.parentElement; writes.set(td, (writes.get(td) ?? 0) + 1); } };
        const mo = new MutationObserver(note);
        for (const c of cells) mo.observe(c, { childList: true, characterData: true, subtree: true });
        let draws = 0;
        const u = window.matbench.live.plots[0].u;
        const hook = () => { draws++; };
        u.hooks.draw.push(hook);
        await new Promise((r) => setTimeout(r, 3000));
        note(mo.takeRecords());
        mo.disconnect();
        u.hooks.draw.splice(u.hooks.draw.indexOf(hook), 1);
        return { writesPerCell: Math.max(0, ...writes.values()), draws, hz: window.matbench.live.painter.stats().targets.torque.hz };
      });
      console.log(`# live: ${rates.draws} torque-panel redraws, ${rates.writesPerCell.toFixed(1)} writes of the busiest read-out cell in 3 s`);
      check(rates.hz >= 8 && rates.hz <= 15, `torque panel's repaint cap ${rates.hz} Hz`);
      check(rates.draws >= 1 && rates.draws <= Math.ceil(3 * rates.hz) + 2, `torque panel redrawn ${rates.draws} times in 3 s at a cap of ${rates.hz} Hz`);
      check(rates.writesPerCell <= 7, `a read-out cell rewritten ${rates.writesPerCell} times in 3 s`);
      await shoot(page, 'live');
      await page.evaluate(() => window.scrollTo(0, 0));
      // At 1366×768, Start and the four plots are in the viewport together (no scrolling).
      for (const sel of ['#start', '#plot-torque', '#plot-speed', '#plot-slip', '#plot-mu', '#plot-scatter']) {
        check(await inViewport(page, sel), `${sel} is not inside the 1366×768 viewport`);
      }
    } else {
      console.log(`# note: realtime run #${id} still at t = ${await page.textContent('#st-t')} after 12 s (arming)`);
    }
    await page.click('#abort');
    await waitFor(() => page.$(`#events li[data-kind="run_end"][data-status="aborted"]`), 'run_end aborted', 30000, 200);
    const r = (await rest('GET', `/runs/${id}`)).json;
    eq((r.run ?? r).status, 'aborted', 'status of the aborted run');
    await waitFor(async () => (await page.textContent('#st-run')) === 'none', 'the header to clear the run', 5000);
    // "The rig is busy: run N holds the rig" does not outlive run N
    await waitFor(async () => !/busy/.test(await page.textContent('#start-result')), 'the busy message to go with the run', 5000);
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

  await test('a custom sequence uploads as a file, shows its steps as a table, and a bad step is flagged at its row', async () => {
    const seq = (await rest('GET', '/sequences')).json.sequences.find((x) => x.name === 'paper-dry-wet');
    await page.selectOption('#sequence', '__custom__');
    await page.waitForSelector('#seq-custom:not([hidden])');
    await page.setInputFiles('#seq-file', { name: 'mine.json', mimeType: 'application/json', buffer: Buffer.from(JSON.stringify({ ...seq, name: 'mine' })) });
    await page.waitForSelector('#seq-result[data-kind="ok"]', { timeout: 5000 });
    check(/Phases: dry from 5 s, wet from 35 s, coast from 65 s/.test(await page.textContent('#seq-result')), `validation text: ${await page.textContent('#seq-result')}`);
    const rows = await page.$$eval('#seq-table tbody tr[data-row]', (rs) => rs.map((r) => [...r.cells].map((c) => c.textContent)));
    eq(rows.length, seq.steps.length, 'table rows');
    eq(rows[1][1], '35', 'time of step 1');
    eq(rows[1][2], 'spray', 'action of step 1');
    eq(rows[1][4], 'wet', 'phase of step 1');
    const bad = structuredClone(seq);
    bad.steps[1].rate_Nm_per_s = 5;   // a spray step has no rate: the server names steps[1]
    await page.fill('#seq-json', JSON.stringify(bad, null, 2));
    await page.click('#seq-validate');
    await page.waitForSelector('#seq-table tbody tr.bad[data-row="1"]', { timeout: 5000 });
    const msg = await page.textContent('#seq-table tbody tr.bad[data-row="1"] td.bad');
    const direct = (await rest('POST', '/sequences/validate', bad)).json;
    check(msg.includes(direct.error), `row message "${msg}" vs server "${direct.error}"`);
    eq(await page.locator('#seq-table tbody tr.bad').count(), 1, 'rows flagged');
    await page.selectOption('#sequence', 'paper-dry-wet');
    await page.waitForSelector('#seq-custom', { state: 'hidden' });
  });

  await test('a samples message that reports drops shows "dropped N samples"', async () => {
    // Fed through the page's own message handler in the layout of server/http/hub.h (the real
    // server drops only for a client that cannot keep up, which a test cannot force reliably).
    const shown = await page.evaluate(async () => {
      const live = window.matbench.live;
      const nc = live.channels.length;
      const col = (v) => Array.from({ length: nc }, (_, c) => [c === 0 ? 1000 + v : v]);
      // "dropped" is what this connection lost so far; the page shows what it lost in this run
      // (a run id it has not seen: the count starts from here), 123.
      const sessionSoFar = live.dropped - live.droppedBase;
      live.onMessage(JSON.stringify({ dropped: sessionSoFar + 123, type: 'samples', run: 9999, n: 1, bucket_samples: 10,
        t: [1000], columns: { min: col(0), max: col(0.01) } }));
      live.onMessage(JSON.stringify({ type: 'no_such_type', x: 1 }));   // ignored
      // DOM updates are batched per animation frame: the notice is there one frame later.
      await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
      const d = document.getElementById('live-dropped');
      return d.hidden ? '' : d.textContent;
    });
    check(shown.includes('dropped 123 samples'), `drop notice: "${shown}"`);
    // The health page lists this client's loss beside the server's cumulative counters.
    await page.click('#nav-health');
    await page.waitForSelector('#view-health:not([hidden]) #health-list dt');
    // Query and read in one evaluate: $$eval queries first and evaluates in a second round trip,
    // and the page re-renders the list on every status poll, detaching the queried elements.
    const health = await page.evaluate(() => Object.fromEntries([...document.querySelectorAll('#health-list dt')]
      .map((d) => [d.textContent, d.nextElementSibling.textContent])));
    eq(health['live samples dropped for this client'], String(await page.evaluate(() => window.matbench.live.dropped)), 'health: this client\'s drops');
    check('recorder samples dropped (all runs)' in health, `health rows: ${Object.keys(health)}`);
    await page.click('#health-back');
  });

  await test('a stored run opens from the history with 5 plots drawn from the store, and zooms to full resolution', async () => {
    check(runId !== null, 'no completed run from the earlier tests');
    await page.setViewportSize({ width: 1366, height: 768 });
    await page.selectOption('#f-status', '');
    await page.click(`#runs tbody tr[data-id="${runId}"] button:has-text("Details")`);
    await page.waitForSelector('#view-stored:not([hidden]) #stored-plots[data-samples]', { timeout: 10000 });
    const st = await page.evaluate(() => {
      const s = window.matbench.stored();
      return { sum: s.plots.summary(), b: s.buckets, scatter: s.scatter.drawn, torque: s.plots.panels[0].u.data[1] };
    });
    eq(st.sum.length, 4, 'time panels');
    check(st.sum.every((p) => p.points > 100), `a panel has too few points: ${JSON.stringify(st.sum.map((p) => p.points))}`);
    check(st.scatter.points > 100, `μ–slip view drew ${st.scatter.points} points`);
    eq(st.b.full, false, 'a whole 75 s run is decimated');
    eq(st.b.samples, 75001, 'samples in the whole run (75 s at 1 ms, both ends)');
    // The plot shows what the store holds: the envelope's extremes equal the server's buckets.
    const direct = (await rest('GET', `/runs/${runId}/samples?points=${st.b.points}`)).json;
    const ci = direct.channels.findIndex((c) => c.name === 'torque_ref');
    const maxOf = (a) => Math.max(...a.filter((v) => v !== null));
    eq(maxOf(st.torque), maxOf(direct.max[ci]), 'max torque reference in the plot vs GET samples?points');
    const t0 = await page.evaluate(() => window.matbench.stored().plots.panels[0].u.scales.x);
    check(Math.abs(t0.min - 0) < 1e-9 && Math.abs(t0.max - 75) < 1e-6, `x range ${t0.min}…${t0.max}, expected 0…75`);
    await shoot(page, 'stored');
    // Zoom by dragging across 40 %…50 % of the torque panel: the view and a new fetch follow.
    const over = await page.$('#stored-plots #plot-torque .u-over');
    const box = await over.boundingBox();
    await page.mouse.move(box.x + box.width * 0.4, box.y + box.height / 2);
    await page.mouse.down();
    await page.mouse.move(box.x + box.width * 0.5, box.y + box.height / 2, { steps: 5 });
    await page.mouse.up();
    await waitFor(() => page.evaluate(() => window.matbench.stored().buckets?.from > 1), 'the zoomed fetch', 10000);
    const z = await page.evaluate(() => ({ x: window.matbench.stored().plots.panels[0].u.scales.x, b: window.matbench.stored().buckets }));
    check(Math.abs(z.x.min - 30) < 0.5 && Math.abs(z.x.max - 37.5) < 0.5, `zoomed x range ${z.x.min}…${z.x.max}, expected about 30…37.5`);
    check(Math.abs(z.b.from - z.x.min) < 1e-6 && Math.abs(z.b.to - z.x.max) < 1e-6, 'the fetch is for the visible range');
    // Zoomed in to 0.2 s the server sends every sample: as many as the CSV export of that range.
    await page.evaluate(() => window.matbench.stored().plots.setZoom([10, 10.2]));
    await waitFor(() => page.evaluate(() => window.matbench.stored().buckets?.full === true), 'full resolution', 10000);
    const csv = await (await fetch(`${base}/api/v1/runs/${runId}/samples?format=csv&from=10&to=10.2`)).text();
    const rows = csv.trim().split('\n').filter((l) => !l.startsWith('#')).length - 1;
    eq(await page.evaluate(() => window.matbench.stored().buckets.samples), rows, 'samples drawn at full resolution vs CSV rows');
    check(rows >= 199 && rows <= 201, `CSV rows in 0.2 s: ${rows}`);
    await page.dblclick('#stored-plots #plot-slip .u-over');   // reset
    await waitFor(() => page.evaluate(() => window.matbench.stored().buckets?.full === false), 'the whole run again', 10000);
    // From the keyboard: "+" on a focused panel zooms to 80 % around the middle, "0" resets.
    await page.focus('#stored-plots #plot-mu');
    await page.keyboard.press('+');
    const k = await page.evaluate(() => window.matbench.stored().plots.panels[3].u.scales.x);
    check(Math.abs(k.min - 7.5) < 1e-6 && Math.abs(k.max - 67.5) < 1e-6, `after "+": ${k.min}…${k.max}, expected 7.5…67.5`);
    await page.keyboard.press('0');
    const r = await page.evaluate(() => window.matbench.stored().plots.panels[3].u.scales.x);
    check(Math.abs(r.min) < 1e-9 && Math.abs(r.max - 75) < 1e-6, `after "0": ${r.min}…${r.max}`);
  });

  await test('the μ–slip view draws the sequence\'s dry and wet curves, the curve in force and its peak', async () => {
    const d = await page.evaluate(() => window.matbench.stored().scatter.drawn);
    const names = d.curves.map((c) => c.name);
    check(names.includes('dry') && names.includes('wet'), `curves drawn: ${names}`);
    check(names.some((n) => n.startsWith('in force')), `no curve in force among ${names}`);
    // domain.md §2: the dry curve peaks at μ 0.600 at 0.25 m/s, the wet at 0.250 at 0.35 m/s.
    const dry = d.curves.find((c) => c.name === 'dry'), wet = d.curves.find((c) => c.name === 'wet');
    check(Math.abs(dry.peak.mu - 0.6) < 0.002 && Math.abs(dry.peak.v - 0.25) < 0.02, `dry peak ${JSON.stringify(dry.peak)}`);
    check(Math.abs(wet.peak.mu - 0.25) < 0.002 && Math.abs(wet.peak.v - 0.35) < 0.03, `wet peak ${JSON.stringify(wet.peak)}`);
    check(d.peak && Number.isFinite(d.peak.mu), 'no peak marked');
  });

  await test('a stored run\'s identified curves are drawn in its μ–slip view, apart from the sequence\'s, and its limits are its own', async () => {
    // FLC on paper-dry-wet identifies both phases (docs/analysis.md); a rig override of the
    // drive's rating moves this run's torque limit line.
    const made = await rest('POST', '/runs', { strategy: 'flc', sequence: 'paper-dry-wet', pace: 'fast', seed: 1, rig: { T_rated_W: 25 } });
    eq(made.status, 201, `POST /runs (fast flc): ${made.text}`);
    const id = made.json.id;
    await waitFor(async () => (await rest('GET', `/runs/${id}`)).json?.status === 'completed', 'the flc run to complete', 60000, 250);
    const idr = await rest('POST', `/runs/${id}/identify`, {});
    eq(idr.status, 200, `POST /runs/${id}/identify: ${idr.text.slice(0, 200)}`);
    const stored = (await rest('GET', `/runs/${id}`)).json.identifications;
    await page.evaluate((rid) => { location.hash = `#run/${rid}`; }, id);
    await waitFor(() => page.evaluate((rid) => window.matbench.stored().id === rid
      && window.matbench.stored().scatter.drawn.curves.some((c) => c.name.startsWith('identified')), id), 'identified curves drawn', 10000);
    const d = await page.evaluate(() => window.matbench.stored().scatter.drawn);
    const seqCurves = d.curves.filter((c) => !c.name.startsWith('identified'));
    check(seqCurves.some((c) => c.name === 'dry') && seqCurves.some((c) => c.name === 'wet'), `sequence curves: ${d.curves.map((c) => c.name)}`);
    for (const [phase, fit] of Object.entries(stored)) {
      if (!fit.model) continue;
      const c = d.curves.find((x) => x.name === `identified ${phase}`);
      check(c, `no identified curve for phase ${phase} among ${d.curves.map((x) => x.name)}`);
      check(Math.abs(c.fitted_peak.mu - fit.mu_peak) < 1e-12 && Math.abs(c.fitted_peak.v - fit.v_peak) < 1e-12, `${phase}: marked peak ${JSON.stringify(c.fitted_peak)} vs stored ${fit.mu_peak} @ ${fit.v_peak}`);
      // the drawn curve is the stored model: its sampled peak lies on the fitted one
      check(Math.abs(c.peak.mu - fit.mu_peak) < 0.005, `${phase}: drawn curve peaks at μ ${c.peak.mu}, fit ${fit.mu_peak}`);
      for (const s of seqCurves) check(c.color !== s.color && JSON.stringify(c.dash) !== JSON.stringify(s.dash), `identified ${phase} drawn like ${s.name}`);
    }
    check(d.curves.filter((c) => c.name.startsWith('identified')).length >= 2, 'fewer than two identified curves (dry, wet)');
    const lim = await page.evaluate(() => window.matbench.stored().plots.limits.torque.map((l) => l.v));
    check(lim.includes(25) && lim.includes(-25), `stored run's torque limit lines ${lim}, expected ±25 (its rig)`);
    await shoot(page, 'stored-identified');
  });

  await test('a comparison of three strategies shows bar charts whose values equal GET /comparisons/{id}', async () => {
    await page.click('#nav-compare');
    await page.waitForSelector('#view-compare:not([hidden])');
    for (const s of strategies.map((x) => x.id)) {
      const box = page.locator(`#cmp-strategies input[value="${s}"]`);
      if (['po', 'sg', 'flc'].includes(s)) await box.check(); else await box.uncheck();
    }
    await page.selectOption('#cmp-sequence', 'paper-sim');
    await page.click('#cmp-run');
    await page.waitForSelector('#cmp-result[data-kind="ok"]', { timeout: 60000 });
    const id = Number((await page.evaluate(() => location.hash)).match(/c=(\d+)/)?.[1]);
    check(id > 0, 'the URL does not name the comparison');
    await page.waitForSelector('#cmp-bars rect[data-value]');
    const doc = (await rest('GET', `/comparisons/${id}`)).json;
    eq(doc.results.map((r) => r.strategy).join(','), 'po,sg,flc', 'strategies compared');
    const bars = await page.$$eval('#cmp-bars rect[data-value]', (rs) => rs.map((r) => ({ ...r.dataset })));
    let expected = 0;
    for (const metric of ['search_time_s', 'ripple_pp', 'mu_hat', 'utilisation']) {
      for (const r of doc.results) {
        for (const ph of r.phases) {
          const v = ph[metric];
          const bar = bars.find((b) => b.metric === metric && b.strategy === r.strategy && b.phase === ph.name);
          if (v === null) { check(!bar, `a bar for null ${metric} of ${r.strategy}/${ph.name}`); continue; }
          expected++;
          check(bar, `no bar for ${metric} of ${r.strategy}/${ph.name}`);
          eq(Number(bar.value), v, `${metric} of ${r.strategy}/${ph.name}`);
        }
      }
    }
    eq(bars.length, expected, 'number of bars');
    eq(await page.locator('#cmp-table tbody tr').count(), doc.results.reduce((n, r) => n + r.phases.length, 0), 'table rows');
    const csv = await page.evaluate(() => window.matbench.cmp && window.matbench.cmpCsv());
    const lines = csv.trim().split('\n').filter((l) => !l.startsWith('#'));
    check(lines[0].startsWith('strategy,status,phase,mu_hat'), `CSV header ${lines[0]}`);
    const po1 = lines.find((l) => l.startsWith('po,') && l.split(',')[2] === 'P1').split(',');
    eq(Number(po1[3]), doc.results[0].phases.find((p) => p.name === 'P1').mu_hat, 'CSV μ̂ of po/P1');
    // The shareable URL opens the same page in a fresh tab.
    const p2 = await context.newPage();
    await p2.goto(`${base}/#compare?c=${id}`);
    await p2.waitForSelector('#view-compare:not([hidden]) #cmp-bars rect[data-value]', { timeout: 15000 });
    eq(await p2.locator('#cmp-bars rect[data-value]').count(), bars.length, 'bars on the shared URL');
    await p2.close();
    await shoot(page, 'compare');
    await page.click('#cmp-back');
  });

  await test('the compare page lists the stored comparisons as GET /comparisons does, and opens one', async () => {
    const made = await rest('POST', '/comparisons', { strategies: ['po', { strategy: 'sg', label: 'sg-fast', params: { kp: 10 } }], sequence: 'paper-sim', store_runs: false });
    eq(made.status, 201, `POST /comparisons: ${made.text.slice(0, 200)}`);
    await page.goto(`${base}/#compare`);
    await page.waitForSelector('body[data-ready="true"]');
    await page.waitForSelector(`#cmp-list tbody tr[data-id="${made.json.id}"]`, { timeout: 10000 });
    const listed = (await rest('GET', '/comparisons')).json;
    const rows = await page.$$eval('#cmp-list tbody tr[data-id]', (trs) => trs.map((tr) => [tr.dataset.id, ...[...tr.cells].slice(1, 4).map((c) => c.textContent)]));
    eq(rows.length, listed.comparisons.length, 'rows of the stored comparisons list');
    listed.comparisons.forEach((c, i) => {
      eq(rows[i][0], String(c.id), `row ${i}: id (newest first)`);
      eq(rows[i][1], c.labels.join(', '), `row ${i}: entries`);
      eq(rows[i][3], c.sequence, `row ${i}: sequence`);
    });
    const mine = rows.find((r) => r[0] === String(made.json.id));
    eq(mine[1], 'po, sg-fast', 'entries of the new comparison');
    eq(mine[2], 'po, sg', 'strategies of the new comparison');
    eq(await page.textContent('#cmp-stored-count'), `(${listed.total})`, 'count');
    await page.click(`#cmp-list tbody tr[data-id="${made.json.id}"] button.open`);
    await waitFor(async () => (await page.evaluate(() => location.hash)) === `#compare?c=${made.json.id}`, 'the URL of the opened comparison', 5000);
    await page.waitForSelector(`#cmp-list tbody tr.open[data-id="${made.json.id}"]`);
    const doc = (await rest('GET', `/comparisons/${made.json.id}`)).json;
    await waitFor(async () => (await page.locator('#cmp-bars rect[data-strategy="sg-fast"]').count()) > 0, 'the bars of the opened comparison', 10000);
    const bar = await page.$eval('#cmp-bars rect[data-metric="mu_hat"][data-strategy="sg-fast"]', (r) => ({ ...r.dataset }));
    const ph = doc.results.find((r) => r.label === 'sg-fast').phases.find((p) => p.name === bar.phase);
    eq(Number(bar.value), ph.mu_hat, `μ̂ bar of sg-fast/${bar.phase}`);
  });

  await test('Delete removes a stored comparison from the page and the server, and the list follows', async () => {
    const made = await rest('POST', '/comparisons', { strategies: ['po', 'es'], sequence: 'paper-sim', store_runs: false });
    eq(made.status, 201, 'POST /comparisons');
    const id = made.json.id;
    await page.goto(`${base}/#compare?c=${id}`);
    await page.waitForSelector(`#cmp-list tbody tr.open[data-id="${id}"]`, { timeout: 10000 });
    const before = (await rest('GET', '/comparisons')).json.total;
    await page.click(`#cmp-list tbody tr[data-id="${id}"] button.del`);   // the dialog is accepted
    await page.waitForSelector('#cmp-list-result[data-kind="ok"]', { timeout: 5000 });
    await waitFor(async () => (await page.locator(`#cmp-list tbody tr[data-id="${id}"]`).count()) === 0, 'the row to go', 5000);
    eq((await rest('GET', `/comparisons/${id}`)).status, 404, 'GET of the deleted comparison');
    eq((await rest('GET', '/comparisons')).json.total, before - 1, 'comparisons stored');
    eq(await page.textContent('#cmp-stored-count'), `(${before - 1})`, 'count shown');
    eq(await page.locator('#cmp-bars rect').count(), 0, 'bars of the deleted comparison still shown');
    eq(await page.evaluate(() => location.hash), '#compare', 'URL after deleting the comparison on show');
    await page.click('#cmp-back');
  });

  await test('with authentication on, an operator\'s Delete shows the server\'s refusal and an admin\'s deletes', async () => {
    const db = path.join(tmp, 'auth.db');
    for (const [name, role] of [['olga', 'operator'], ['ada', 'admin']]) {
      const r = spawnSync(bin, ['user', 'add', name, '--role', role, '--db', db], { input: `pw-of-${name}\n`, encoding: 'utf8' });
      eq(r.status, 0, `matbench user add ${name}: ${r.stderr}`);
    }
    const srv = spawn(bin, ['serve', '--port', '0', '--db', db, '--web', path.join(repo, 'web'), '--auth', 'on'], { stdio: ['ignore', 'pipe', 'pipe'] });
    const p = await context.newPage();
    p.on('dialog', (d) => d.accept());
    try {
      const b2 = await new Promise((resolve, reject) => {
        let buf = '';
        srv.on('exit', (c) => reject(new Error(`auth server exited (${c})`)));
        srv.stdout.on('data', (d) => { buf += d; const m = buf.match(/listening on (http:\/\/127\.0\.0\.1:\d+)/); if (m) resolve(m[1]); });
      });
      const login = async (user) => eq((await p.request.post(`${b2}/api/v1/login`, { data: { user, password: `pw-of-${user}` } })).status(), 200, `login ${user}`);
      await login('olga');
      const made = await p.request.post(`${b2}/api/v1/comparisons`, { data: { strategies: ['po', 'sg'], sequence: 'paper-sim', store_runs: false } });
      eq(made.status(), 201, 'POST /comparisons as an operator');
      const id = (await made.json()).id;
      const refusal = await p.request.delete(`${b2}/api/v1/comparisons/${id}`);
      eq(refusal.status(), 403, 'DELETE /comparisons/{id} as an operator');
      const msg = (await refusal.json()).error;
      await p.goto(`${b2}/#compare`);
      await p.waitForSelector(`#cmp-list tbody tr[data-id="${id}"]`, { timeout: 15000 });
      check(/admin/.test(await p.getAttribute(`#cmp-list tbody tr[data-id="${id}"] button.del`, 'title') ?? ''), 'the Delete button does not say it needs the admin role');
      await p.click(`#cmp-list tbody tr[data-id="${id}"] button.del`);
      await p.waitForSelector('#cmp-list-result[data-kind="error"]', { timeout: 5000 });
      const shown = await p.textContent('#cmp-list-result');
      check(shown.includes(msg), `the page shows "${shown}", not the server's "${msg}"`);
      eq((await p.request.get(`${b2}/api/v1/comparisons/${id}`)).status(), 200, 'the comparison after the refused delete');
      await login('ada');
      await p.reload();
      await p.waitForSelector(`#cmp-list tbody tr[data-id="${id}"]`, { timeout: 15000 });
      await p.click(`#cmp-list tbody tr[data-id="${id}"] button.del`);
      await p.waitForSelector('#cmp-list-result[data-kind="ok"]', { timeout: 5000 });
      eq((await p.request.get(`${b2}/api/v1/comparisons/${id}`)).status(), 404, 'the comparison after the admin\'s delete');
      eq(await p.locator(`#cmp-list tbody tr[data-id="${id}"]`).count(), 0, 'row of the deleted comparison');
    } finally {
      await p.close();
      srv.kill('SIGTERM');
      await new Promise((r) => (srv.exitCode !== null ? r() : srv.once('exit', r)));
    }
  });

  await test('runs selected in the history compare in the browser: bars equal their stored metrics, traces overlaid', async () => {
    const made = await rest('POST', '/runs', { strategy: 'sg', sequence: 'paper-dry-wet', pace: 'fast', seed: 2 });
    eq(made.status, 201, 'POST /runs (fast sg)');
    const other = made.json.id;
    await waitFor(async () => (await rest('GET', `/runs/${other}`)).json?.status === 'completed', 'the sg run to complete', 60000, 250);
    await page.click('#hist-refresh');
    for (const id of [runId, other]) {
      const box = page.locator(`#runs tbody tr[data-id="${id}"] input.sel`);
      await waitFor(async () => (await box.count()) === 1, `history row ${id}`, 5000);
      await box.check();
    }
    await page.click('#hist-compare');
    await page.waitForSelector('#view-compare:not([hidden]) #cmp-bars rect[data-value]');
    check(new RegExp(`runs=${Math.min(runId, other)},${Math.max(runId, other)}`).test(await page.evaluate(() => location.hash)), 'shareable URL of the selection');
    const bars = await page.$$eval('#cmp-bars rect[data-value]', (rs) => rs.map((r) => ({ ...r.dataset })));
    for (const id of [runId, other]) {
      const run = (await rest('GET', `/runs/${id}`)).json;
      for (const ph of run.metrics) {
        const bar = bars.find((b) => b.metric === 'mu_hat' && b.strategy === `${run.strategy} #${id}` && b.phase === ph.name);
        check(bar, `no μ̂ bar for run ${id} phase ${ph.name}`);
        eq(Number(bar.value), ph.mu_hat, `μ̂ bar of run ${id} phase ${ph.name}`);
      }
    }
    await page.waitForSelector('#cmp-trace .uplot', { timeout: 10000 });
    eq(await page.evaluate(() => window.matbench.cmp.trace.series.length), 3, 'trace series (t + two runs)');
    for (const id of [runId, other]) await page.locator(`#runs tbody tr[data-id="${id}"] input.sel`).uncheck();
    await page.click('#cmp-back');
  });

  await test('a second page follows a run started by the first (header, read-only form, live history row)', async () => {
    const p2 = await context.newPage();
    p2.on('pageerror', (e) => pageErrors.push(`page 2: ${e}`));
    await p2.setViewportSize({ width: 1366, height: 768 });
    await p2.goto(base + '/');
    await p2.waitForSelector('body[data-ready="true"]');
    await p2.waitForSelector('#st-link[data-link="up"]');
    await page.selectOption('#strategy', 'po');
    await page.selectOption('#sequence', 'paper-dry-wet');
    await page.selectOption('#pace', 'realtime');
    await page.fill('#seed', '5');
    await page.click('#start');
    await page.waitForSelector('#start-result[data-kind="ok"]', { timeout: 10000 });
    const id = Number((await page.textContent('#start-result')).match(/#(\d+)/)[1]);
    await waitFor(async () => (await p2.textContent('#st-run')) === `#${id}`, 'page 2 header to show the run', 5000);
    await waitFor(async () => (await p2.textContent('#st-strategy')) === 'po', 'page 2 header strategy', 5000);
    await waitFor(async () => (await p2.textContent('#st-sequence')) === 'paper-dry-wet', 'page 2 header sequence', 5000);
    await waitFor(() => p2.$eval('#run-fields', (f) => f.disabled), 'page 2 form read-only', 5000);
    eq(await p2.inputValue('#strategy'), 'po', 'page 2 strategy field');
    eq(await p2.inputValue('#seed'), '5', 'page 2 seed field');
    const row = p2.locator(`#runs tbody tr[data-id="${id}"]`);
    await waitFor(async () => (await row.count()) === 1, 'page 2 history row', 5000);
    await waitFor(async () => /arming|running/.test(await row.locator('td.st .badge').first().textContent()), 'page 2 row state', 5000);
    check(await row.locator('button:has-text("Delete")').isDisabled(), 'Delete enabled on the active run');
    // the starting page's own row is live too (not "queued" for the whole run)
    const own = page.locator(`#runs tbody tr[data-id="${id}"] td.st .badge`).first();
    await waitFor(async () => /arming|running/.test(await own.textContent()), 'page 1 row state', 5000);
    await p2.waitForFunction((rid) => window.matbench.live.runId === rid, id, { timeout: 15000 });
    await page.click('#abort');
    await waitFor(async () => (await p2.textContent('#st-run')) === 'none', 'page 2 header to clear', 15000);
    // the reply "Abort requested for run #N." goes with the run
    await waitFor(async () => (await page.isHidden('#banner')) || !(await page.textContent('#banner')).includes(`run #${id}`), 'the abort reply to go with the run', 5000);
    await waitFor(() => p2.$eval('#run-fields', (f) => !f.disabled), 'page 2 form editable again', 5000);
    await p2.close();
  });

  await test('E-STOP is accepted with no run and the page made no off-site request', async () => {
    check(await page.isEnabled('#estop'), 'E-STOP disabled');
    await page.click('#estop');
    const banner = page.locator('.alarm[data-kind="estop"]');
    await banner.waitFor({ timeout: 5000 });
    // the alarm banner is the one entry: no second "E-STOP sent" line under it
    check(await page.isHidden('#banner') || !/E-STOP/.test(await page.textContent('#banner')), `a second E-STOP line: ${await page.textContent('#banner')}`);
    // and the server took it: the rig is in its safe state
    const st = (await rest('GET', '/status')).json;
    eq(st.rig.state, 'safe_stopped', 'rig state after the E-STOP button');
    eq(offsite.length, 0, `off-site requests ${offsite.join(' ')}`);
    eq(pageErrors.length, 0, `page errors ${pageErrors.join(' | ')}`);
  });
  await test('an E-STOP (Esc) raises a banner that stays until acknowledged; Start is refused until Reset', async () => {
    await page.setViewportSize({ width: 1366, height: 768 });
    await page.evaluate(() => window.scrollTo(0, 0));
    // The E-STOP of the previous test may have latched the interlock: Reset clears it.
    if (await page.isVisible('#interlock')) {
      await page.click('#reset');
      await page.waitForSelector('#interlock', { state: 'hidden', timeout: 5000 });
    }
    await acknowledgeAll(page);   // the earlier test's E-STOP banner
    await page.selectOption('#strategy', 'constant');
    await page.selectOption('#sequence', 'paper-dry-wet');
    await page.selectOption('#pace', 'realtime');
    await waitFor(() => page.isEnabled('#start'), 'Start enabled', 5000);
    await page.click('#start');
    await page.waitForSelector('#start-result[data-kind="ok"]', { timeout: 10000 });
    const id = Number((await page.textContent('#start-result')).match(/#(\d+)/)[1]);
    await waitFor(async () => (await page.textContent('#st-run')) === `#${id}`, 'the header to show the run', 10000);
    await page.locator('body').press('Escape');   // the global shortcut
    await page.waitForSelector('.alarm[data-kind="estop"]', { timeout: 5000 });
    await waitFor(async () => (await rest('GET', `/runs/${id}`)).json?.status === 'aborted', 'the run to end aborted', 10000);
    const st = (await rest('GET', '/status')).json;
    eq(st.interlock?.latched, true, 'server interlock after the E-STOP');
    await page.waitForSelector('#interlock:not([hidden])', { timeout: 5000 });
    // One incident, one entry: the console's "sent", the server's alarm, the run's end and the
    // latch are one banner that says E-STOP once and the interlock once.
    await page.waitForTimeout(1000);
    const alarms = await page.$$eval('.alarm .what', (ws) => ws.map((w) => w.textContent));
    eq(alarms.length, 1, `banners after one E-STOP (${JSON.stringify(alarms)})`);
    eq((alarms[0].match(/E-STOP/g) ?? []).length, 1, `"E-STOP" in "${alarms[0]}"`);
    check((alarms[0].match(/interlock/gi) ?? []).length <= 1, `the interlock repeated in "${alarms[0]}"`);
    check(alarms[0].includes(`run #${id}`), `the banner does not name run #${id}: "${alarms[0]}"`);
    // ...and no green "Run #N started." under the red interlock box
    const res = await page.$eval('#start-result', (e) => ({ text: e.textContent, kind: e.dataset.kind }));
    check(!/started/.test(res.text) && res.kind !== 'ok', `start result after the E-STOP: ${JSON.stringify(res)}`);
    check(await page.isDisabled('#start'), 'Start enabled while interlocked');
    check(/interlocked/i.test(await page.textContent('#start')), `Start does not say why: ${await page.textContent('#start')}`);
    const direct = await rest('POST', '/runs', { strategy: 'constant', sequence: 'paper-dry-wet', pace: 'fast' });
    eq(direct.status, 409, 'POST /runs while interlocked');
    eq(direct.json?.field, 'interlock', 'field of the refusal');
    await shoot(page, 'alarm');
    await page.click('#reset');
    await page.waitForSelector('#interlock', { state: 'hidden', timeout: 5000 });
    await waitFor(() => page.isEnabled('#start'), 'Start enabled after Reset', 5000);
    eq((await rest('GET', '/status')).json.interlock?.latched, false, 'server interlock after Reset');
    // the banner stays until acknowledged, Reset or not
    const n = await page.locator('.alarm').count();
    check(n >= 1, 'the E-STOP banner went away without an acknowledgement');
    await acknowledgeAll(page);
    eq(await page.locator('.alarm').count(), 0, 'banners after acknowledging');
  });

  await test('a fault (slip_watchdog) raises a banner with its reason, interlocks the rig with the alarm name, and Reset clears it', async () => {
    // 100 N of normal force and 20 N·m: the wheel spins up before slip control engages at 2 m/s,
    // the drive's speed band holds it at 2 m/s of slip, and after 2 s the slip watchdog trips.
    const seq = (await rest('GET', '/sequences')).json.sequences.find((x) => x.name === 'paper-dry-wet');
    const bad = structuredClone(seq);
    bad.name = 'runaway'; bad.normal_force_N = 100;
    Object.assign(bad.steps[0], { target_Nm: 20, rate_Nm_per_s: 50 });
    const made = await rest('POST', '/runs', { strategy: 'constant', sequence: bad, pace: 'fast', params: { v_slip_ref: 3.0, detect_mps: 2.0 } });
    eq(made.status, 201, `POST /runs: ${made.text}`);
    const banner = page.locator('.alarm[data-kind="fault"]', { hasText: 'slip_watchdog' });
    await banner.waitFor({ timeout: 15000 });
    check((await banner.textContent()).includes(`run #${made.json.id}`), `banner does not name the run: ${await banner.textContent()}`);
    eq((await rest('GET', `/runs/${made.json.id}`)).json.status, 'faulted', 'status of the run');
    await page.waitForSelector('#interlock:not([hidden])', { timeout: 5000 });
    check(/slip_watchdog/.test(await page.textContent('#interlock-text')), `interlock reason: ${await page.textContent('#interlock-text')}`);
    check(await page.isDisabled('#start'), 'Start enabled after a fault');
    await page.click('#reset');
    await page.waitForSelector('#interlock', { state: 'hidden', timeout: 5000 });
    check(await banner.isVisible(), 'the fault banner went without an acknowledgement');
    await banner.locator('button.ack').click();
    await waitFor(async () => (await banner.count()) === 0, 'the fault banner to go once acknowledged', 3000);
    await acknowledgeAll(page);
  });

  await test('killing the server turns the state to unknown within 1 s, and the page recovers after restart', async () => {
    await page.setViewportSize({ width: 1366, height: 768 });
    await page.selectOption('#pace', 'realtime');
    await page.click('#start');
    await page.waitForSelector('#start-result[data-kind="ok"]', { timeout: 10000 });
    const id = Number((await page.textContent('#start-result')).match(/#(\d+)/)[1]);
    await waitFor(async () => (await page.textContent('#st-run')) === `#${id}`, 'the header to show the run', 10000);
    const port = new URL(base).port;
    const gone = new Promise((r) => server.once('exit', r));
    server.killedOnPurpose = true;
    const t0 = Date.now();
    server.kill('SIGKILL');
    await gone;
    await page.waitForSelector('#st-state[data-state="unknown"]', { timeout: 3000 });
    const ms = Date.now() - t0;
    console.log(`# state unknown ${ms} ms after the kill`);
    check(ms <= 1000, `state turned unknown only after ${ms} ms`);
    eq(await page.textContent('#st-state'), 'unknown — connection lost', 'state text');
    check(await page.isDisabled('#abort'), 'Abort enabled with the link lost');
    check(await page.isDisabled('#start'), 'Start enabled with the link lost');
    await page.click('#estop');   // still sends, and says it could not
    await page.waitForSelector('.alarm[data-kind="estop"]:has-text("could NOT be delivered")', { timeout: 5000 });
    base = await startServer(Number(port));
    await page.waitForSelector('#st-link[data-link="up"]', { timeout: 10000 });
    await waitFor(async () => (await page.getAttribute('#st-state', 'data-state')) !== 'unknown', 'the state to come back', 5000);
    eq(await page.textContent('#st-run'), 'none', 'active run after the restart');
    await waitFor(async () => (await page.textContent('#live-run')) === 'no run', 'the live panel to drop the dead run', 5000);
    eq(await page.evaluate(() => window.matbench.live.ring.len), 0, 'live points of the dead run kept');
    const r = (await rest('GET', `/runs/${id}`)).json;
    eq(r.status, 'interrupted', 'status of the run the kill cut short');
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
