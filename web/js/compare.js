// Compare page: a server comparison (POST /comparisons, GET /comparisons/{id}: the
// `matbench compare --json` document) or runs selected in history, as the paper presents them:
// bar charts of search time, torque ripple, steady μ and utilisation per strategy and phase,
// overlaid traces of any channel (stored runs), the table of `matbench compare`, a shareable
// URL (#compare?c=ID or #compare?runs=1,2,3) and the table as CSV. The stored comparisons are
// listed above it (cmpstore.js).
import uPlot from '/node_modules/uplot/dist/uPlot.esm.js';
import { $, api, el, fmt, listOf, on, setText } from './util.js';
import { state } from './state.js';
import { showView } from './views.js';
import { bucketsToColumns } from './ring.js';
import { PANELS } from './channels.js';
import { startComparisonList, markOpen } from './cmpstore.js';

const SVG = 'http://www.w3.org/2000/svg';
const COLORS = ['#1c7ed6', '#d9480f', '#2b8a3e', '#ae3ec9', '#f08c00', '#495057', '#0ca678'];
// Labels are the metrics' JSON names (one vocabulary with the CLI, CSV, REST and docs), with
// their unit; fractions are shown in percent where scaled (the 4th entry).
export const BAR_METRICS = [
  ['search_time_s', 'search_time_s', 's'], ['ripple_pp', 'ripple_pp', '–'],
  ['mu_hat', 'mu_hat', '–'], ['utilisation', 'utilisation', '%'],
];
const TABLE_COLS = [
  ['mu_hat', 'mu_hat', 3], ['mu_true', 'mu_true', 3], ['mu_peak', 'mu_peak', 3], ['utilisation', 'utilisation [%]', 1, 100],
  ['search_time_s', 'search_time_s [s]', 2], ['ripple_pp', 'ripple_pp [%]', 1, 100], ['ripple_std', 'ripple_std [%]', 2, 100],
  ['slip_mean', 'slip_mean [m/s]', 3], ['slip_max', 'slip_max [m/s]', 3], ['slip_peak', 'slip_peak [m/s]', 3],
];
const cmp = { doc: null, runs: null, trace: null, hash: '' };

function sym(tag, attrs = {}, text) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

// One grouped bar chart: groups = phases, one bar per strategy; null values are left out (and
// say so), so a coasting phase's missing ripple is not drawn as zero.
function barChart(doc, [metric, title, unit]) {
  const results = doc.results;
  const phases = [...new Set(results.flatMap((r) => r.phases.map((p) => p.name)))]
    .filter((ph) => results.some((r) => Number.isFinite(r.phases.find((p) => p.name === ph)?.[metric])));
  const W = 420, H = 190, L = 44, B = 34, T = 8, R = 6;
  const scale = metric === 'utilisation' ? 100 : 1;
  let vmax = 0;
  for (const r of results) for (const p of r.phases) if (phases.includes(p.name) && Number.isFinite(p[metric])) vmax = Math.max(vmax, p[metric] * scale);
  vmax = vmax > 0 ? vmax * 1.1 : 1;
  const svg = sym('svg', { viewBox: `0 0 ${W} ${H}`, role: 'img', 'aria-label': `${title} per strategy and phase` });
  const y = (v) => H - B - (v / vmax) * (H - B - T);
  svg.append(sym('line', { x1: L, y1: H - B, x2: W - R, y2: H - B, stroke: '#adb5bd' }));
  for (let k = 0; k <= 4; k++) {
    const v = (vmax * k) / 4;
    svg.append(sym('text', { x: L - 4, y: y(v) + 3, 'text-anchor': 'end', 'font-size': 9, fill: '#495057' }, fmt(v, 2)));
    svg.append(sym('line', { x1: L, y1: y(v), x2: W - R, y2: y(v), stroke: '#f1f3f5' }));
  }
  svg.append(sym('text', { x: 10, y: (H - B) / 2, transform: `rotate(-90 10 ${(H - B) / 2})`, 'text-anchor': 'middle', 'font-size': 10, fill: '#495057' }, `${title} [${unit}]`));
  const gw = (W - L - R) / Math.max(1, phases.length);
  const bw = Math.min(28, (gw - 10) / Math.max(1, results.length));
  phases.forEach((ph, g) => {
    const x0 = L + g * gw + (gw - bw * results.length) / 2;
    results.forEach((r, k) => {
      const v = r.phases.find((p) => p.name === ph)?.[metric];
      if (!Number.isFinite(v)) return;
      const h = H - B - y(v * scale);
      const rect = sym('rect', { x: x0 + k * bw, y: y(v * scale), width: bw - 2, height: Math.max(0, h), fill: COLORS[k % COLORS.length],
        'data-strategy': r.label ?? r.strategy, 'data-phase': ph, 'data-metric': metric, 'data-value': String(v) });
      rect.append(sym('title', {}, `${r.label ?? r.strategy} · ${ph}: ${fmt(v * scale, 4)} ${unit}`));
      svg.append(rect);
    });
    svg.append(sym('text', { x: L + g * gw + gw / 2, y: H - B + 13, 'text-anchor': 'middle', 'font-size': 10, fill: '#343a40' }, ph));
  });
  // legend
  results.forEach((r, k) => {
    const lx = L + k * 90;
    svg.append(sym('rect', { x: lx, y: H - 12, width: 8, height: 8, fill: COLORS[k % COLORS.length] }));
    svg.append(sym('text', { x: lx + 11, y: H - 5, 'font-size': 9, fill: '#343a40' }, r.label ?? r.strategy));
  });
  return el('figure', { class: 'bar-chart', 'data-metric': metric }, el('h3', { text: `${title} [${unit}]` }), svg);
}

