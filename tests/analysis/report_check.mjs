// Headless check of a `matbench report` HTML file in /usr/bin/chromium (playwright-core from
// web/node_modules): it opens from file:// with no request other than itself, no console or
// page errors, and its metric cells equal the run's metrics from GET /api/v1/runs/{id}.
//   node report_check.mjs REPORT.html RUN.json [SCREENSHOT.png]
// RUN.json: the GET /runs/{id} body. Exit 0 when every check holds, 1 otherwise.
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
const require = createRequire(path.join(repo, 'web/package.json'));
const { chromium } = require('playwright-core');

const [htmlPath, runPath, shot] = process.argv.slice(2);
const run = JSON.parse(fs.readFileSync(runPath, 'utf8'));
const url = pathToFileURL(path.resolve(htmlPath)).href;
const problems = [];
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'matbench-report-'));
const context = await chromium.launchPersistentContext(path.join(tmp, 'profile'), {
  executablePath: '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-quic',
    '--no-first-run', '--disable-component-update', '--disable-sync'],
  viewport: { width: 1100, height: 900 },
  offline: true,
});
try {
  const page = context.pages()[0] ?? await context.newPage();
  page.on('request', (r) => { if (r.url() !== url) problems.push(`network request: ${r.url()}`); });
  page.on('pageerror', (e) => problems.push(`page error: ${e}`));
  page.on('console', (m) => { if (m.type() === 'error' || m.type() === 'warning') problems.push(`console ${m.type()}: ${m.text()}`); });
  await page.goto(url, { waitUntil: 'load' });
  const cells = await page.$$eval('td[data-metric]', (tds) => tds.map((td) => ({
    phase: td.dataset.phase, metric: td.dataset.metric, value: td.dataset.value })));
  if (cells.length === 0) problems.push('no metric cells in the report');
  let compared = 0;
  for (const ph of run.metrics) {
    for (const [k, v] of Object.entries(ph)) {
      if (k === 'name' || k === 'verdict' || k === 'criteria') continue;
      const c = cells.find((x) => x.phase === ph.name && x.metric === k);
      if (!c) { problems.push(`report lacks ${ph.name}.${k}`); continue; }
      const got = c.value === 'null' ? null : Number(c.value);
      if (got !== v) problems.push(`${ph.name}.${k}: report ${c.value}, GET /runs ${v}`);
      compared++;
    }
  }
  const verdict = await page.$eval('#verdict', (e) => e.className);
  if (verdict !== (run.verdict ?? '')) problems.push(`verdict: report '${verdict}', GET /runs '${run.verdict}'`);
  const status = await page.$eval('#status', (e) => e.textContent);
  if (status !== run.status) problems.push(`status: report '${status}', GET /runs '${run.status}'`);
  const notes = await page.$eval('#notes', (e) => e.textContent);
  if (notes !== run.notes) problems.push(`notes: report '${notes}', GET /runs '${run.notes}'`);
  const svgs = await page.$$eval('svg.plot', (s) => s.map((x) => x.getBoundingClientRect().height));
  if (svgs.length !== 5 || svgs.some((h) => !(h > 50))) problems.push(`expected 5 drawn plots, got heights ${svgs}`);
  const curves = await page.$$eval('#identified tr', (r) => r.length - 1);
  if (Object.keys(run.identifications ?? {}).length !== curves) problems.push(`identified rows ${curves}`);
  if (shot) await page.screenshot({ path: shot, fullPage: true });
  console.log(`# compared ${compared} metric values, ${svgs.length} plots, ${curves} identified curves`);
} finally {
  await context.close();
  fs.rmSync(tmp, { recursive: true, force: true });
}
if (problems.length) {
  for (const p of problems) console.log(`not ok: ${p}`);
  process.exit(1);
}
console.log('ok: the report opens offline with no errors and its metrics equal GET /runs/{id}');
