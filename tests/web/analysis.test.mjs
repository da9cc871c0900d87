#!/usr/bin/env node
// Browser test of the console's run page, drive link and sweep page (issues 7, 11, 12)
// against the real `matbench serve`.
//
//   node tests/web/analysis.test.mjs [MATBENCH_BIN]
//
// Before the server starts, `matbench sweep run` stores a small sweep in the temporary
// database. Then, in headless Chromium (/usr/bin/chromium through playwright-core): a run's
// verdicts and criteria equal GET /runs/{id}; the start form's test record reaches the run
// and its notes are edited on the run page (PATCH, kept in the events); Identify shows its
// progress and each phase's fit, equal to what the server stored, and exposes it to other
// modules; the report link serves the HTML report; the header's drive link says "sim"; the
// sweep page lists the sweep, plots every job with each strategy's Pareto front and starts a
// run with a point's parameters in one click. Last, against `matbench emulate` and a second
// `serve --rig can:unix:…`: the drive link follows the nodes and the live `link` event of a
// bus-off, and a CAN run's page links its traffic log. Exit code 0 only if every check
// passed; the last line is `analysis-web: N passed, M failed`.
import { spawn, spawnSync } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
const bin = path.resolve(process.argv[2] || process.env.MATBENCH_BIN || path.join(repo, 'build/server/matbench'));
const require = createRequire(path.join(repo, 'web/package.json'));
const { chromium } = require('playwright-core');

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'matbench-web-analysis-'));
const procs = [];
const serverLog = [];
let context = null, passed = 0, failed = 0;

class Fail extends Error {}
function check(cond, what) { if (!cond) throw new Fail(what); }
function eq(a, b, what) { if (a !== b) throw new Fail(`${what}: expected ${JSON.stringify(b)}, got ${JSON.stringify(a)}`); }
// What the page prints for a number: util.js fmt(v, digits).
const fmt = (v, d = 3) => (v === null || v === undefined || (typeof v === 'number' && !Number.isFinite(v))
  ? '–' : typeof v === 'number' ? Number(v.toPrecision(d)).toString() : String(v));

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

// Starts `matbench ARGS…` and resolves with the first match of `ready` on its stdout.
function start(args, ready, what) {
  return new Promise((resolve, reject) => {
    const p = spawn(bin, args, { stdio: ['ignore', 'pipe', 'pipe'] });
    procs.push(p);
    let buf = '';
    const timer = setTimeout(() => reject(new Error(`${what}: no ready line in 30 s`)), 30000);
    p.on('error', (e) => { clearTimeout(timer); reject(new Error(`cannot start ${bin}: ${e.message}`)); });
    p.on('exit', (code, sig) => {
      serverLog.push(`[${what} exited code=${code} signal=${sig}]\n`);
      if (!p.killedOnPurpose) { clearTimeout(timer); reject(new Error(`${what} exited early (code ${code})`)); }
    });
    p.stderr.on('data', (d) => serverLog.push(`${what}: ${d}`));
    p.stdout.on('data', (d) => {
      buf += String(d);
      const m = buf.match(ready);
      if (m) { clearTimeout(timer); resolve({ proc: p, match: m }); }
    });
  });
}

async function stop(p) {
  if (!p || p.exitCode !== null || p.signalCode !== null) return;
  p.killedOnPurpose = true;
  const gone = new Promise((r) => p.once('exit', r));
  p.kill('SIGTERM');
  const t = setTimeout(() => p.kill('SIGKILL'), 5000);
  await gone;
  clearTimeout(t);
}

function restAt(base) {
  return async (method, p, body) => {
    const r = await fetch(base + '/api/v1' + p, {
      method, headers: body ? { 'Content-Type': 'application/json' } : {}, body: body ? JSON.stringify(body) : undefined,
    });
    const text = await r.text();
    let json = null;
    try { json = JSON.parse(text); } catch { /* not JSON */ }
    return { status: r.status, json, text, type: r.headers.get('content-type') ?? '' };
  };
}

async function waitFor(fn, what, timeoutMs = 30000, everyMs = 100) {
  const t0 = Date.now();
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() - t0 > timeoutMs) throw new Fail(`timed out after ${timeoutMs} ms waiting for ${what}`);
    await new Promise((r) => setTimeout(r, everyMs));
  }
}