function tableRows(doc) {
  const rows = [];
  for (const r of doc.results) for (const p of r.phases) rows.push({ strategy: r.label ?? r.strategy, status: r.status, p });
  return rows;
}

function render(doc, meta) {
  cmp.doc = doc;
  setText($('#cmp-meta'), meta);
  $('#cmp-bars').replaceChildren(...BAR_METRICS.map((m) => barChart(doc, m)));
  $('#cmp-table thead').replaceChildren(el('tr', {}, el('th', { text: 'strategy' }), el('th', { text: 'status' }), el('th', { text: 'phase' }),
    ...TABLE_COLS.map(([, label]) => el('th', { class: 'num', text: label }))));
  $('#cmp-table tbody').replaceChildren(...tableRows(doc).map(({ strategy, status, p }) => el('tr', { 'data-strategy': strategy, 'data-phase': p.name },
    el('td', { text: strategy }), el('td', { text: status ?? '' }), el('td', { text: p.name }),
    ...TABLE_COLS.map(([k, , d, s = 1]) => el('td', { class: 'num', text: Number.isFinite(p[k]) ? fmt(p[k] * s, d) : '–' })))));
  $('#cmp-link').href = location.href;
}

// The table as CSV text (full precision, empty field for a metric that does not exist).
export function tableCsv() {
  if (!cmp.doc) return '';
  const head = ['strategy', 'status', 'phase', ...TABLE_COLS.map(([k]) => k)];
  const lines = [head.join(',')];
  for (const { strategy, status, p } of tableRows(cmp.doc))
    lines.push([strategy, status ?? '', p.name, ...TABLE_COLS.map(([k]) => (Number.isFinite(p[k]) ? String(p[k]) : ''))].join(','));
  return lines.join('\n') + '\n';
}
function csv() {
  const text = tableCsv();
  if (!text) return;
  const a = el('a', { href: URL.createObjectURL(new Blob([text], { type: 'text/csv' })), download: 'comparison.csv' });
  document.body.append(a); a.click(); a.remove();
}

async function traces() {
  const box = $('#cmp-trace');
  cmp.trace?.destroy(); cmp.trace = null;
  if (!cmp.runs) { box.replaceChildren(el('p', { class: 'hint', text: 'Overlaid traces need stored runs: select runs in the history and press “Compare selected”.' })); return; }
  const ch = $('#cmp-channel').value;
  const width = Math.max(300, box.clientWidth || 800);
  const got = await Promise.all(cmp.runs.map((id) => api('GET', `/runs/${id}/samples?points=${Math.round(width)}`)));
  const series = got.filter((r) => r.ok).map((r) => bucketsToColumns(r.body, ['t', ch]));
  // uPlot wants one x: merge the runs' t (sorted) and place each run's points at its own t.
  const xs = [...new Set(series.flatMap((s) => s[0]))].sort((a, b) => a - b);
  const pos = new Map(xs.map((x, i) => [x, i]));
  const ys = series.map((s) => { const y = new Array(xs.length).fill(null); s[0].forEach((t, i) => { y[pos.get(t)] = s[1][i]; }); return y; });
  const unit = PANELS.find((p) => p.series.some((s) => s.ch === ch))?.unit ?? '';
  cmp.trace = new uPlot({
    width, height: 220, scales: { x: { time: false } },
    axes: [{ label: 't [s]' }, { label: `${ch} [${unit}]` }],
    series: [{ label: 't' }, ...cmp.runs.map((id, k) => ({ label: cmp.labels[k], stroke: COLORS[k % COLORS.length], width: 1, spanGaps: true }))],
  }, [xs, ...ys], box.replaceChildren() ?? box);
}

