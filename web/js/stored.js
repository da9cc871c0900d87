// A stored run in the same plot component as the live view: GET /runs/{id}/samples?points=W
// (min/max buckets at the pixel width; full resolution once zoomed in far enough), refetched
// for the visible range on every zoom. The details panel under it: metadata, metrics per
// phase, the run's health (missed periods, overruns, wake-up p99/max, recorder loss), events,
// exports, parameters.
import { $, API, api, el, emit, fmt, fmtDate, listOf, on, setText } from './util.js';
import { TimePlots, phasesOf } from './plot.js';
import { MuSlipPlot } from './scatter.js';
import { PLOT_CHANNELS } from './channels.js';
import { bucketsToColumns } from './ring.js';
import { fitPlots } from './layout.js';
import { seqName, recordingIncomplete } from './history.js';
import { showView } from './views.js';
import { limitsFor } from './limits.js';

let plots = null, scatter = null;
const cur = { id: null, run: null, ticket: 0, full: [0, 1], last: null };

// The metrics' JSON names and units (one vocabulary with the CLI, CSV, REST and docs); the
// fractions (utilisation, ripple_pp, ripple_std, tracking) are shown as fractions here.
const METRIC_COLS = [
  ['t_start', 't_start', 's'], ['t_end', 't_end', 's'], ['mu_hat', 'mu_hat', ''], ['mu_true', 'mu_true', ''],
  ['mu_peak', 'mu_peak', ''], ['utilisation', 'utilisation', ''], ['search_time_s', 'search_time_s', 's'],
  ['ripple_pp', 'ripple_pp', ''], ['ripple_std', 'ripple_std', ''], ['slip_mean', 'slip_mean', 'm/s'],
  ['slip_max', 'slip_max', 'm/s'], ['slip_peak', 'slip_peak', 'm/s'], ['slip_error', 'slip_error', 'm/s'],
  ['tracking', 'tracking', ''], ['recovery_s', 'recovery_s', 's'],
];

function ensurePlots() {
  if (plots) return;
  const root = $('#stored-plots');
  plots = new TimePlots(root, { syncKey: 'stored', onRange: (r) => fetchRange(r) });
  root.insertBefore($('#stored-scatter-box'), $('#plot-readout', root));
  scatter = new MuSlipPlot($('#stored-scatter'));
  fitPlots(root, plots, scatter, () => { if (cur.last) drawCols(cur.last); });
}

function drawCols(cols) {
  cur.last = cols;
  plots.setData(cols, cur.full);
  scatter.draw(Object.fromEntries(PLOT_CHANNELS.map((n, i) => [n, cols[i]])));
}

// Loads the buckets of [t0, t1] (null: the whole run) at the plot's pixel width.
async function fetchRange(range) {
  if (!cur.id) return;
  const ticket = ++cur.ticket;
  const w = Math.max(100, plots.panels[0].u.bbox.width / devicePixelRatio | 0);
  const q = new URLSearchParams({ points: String(Math.round(w)) });
  if (range) { q.set('from', String(Math.max(0, range[0]))); q.set('to', String(Math.max(range[0], range[1]))); }
  const r = await api('GET', `/runs/${cur.id}/samples?${q}`);
  if (ticket !== cur.ticket) return;
  if (!r.ok) { setText($('#stored-meta'), `samples unavailable: ${r.body?.error ?? r.status}`); return; }
  const b = r.body;
  if (!range) cur.full = [b.from, Math.max(b.to, b.from + 1e-3)];
  drawCols(bucketsToColumns(b, PLOT_CHANNELS));
  cur.buckets = { from: b.from, to: b.to, points: b.points, full: b.full, samples: b.samples, n: b.n.length };
  const root = $('#stored-plots');
  root.dataset.full = String(b.full);
  root.dataset.samples = String(b.samples);
  setText($('#stored-meta'), `${cur.run?.strategy ?? ''} · ${seqName(cur.run ?? {})} · ${cur.run?.status ?? ''} · ` +
    `${fmt(b.from, 4)}–${fmt(b.to, 4)} s · ${b.samples} samples ${b.full ? 'at full resolution' : `in ${b.n.length} min/max buckets`}`);
}