const FINAL = new Set(['completed', 'aborted', 'faulted', 'interrupted']);
async function waitFinal(rest, id, timeoutMs = 120000) {
  return waitFor(async () => { const r = await rest('GET', `/runs/${id}`); return FINAL.has(r.json?.status) && r.json; },
    `run ${id} to end`, timeoutMs, 200);
}

function sequence(name) {
  const r = spawnSync(bin, ['sequences', name], { encoding: 'utf8' });
  if (r.status !== 0) throw new Error(`matbench sequences ${name}: ${r.stderr}`);
  return JSON.parse(r.stdout);
}

// paper-dry-wet with a passing and a failing criterion (FLC, seed 1: dry utilisation 0.999,
// wet ripple_pp 0.074 > 0.05), as tests/analysis uses it.
function criteriaSequence() {
  const seq = sequence('paper-dry-wet');
  seq.name = 'criteria';
  for (const st of seq.steps) {
    if (st.phase === 'dry') st.criteria = [{ metric: 'utilisation', min: 0.97 }];
    if (st.phase === 'wet') st.criteria = [{ metric: 'ripple_pp', max: 0.05 }];
  }
  return seq;
}

// Each strategy's jobs that no other job of the strategy beats in all three objectives.
function expectedFront(points, phase, quality) {
  const pts = [];
  for (const p of points) {
    const m = (p.phases ?? []).find((x) => x.name === phase);
    const q = m?.[quality], s = m?.search_time_s, r = m?.ripple_pp;
    if (p.run_id && [q, s, r].every((v) => typeof v === 'number')) pts.push({ job: p.job, st: p.strategy, q, s, r });
  }
  const front = pts.filter((a) => !pts.some((b) => b !== a && b.st === a.st && b.q >= a.q && b.s <= a.s && b.r <= a.r &&
    (b.q > a.q || b.s < a.s || b.r < a.r)));
  return { plotted: pts.length, front: front.map((p) => p.job).sort((a, b) => a - b) };
}

function pageErrorsOf(page, into, label) {
  page.on('pageerror', (e) => into.push(`${label}: ${e}`));
  page.on('console', (m) => { if (m.type() === 'error' && !/Failed to load resource/.test(m.text())) into.push(`${label} console: ${m.text()}`); });
  page.on('dialog', (d) => d.accept());
}