export async function openComparison(id) {
  markOpen(id);
  showView('compare', `#compare?c=${id}`);
  cmp.runs = null;
  const r = await api('GET', `/comparisons/${encodeURIComponent(id)}`);
  if (!r.ok) { setText($('#cmp-meta'), `comparison #${id}: ${r.body?.error ?? r.status}`); return; }
  render(r.body, `comparison #${id} · ${r.body.sequence} · ${r.body.seeds} seed(s) from ${r.body.seed}`);
  traces();
}

export async function openRunComparison(ids) {
  markOpen(null);
  showView('compare', `#compare?runs=${ids.join(',')}`);
  const got = await Promise.all(ids.map((id) => api('GET', `/runs/${id}`)));
  const runs = got.filter((r) => r.ok).map((r) => r.body);
  cmp.runs = runs.map((r) => r.id);
  cmp.labels = runs.map((r) => `${r.strategy} #${r.id}`);
  const doc = { results: runs.map((r) => ({ strategy: r.strategy, label: `${r.strategy} #${r.id}`, status: r.status, phases: listOf(r.metrics ?? []) })) };
  render(doc, `runs ${ids.map((i) => `#${i}`).join(', ')}`);
  traces();
}

async function start(ev) {
  ev.preventDefault();
  const strategies = [...document.querySelectorAll('#cmp-strategies input:checked')].map((i) => i.value);
  const out = $('#cmp-result');
  out.textContent = 'Running…'; out.dataset.kind = '';
  const r = await api('POST', '/comparisons', { strategies, sequence: $('#cmp-sequence').value, seeds: Number($('#cmp-seeds').value) });
  if (!r.ok) { out.textContent = `${r.body?.error ?? r.status}${r.body?.field ? ` [${r.body.field}]` : ''}`; out.dataset.kind = 'error'; return; }
  out.textContent = `Comparison #${r.body.id} done.`; out.dataset.kind = 'ok';
  openComparison(r.body.id);
}

export function fillCompareForm() {
  $('#cmp-strategies').replaceChildren(...state.strategies.map((s) => el('label', { class: 'inline' },
    el('input', { type: 'checkbox', value: s.id, checked: s.id !== 'constant' ? true : undefined }), s.id)));
  $('#cmp-sequence').replaceChildren(...state.sequences.map((s) => el('option', { value: s.name, text: s.name })));
  $('#cmp-channel').replaceChildren(...PANELS.flatMap((p) => p.series).map((s) => el('option', { value: s.ch, text: `${s.label} (${s.ch})` })));
  $('#cmp-channel').value = 'mu_hat';
}

// The comparison on show was deleted: nothing of it stays on the page.
function cleared(id) {
  cmp.doc = null; cmp.runs = null;
  cmp.trace?.destroy(); cmp.trace = null;
  for (const sel of ['#cmp-bars', '#cmp-trace', '#cmp-table thead', '#cmp-table tbody']) $(sel).replaceChildren();
  setText($('#cmp-meta'), `comparison #${id} deleted`);
  markOpen(null);
  showView('compare', '#compare');
}

export function startCompare() {
  startComparisonList();
  on('compare-open', (id) => openComparison(id));
  on('compare-deleted', cleared);
  $('#cmp-form').addEventListener('submit', start);
  $('#cmp-csv').addEventListener('click', csv);
  $('#cmp-channel').addEventListener('change', traces);
  $('#cmp-link').addEventListener('click', (e) => { e.preventDefault(); navigator.clipboard?.writeText(location.href).catch(() => {}); });
}
export { cmp };