export async function openRun(id) {
  showView('stored');
  window.scrollTo(0, 0);
  ensurePlots();
  cur.id = id; cur.run = null; cur.last = null;
  setText($('#stored-h'), `Stored run #${id}`);
  const r = await api('GET', `/runs/${encodeURIComponent(id)}`);
  renderDetails(id, r);
  emit('stored:run', id, r.ok ? r.body.run ?? r.body : null);  // verdicts, record, identify, links
  if (!r.ok) return;
  cur.run = r.body.run ?? r.body;
  scatter.setSequence(cur.run.sequence);
  scatter.setIdentified(r.body.identifications);   // POST /runs/{id}/identify stores them
  plots.setPhases(phasesOf(cur.run.sequence));
  plots.setLimits(limitsFor(cur.run));   // this run's rig and slip parameters
  plots.setMarkers(listOf(cur.run.events ?? [], 'events')
    .filter((e) => ['phase', 'alarm', 'run_end'].includes(e.type) && typeof e.t === 'number')
    .map((e) => ({ t: e.t, kind: e.type, label: e.data?.phase ?? e.data?.alarm ?? e.data?.status })));
  plots.zoom = null;
  await fetchRange(null);
}

function healthOf(run) {
  const ev = listOf(run.events ?? [], 'events').filter((e) => e.type === 'timing').pop();
  const d = ev?.data;
  if (!d) return [['timing', 'not recorded']];
  const lat = d.wake_latency_us ?? {};
  return [
    ['pace', d.pace], ['missed periods', d.missed_periods], ['overruns', d.overruns],
    ['wake-up p99', d.pace === 'realtime' ? `${fmt(lat.p99)} µs` : '– (fast pace)'],
    ['wake-up max', d.pace === 'realtime' ? `${fmt(lat.max)} µs` : '– (fast pace)'],
    ['max cycle', `${fmt(d.max_cycle_us)} µs`],
    ['recorder loss', `${d.recorder_dropped ?? 0} samples${recordingIncomplete(run) ? ' — recording incomplete' : ''}`],
    ['SCHED_FIFO', d.sched_fifo ? 'yes' : 'no'],
  ];
}

function renderDetails(id, r) {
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
    ['pace', run.pace], ['seed', run.seed], ['created', fmtDate(run.created_at)],
    ['ended', fmtDate(run.ended_at)], ['reason', run.reason], ['samples', run.sample_count]];
  $('#det-meta').replaceChildren(...meta.filter(([, v]) => v !== undefined && v !== null && v !== '' && v !== '–')
    .flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: String(v), 'data-key': k })]));
  let phases = run.metrics ?? run.phases ?? [];
  if (!Array.isArray(phases)) phases = Object.entries(phases).map(([name, m]) => ({ name, ...m }));
  $('#metrics thead').replaceChildren(el('tr', {}, el('th', { scope: 'col', text: 'phase' }),
    ...METRIC_COLS.map(([, label, unit]) => el('th', { scope: 'col', class: 'num', text: unit ? `${label} [${unit}]` : label }))));
  $('#metrics tbody').replaceChildren(...phases.map((p) => el('tr', { 'data-phase': p.name },
    el('th', { scope: 'row', text: p.name }),
    ...METRIC_COLS.map(([k]) => el('td', { class: 'num', text: fmt(p[k], 4) })))));
  if (!phases.length) $('#metrics tbody').append(el('tr', {}, el('td', { colspan: METRIC_COLS.length + 1, class: 'hint', text: 'No metrics (yet).' })));
  $('#det-health').replaceChildren(...healthOf(run).flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: String(v ?? '–') })]));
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
  $('#det-config').textContent = JSON.stringify({ params: run.params, sequence: run.sequence, rig: run.rig }, null, 2);
}

export function storedState() { return { ...cur, plots, scatter }; }

export function startStored() {
  $('#stored-unzoom').addEventListener('click', () => plots?.resetZoom());
  $('#det-close').addEventListener('click', () => { $('#details').hidden = true; });
  on('run:deleted', (id) => { if ($('#details').dataset.id === String(id)) { $('#details').hidden = true; if (cur.id === id) showView('live'); } });
}