async function main() {
  // A stored sweep: 2 strategies x 2 kp values x 2 seeds on paper-sim = 8 jobs.
  const db = path.join(tmp, 't.db');
  const spec = path.join(tmp, 'spec.json');
  fs.writeFileSync(spec, JSON.stringify({ strategies: ['po', 'flc'], params: { kp: [6, 9] }, sampling: 'grid',
    sequences: ['paper-sim'], seeds: [1, 2] }));
  const sw = spawnSync(bin, ['sweep', 'run', spec, '--out', path.join(tmp, 'sweep'), '--db', db, '--jobs', '2', '--quiet'],
    { encoding: 'utf8', timeout: 300000 });
  if (sw.status !== 0) throw new Error(`matbench sweep run: ${sw.stderr}`);

  const { match } = await start(['serve', '--port', '0', '--db', db, '--web', path.join(repo, 'web')],
    /listening on (http:\/\/127\.0\.0\.1:\d+)/, 'serve');
  const base = match[1];
  const rest = restAt(base);

  context = await chromium.launchPersistentContext(path.join(tmp, 'profile'), {
    executablePath: '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-quic',
      '--no-first-run', '--disable-component-update', '--disable-sync'],
    viewport: { width: 1400, height: 1000 },
  });
  const page = context.pages()[0] ?? await context.newPage();
  const pageErrors = [];
  pageErrorsOf(page, pageErrors, 'page');
  await page.goto(base + '/');
  await page.waitForSelector('body[data-ready="true"]', { timeout: 20000 });

  // The FLC criteria run the verdict, identification and report checks share.
  const created = await rest('POST', '/runs', { strategy: 'flc', sequence: criteriaSequence(), pace: 'fast', seed: 1 });
  eq(created.status, 201, `POST /runs: ${created.text}`);
  const flc = await waitFinal(rest, created.json.id);

  const openRun = async (id) => {
    await page.evaluate((h) => { location.hash = h; }, `#run/${id}`);
    await page.waitForFunction((i) => document.querySelector('#details')?.dataset.id === String(i) &&
      document.querySelector('#det-verdicts') && !document.querySelector('#det-record').hidden, id, { timeout: 15000 });
  };

  await test('the run page shows the verdict, each phase\'s and each criterion\'s, equal to GET /runs/{id}', async () => {
    eq(flc.verdict, 'fail', 'REST verdict of the criteria run');
    await openRun(flc.id);
    eq(await page.$eval('#det-verdict [data-verdict]', (e) => e.dataset.verdict), 'fail', 'overall verdict badge');
    let n = 0;
    for (const ph of flc.phases) {
      for (const c of ph.criteria ?? []) {
        const row = await page.$(`#criteria tbody tr[data-phase="${ph.name}"][data-metric="${c.metric}"]`);
        check(row, `criteria row ${ph.name}/${c.metric}`);
        eq(await row.getAttribute('data-verdict'), c.verdict, `${ph.name}/${c.metric} verdict`);
        const cells = await row.$$eval('td', (tds) => tds.map((t) => t.textContent));
        eq(cells.at(-2), fmt(c.value, 4), `${ph.name}/${c.metric} value`);
        eq(cells.at(-3), c.min !== undefined ? `≥ ${fmt(c.min, 4)}` : `≤ ${fmt(c.max, 4)}`, `${ph.name}/${c.metric} limit`);
        n++;
      }
    }
    eq(n, 2, 'criteria rows compared');
    eq(await page.$eval('#criteria tbody tr[data-phase="dry"] [data-verdict]', (e) => e.dataset.verdict), 'pass', 'dry phase verdict');
    eq(await page.$eval('#criteria tbody tr[data-phase="wet"] [data-verdict]', (e) => e.dataset.verdict), 'fail', 'wet phase verdict');
    // A run without criteria says it has no verdict.
    const plain = await rest('POST', '/runs', { strategy: 'constant', sequence: 'paper-dry-wet', pace: 'fast' });
    await waitFinal(rest, plain.json.id);
    await openRun(plain.json.id);
    eq(await page.$eval('#det-verdict [data-verdict]', (e) => e.dataset.verdict), '', 'no verdict badge');
    check(/no criteria/.test(await page.$eval('#criteria-none', (e) => e.textContent)), 'the no-criteria note');
    // The history filters by verdict and shows it.
    await page.selectOption('#f-verdict', 'fail');
    await waitFor(async () => (await page.$$eval('#runs tbody tr[data-id]', (r) => r.map((x) => Number(x.dataset.id)))).join() === String(flc.id),
      'history filtered to the failing run');
    eq(await page.$eval(`#runs tbody tr[data-id="${flc.id}"] td.st [data-verdict]`, (e) => e.dataset.verdict), 'fail', 'verdict badge in the history');
    await page.selectOption('#f-verdict', '');
  });

  await test('the start form\'s test record reaches the run; its notes are edited on the run page and kept', async () => {
    await page.evaluate(() => { location.hash = ''; });
    await page.selectOption('#strategy', 'constant');
    await page.selectOption('#sequence', 'paper-dry-wet');
    await page.selectOption('#pace', 'fast');
    await page.click('#record-fields summary');
    // A bad field first: the server's message names it and nothing starts.
    const before = (await rest('GET', '/runs?limit=1')).json.total;
    await page.fill('#rec-tags', `ok, ${'x'.repeat(101)}`);
    await page.click('#start');
    await waitFor(() => page.$eval('#start-result', (e) => /Not started/.test(e.textContent)), 'the refusal');
    const refusal = await page.$eval('#start-result', (e) => e.textContent);
    check(/\[tags\[1\]\]/.test(refusal), `the refusal names tags[1]: ${refusal}`);
    eq((await rest('GET', '/runs?limit=1')).json.total, before, 'runs after a refused start');
    await page.fill('#rec-specimen', 'W7/R2');
    await page.fill('#rec-operator', 'Ana');
    await page.fill('#rec-tags', 'wet, issue12 ,');
    await page.fill('#rec-notes', 'first notes');
    await page.click('#start');
    // A fast run may end (~30 ms) before a poll sees "started": its end line names it too.
    const text = await waitFor(() => page.$eval('#start-result', (e) => (/Run #\d+ (started|ended)/.test(e.textContent) ? e.textContent : null)), 'the start');
    const id = Number(/#(\d+)/.exec(text)[1]);
    const run = await waitFinal(rest, id);
    eq(JSON.stringify([run.specimen, run.operator, run.notes, run.tags]), JSON.stringify(['W7/R2', 'Ana', 'first notes', ['wet', 'issue12']]), 'record stored');
    // The history finds it by its record.
    await page.fill('#f-q', 'w7/r2');
    await waitFor(async () => (await page.$$eval('#runs tbody tr[data-id]', (r) => r.map((x) => Number(x.dataset.id)))).join() === String(id),
      'history searched by specimen');
    await page.fill('#f-q', '');
    await openRun(id);
    eq(await page.$eval('#record-meta [data-key="specimen"]', (e) => e.textContent), 'W7/R2', 'specimen shown');
    eq(await page.$eval('#record-meta [data-key="operator"]', (e) => e.textContent), 'Ana', 'operator shown');
    eq(await page.$$eval('#record-meta [data-key="tags"] .tag', (t) => t.map((x) => x.textContent).join('|')), 'wet|issue12', 'tags shown');
    eq(await page.inputValue('#record-notes'), 'first notes', 'notes in the editor');
    await page.fill('#record-notes', 'wheel re-profiled');
    await page.click('#record-save');
    await waitFor(() => page.$eval('#record-result', (e) => e.dataset.kind === 'ok'), 'notes saved');
    const after = (await rest('GET', `/runs/${id}`)).json;
    eq(after.notes, 'wheel re-profiled', 'notes stored');
    const edits = after.events.filter((e) => e.type === 'notes_edited');
    eq(JSON.stringify([edits.at(-1)?.data?.old, edits.at(-1)?.data?.new]), JSON.stringify(['first notes', 'wheel re-profiled']), 'notes_edited event');
    eq(await page.$$eval('#record-edits li', (l) => l.length), 1, 'edits listed');
    eq(await page.$eval('#record-edits li ins', (e) => e.textContent), 'wheel re-profiled', 'edit shown');
  });

  await test('Identify shows its progress and each phase\'s fit, equal to the stored one, and exposes it', async () => {
    await openRun(flc.id);
    eq(await page.$eval('#identify', (b) => b.disabled), false, 'Identify enabled on an ended run');
    // Listen on the page's own event bus (the module instance app.js uses).
    await page.evaluate(async () => {
      const { on } = await import('/js/util.js');
      window.__identified = [];
      on('identified', (id, byPhase) => window.__identified.push({ id, phases: Object.keys(byPhase) }));
    });
    const busy = await page.evaluate(() => {
      document.querySelector('#identify').click();
      return { progress: !document.querySelector('#identify-progress').hidden, disabled: document.querySelector('#identify').disabled };
    });
    check(busy.progress && busy.disabled, `progress shown and button disabled while fitting (${JSON.stringify(busy)})`);
    await waitFor(() => page.$eval('#identify-status', (e) => /Identified \d+ of \d+ phases/.test(e.textContent)), 'the fit', 60000);
    eq(await page.$eval('#identify-progress', (e) => e.hidden), true, 'progress hidden after the fit');
    const stored = (await rest('GET', `/runs/${flc.id}`)).json.identifications;
    for (const ph of ['dry', 'wet']) {
      check(stored[ph], `stored identification of ${ph}`);
      const cell = await page.$eval(`#identify-table tr[data-phase="${ph}"] [data-key="mu_peak"]`, (e) => e.textContent);
      eq(cell, fmt(stored[ph].mu_peak, 4), `${ph} μ peak shown`);
      const vp = await page.$eval(`#identify-table tr[data-phase="${ph}"] [data-key="v_peak"]`, (e) => e.textContent);
      eq(vp, fmt(stored[ph].v_peak, 4), `${ph} v peak shown`);
    }
    // Every phase the fit returned has a row: fitted ones as stored, the others saying why not.
    const [, nOk, nAll] = /Identified (\d+) of (\d+) phases/.exec(await page.$eval('#identify-status', (e) => e.textContent)).map(Number);
    eq(nOk, Object.keys(stored).length, 'phases identified (status line vs store)');
    eq(await page.$$eval('#identify-table tbody tr', (r) => r.length), nAll, 'rows of the identification table');
    eq(await page.$$eval('#identify-table tbody tr:not(.not-identified)', (r) => r.length), nOk, 'fitted rows');
    const exposed = await page.evaluate((id) => window.matbench.identified(id), flc.id);
    eq(exposed?.dry?.mu_peak, stored.dry.mu_peak, 'window.matbench.identified(id).dry');
    eq(JSON.stringify(exposed.dry.model), JSON.stringify(stored.dry.model), 'exposed model object');
    const events = await page.evaluate(() => window.__identified);
    check(events.some((e) => e.id === flc.id && e.phases.includes('dry') && e.phases.includes('wet')), `identified event (${JSON.stringify(events)})`);
    // Reopening the run reads the stored fits back (and tells the bus again).
    await page.evaluate(() => { location.hash = ''; });
    await openRun(flc.id);
    await page.waitForSelector('#identify-table tr[data-phase="dry"]');
    // The table may still be the one drawn before: wait for the event itself, not for a row.
    await waitFor(() => page.evaluate((n) => window.__identified.length > n, events.length), 'identified event on reopening', 10000);
  });

  await test('the run page links the HTML report, which opens with no network and no errors', async () => {
    await openRun(flc.id);
    const href = await page.$eval('#report-link', (a) => a.getAttribute('href'));
    eq(href, `/api/v1/runs/${flc.id}/report`, 'report link');
    const r = await rest('GET', `/runs/${flc.id}/report`);
    eq(r.status, 200, 'GET report');
    check(r.type.startsWith('text/html'), `content type ${r.type}`);
    const p2 = await context.newPage();
    const errs = [], requests = [];
    pageErrorsOf(p2, errs, 'report');
    p2.on('request', (q) => requests.push(q.url()));
    await p2.goto(base + href);
    const cells = await p2.$$eval('td[data-metric]', (t) => t.length);
    // One cell per metric field (server/core/metrics.h kMetricFields: 16 since probe_share) per phase.
    eq(cells, 16 * flc.phases.length, 'metric cells in the report');
    eq(await p2.$eval('#verdict', (e) => e.className), 'fail', 'report verdict');
    await p2.close();
    eq(errs.length, 0, `report page errors ${errs.join('; ')}`);
    const others = requests.filter((u) => u !== base + href && !/\/favicon\.ico$/.test(u));
    eq(others.length, 0, `requests of the report page besides itself: ${others.join(', ')}`);
    check(!(await page.$('#canlog-link')), 'no CAN log link on a simulated run');
  });

  await test('the header\'s drive link says sim on the simulated rig', async () => {
    const st = (await rest('GET', '/status')).json;
    eq(st.rig.link?.state, 'sim', 'GET /status rig.link.state');
    await waitFor(() => page.$eval('#st-drive', (e) => e.dataset.linkState === 'sim'), 'the drive link field');
    eq(await page.$eval('#st-drive', (e) => e.textContent), 'sim', 'drive link text');
  });

  await test('the sweep page lists the sweep, plots every job with each strategy\'s Pareto front, and starts a run with a point', async () => {
    const list = (await rest('GET', '/sweeps')).json;
    eq(list.total, 1, 'stored sweeps');
    const sweep = (await rest('GET', `/sweeps/${list.sweeps[0].id}`)).json;
    await page.click('#nav-sweeps');
    await page.waitForSelector(`#sweep-list tbody tr[data-id="${sweep.id}"]`);
    check(!(await page.$eval('#view-sweeps', (e) => e.hidden)), 'the sweep view shown');
    await page.click(`#sweep-list tbody tr[data-id="${sweep.id}"] button`);
    await page.waitForFunction(() => Number(document.querySelector('#sweep-plot-0')?.dataset.points) > 0, null, { timeout: 10000 });
    const s = await page.evaluate(() => window.matbench.sweeps());
    eq(s.sweep, sweep.id, 'sweep shown');
    check(/8 of 8 jobs/.test(await page.$eval('#sweep-progress', (e) => e.textContent)), 'jobs with results');
    const exp = expectedFront(sweep.points, s.phase, 'utilisation');
    check(exp.plotted > 0, 'jobs to plot');
    eq(s.plotted, exp.plotted, 'jobs plotted');
    eq(JSON.stringify([...s.front].sort((a, b) => a - b)), JSON.stringify(exp.front), 'Pareto front jobs');
    for (const i of [0, 1]) {
      eq(Number(await page.$eval(`#sweep-plot-${i}`, (c) => c.dataset.points)), exp.plotted, `points in plot ${i}`);
      eq(Number(await page.$eval(`#sweep-plot-${i}`, (c) => c.dataset.front)), exp.front.length, `front in plot ${i}`);
    }
    // Something is drawn: the canvas has coloured pixels.
    const inked = await page.$eval('#sweep-plot-0', (c) => {
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      let n = 0;
      for (let k = 0; k < d.length; k += 4) if (d[k + 3] > 0 && !(d[k] === d[k + 1] && d[k + 1] === d[k + 2])) n++;
      return n;
    });
    check(inked > 50, `coloured pixels in the plot: ${inked}`);
    eq(await page.$$eval('#sweep-front tbody tr', (r) => r.length), exp.front.length, 'front table rows');
    // Another quality re-plots.
    await page.selectOption('#sweep-quality', 'tracking');
    const t = expectedFront(sweep.points, s.phase, 'tracking');
    eq(JSON.stringify([...(await page.evaluate(() => window.matbench.sweeps().front))].sort((a, b) => a - b)), JSON.stringify(t.front), 'tracking front');
    await page.selectOption('#sweep-quality', 'utilisation');
    // One click on a front point (on the canvas) selects it; one more starts a run with it.
    const job = exp.front[0];
    await page.click(`#sweep-front tbody tr[data-job="${job}"] button`);
    await page.waitForSelector(`#sweep-point[data-job="${job}"]:not([hidden])`);
    const point = sweep.points.find((p) => p.job === job);
    check((await page.$eval('#sweep-point-params', (e) => e.textContent)).includes(`kp=${point.params.kp}`), 'parameters shown');
    await page.selectOption('#pace', 'fast');
    await page.click('#sweep-start');
    const text = await waitFor(() => page.$eval('#sweep-start-result', (e) => (/Run #\d+ started/.test(e.textContent) ? e.textContent : null)), 'the run');
    const id = Number(/#(\d+)/.exec(text)[1]);
    const run = await waitFinal(rest, id);
    eq(run.strategy, point.strategy, 'strategy of the new run');
    eq(run.params.kp, point.params.kp, 'kp of the new run');
    eq(run.seed, point.seed, 'seed of the new run');
    eq(run.sequence_name, 'paper-sim', 'sequence of the new run');
    // A click on the canvas picks the nearest drawn point.
    await page.click('#nav-sweeps');
    await page.goto(`${base}/#sweep/${sweep.id}`);
    await page.waitForSelector('body[data-ready="true"]');
    await page.waitForFunction(() => Number(document.querySelector('#sweep-plot-0')?.dataset.points) > 0, null, { timeout: 10000 });
    const box = await page.$eval('#sweep-plot-0', (c) => { const r = c.getBoundingClientRect(); return { x: r.x, y: r.y, w: r.width, h: r.height, cw: c.width, ch: c.height }; });
    const target = (await page.evaluate(() => window.matbench.sweeps().positions))[0];
    check(target, 'drawn positions');
    await page.locator('#sweep-plot-0').click({ position: { x: target.x * (box.w / box.cw), y: target.y * (box.h / box.ch) } });
    const picked = await page.evaluate(() => window.matbench.sweeps().selected);
    eq(picked, target.job, 'the job picked by clicking its point on the plot');
    await page.waitForSelector(`#sweep-point[data-job="${target.job}"]:not([hidden])`);
  });

  await test('a sweep running on the server\'s database shows a progress bar with a growing done count and an ETA, then its front', async () => {
    // 5 strategies x 5 points x 12 seeds of the 75 s run on one job slot: several seconds.
    const spec2 = path.join(tmp, 'running.json');
    fs.writeFileSync(spec2, JSON.stringify({ strategies: ['po', 'sg', 'es', 'constant', 'flc'], params: { kp: [5, 6, 7, 8, 9] },
      sampling: 'grid', sequences: ['paper-dry-wet'], seeds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12] }));
    const before = (await rest('GET', '/sweeps')).json.total;
    const cli = spawn(bin, ['sweep', 'run', spec2, '--out', path.join(tmp, 'sweep-running'), '--db', db, '--jobs', '1', '--quiet'],
      { stdio: ['ignore', 'ignore', 'pipe'] });
    let cliErr = '';
    cli.stderr.on('data', (d) => { cliErr += d; });
    const ended = new Promise((r) => cli.once('exit', (code) => r(code)));
    try {
      const id = await waitFor(async () => {
        const l = (await rest('GET', '/sweeps')).json;
        return l.total > before ? l.sweeps[0].id : null;
      }, 'the running sweep in GET /sweeps', 15000, 100);
      if (await page.isVisible('#sweeps-back')) await page.click('#sweeps-back');
      await page.click('#nav-sweeps');   // the page lists it, then follows it every 2 s
      const row = `#sweep-list tbody tr[data-id="${id}"]`;
      await page.waitForSelector(`${row} td.sweep-status[data-status="running"] progress`, { timeout: 10000 });
      await page.click(`${row} button`);
      await page.waitForSelector('#sweep-progress[data-status="running"] progress', { timeout: 10000 });
      let exited = false;
      ended.then(() => { exited = true; });
      const seen = [];   // [value, max, ETA text] of the list's progress bar while the CLI runs
      while (!exited) {
        const v = await page.$eval(`${row} td.sweep-status`, (td) => {
          const p = td.querySelector('progress');
          return p ? [Number(p.value), Number(p.max), td.querySelector('.sweep-eta')?.textContent ?? ''] : null;
        }).catch(() => null);
        if (v) seen.push(v);
        await page.waitForTimeout(250);
      }
      eq(await ended, 0, `matbench sweep run: ${cliErr}`);
      const values = seen.map((v) => v[0]);
      console.log(`# running sweep: progress ${[...new Set(values)].join(' → ')} of ${seen[0]?.[1]}`);
      check(seen.length > 0 && seen.every((v) => v[1] === 300), `progress max ${JSON.stringify(seen.slice(0, 3))}`);
      eq(JSON.stringify(values), JSON.stringify([...values].sort((a, b) => a - b)), 'the done count never went back');
      check(new Set(values).size >= 2, `the bar did not move while the sweep ran: ${JSON.stringify([...new Set(values)])}`);
      check(seen.some((v) => v[0] > 0 && /ETA \d/.test(v[2])), `no ETA once jobs were done: ${JSON.stringify(seen.at(-1))}`);
      // Collected: the page follows on its own, the open sweep shows its front.
      await page.waitForSelector(`${row} td.sweep-status[data-status="done"]`, { timeout: 10000 });
      await page.waitForSelector('#sweep-progress[data-status="done"]', { timeout: 10000 });
      check(/300 of 300 jobs/.test(await page.textContent('#sweep-progress')), await page.textContent('#sweep-progress'));
      await page.waitForFunction(() => Number(document.querySelector('#sweep-plot-0')?.dataset.points) > 0, null, { timeout: 10000 });
      check(Number(await page.$eval('#sweep-plot-0', (c) => c.dataset.front)) > 0, 'no front drawn');
    } finally {
      if (cli.exitCode === null) { cli.kill('SIGTERM'); await ended; }
    }
  });

  await test('CAN rig: the drive link follows the nodes and a bus-off live, and a CAN run\'s page links its traffic log', async () => {
    const bus = path.join(tmp, 'bus.sock'), ctl = path.join(tmp, 'ctl.sock'), cfg = path.join(tmp, 'rig.json');
    // Limits for this shared 2-core machine (as tests/can/test_can_link.py sets them).
    fs.writeFileSync(cfg, JSON.stringify({ feedback_timeout_periods: 20, heartbeat_timeout_ms: 300, heartbeat_producer_ms: 20 }));
    const emu = await start(['emulate', '--can', `unix:${bus}`, '--rig-config', cfg, '--control', ctl], /emulating on/, 'emulate');
    const can = await start(['serve', '--port', '0', '--db', path.join(tmp, 'can.db'), '--rig', `can:unix:${bus}`,
      '--rig-config', cfg, '--web', path.join(repo, 'web')], /listening on (http:\/\/127\.0\.0\.1:\d+)/, 'serve can');
    const cbase = can.match[1], crest = restAt(cbase);
    try {
      const p3 = await context.newPage();
      const errs = [];
      pageErrorsOf(p3, errs, 'can page');
      await p3.goto(cbase + '/');
      await p3.waitForSelector('body[data-ready="true"]', { timeout: 20000 });
      const seq = sequence('paper-dry-wet');
      seq.name = 'can-short'; seq.duration_s = 3.0;
      seq.steps = [{ at_s: 0.2, action: 'torque_ramp', target_Nm: 10, rate_Nm_per_s: 20, phase: 'dry' }];
      const r = await crest('POST', '/runs', { strategy: 'flc', sequence: seq, pace: 'realtime', seed: 1 });
      eq(r.status, 201, `POST /runs on the CAN rig: ${r.text}`);
      // ok, or warn when the loaded machine made the bus drop a frame (tx_dropped > 0).
      await waitFor(() => p3.$eval('#st-drive', (e) => ['ok', 'warn'].includes(e.dataset.linkState) &&
        /W op\/operation_enabled · R op\/operation_enabled · S op/.test(e.textContent)),
      'the drive link with the wheel and roller operational and enabled', 20000);
      const title = await p3.$eval('#st-drive', (e) => e.title);
      check(/heartbeat [\d.]+ ms ago/.test(title) && /error counters tx 0 \/ rx 0/.test(title), `drive link details: ${title}`);
      const run = await waitFinal(crest, r.json.id, 30000);
      eq(run.status, 'completed', `CAN run status (${run.reason})`);
      await p3.evaluate((h) => { location.hash = h; }, `#run/${run.id}`);
      await p3.waitForSelector('#canlog-link');
      const href = await p3.$eval('#canlog-link', (a) => a.getAttribute('href'));
      eq(href, `/api/v1/runs/${run.id}/can.log`, 'CAN log link');
      const log = await crest('GET', `/runs/${run.id}/can.log`);
      eq(log.status, 200, 'GET can.log');
      check(/^\(\d+\.\d{6}\) unix [0-9A-F]{3}#/.test(log.text), 'candump -L lines');
      // A bus-off during the next run: the live link event turns the field to a fault at once.
      await crest('POST', '/reset', {});
      // Long enough that the injection (a python3 start on a loaded machine) lands inside it.
      const r2 = await crest('POST', '/runs', { strategy: 'flc', sequence: { ...seq, name: 'can-long', duration_s: 20 }, pace: 'realtime', seed: 1 });
      eq(r2.status, 201, `second CAN run: ${r2.text}`);
      await waitFor(async () => (await crest('GET', '/status')).json?.run?.state === 'running', 'the second run running', 20000);
      const inj = spawnSync('python3', ['-c', `import socket,os,sys
s=socket.socket(socket.AF_UNIX,socket.SOCK_DGRAM);me=sys.argv[1]+'.client'
os.path.exists(me) and os.unlink(me);s.bind(me);s.settimeout(5);s.sendto(b'bus-off',sys.argv[1]);print(s.recv(256).decode());os.unlink(me)`, ctl],
      { encoding: 'utf8' });
      eq(inj.stdout.trim(), 'ok', `bus-off injection (${inj.stderr})`);
      try {
        await waitFor(() => p3.$eval('#st-drive', (e) => e.dataset.linkState === 'fault' && /FAULT bus_off/.test(e.textContent)), 'the drive link fault', 10000);
      } catch (e) {
        const shown = await p3.$eval('#st-drive', (d) => `${d.dataset.linkState}: ${d.textContent} / ${d.title}`);
        const st = (await crest('GET', '/status')).json;
        throw new Fail(`${e.message}; the field shows ${shown}; GET /status rig.link ${JSON.stringify(st?.rig?.link?.fault)} run ${JSON.stringify(st?.run?.state)}`);
      }
      const run2 = await waitFinal(crest, r2.json.id, 30000);
      eq(run2.status, 'faulted', 'second run faulted');
      await p3.close();
      eq(errs.length, 0, `CAN page errors: ${errs.join('; ')}`);
    } finally {
      await stop(can.proc);
      await stop(emu.proc);
    }
  });

  await test('no page errors on the console page', async () => {
    eq(pageErrors.length, 0, `page errors: ${pageErrors.join('; ')}`);
  });
}

let crashed = null;
try {
  await main();
} catch (e) {
  crashed = e;
  failed++;
  console.log(`not ok - ${e instanceof Fail ? e.message : e.stack ?? e}`);
} finally {
  await context?.close().catch(() => {});
  for (const p of procs) await stop(p).catch(() => {});
  if (failed) console.log('# server output:\n' + serverLog.join('').split('\n').slice(-40).join('\n'));
  fs.rmSync(tmp, { recursive: true, force: true });
}
console.log(`analysis-web: ${passed} passed, ${failed} failed`);
process.exit(failed || crashed ? 1 : 0);
