// Adhesion-curve identification of a stored run (issue 12): the Identify button on the run
// page calls POST /runs/{id}/identify (a fit takes up to about a second per phase, on the
// server's worker), shows its progress and the result per phase, and keeps the results.
//
// For the μ–slip view (and anything else that draws the identified curve):
//   import { identificationsOf } from './identify.js';
//   identificationsOf(runId)  -> { phaseName: result } | null, where result is what the server
//                                returned: { phase, model: {type, ...as sequences take it},
//                                mu_peak, v_peak, rms, slip_range: [lo, hi], points,
//                                confidence, warnings, t_from?, note? }; phases that could not
//                                be identified are left out
//   on('identified', (runId, byPhase) => …)   (util.js bus) fires when a fit returns and when
//                                a stored run with stored identifications is opened
//   window.matbench.identified(runId)          the same as identificationsOf, from devtools/tests
import { $, api, el, emit, fmt, on } from './util.js';

const byRun = new Map();   // run id -> { phase: result }
const cur = { id: null, run: null, busy: false, timer: null, t0: 0 };
const MODELS = ['double_exponential', 'polach', 'table'];

export function identificationsOf(runId) { return byRun.get(Number(runId)) ?? null; }

function store(runId, results) {
  const map = { ...(byRun.get(runId) ?? {}) };
  for (const r of results) if (r && r.phase !== undefined && !r.error) map[r.phase] = r;
  byRun.set(runId, map);
  emit('identified', runId, map);
  return map;
}

function section() {
  let s = $('#det-identify');
  if (s) return s;
  s = el('section', { id: 'det-identify', class: 'analysis', 'aria-labelledby': 'det-identify-h' },
    el('h3', { id: 'det-identify-h', text: 'Adhesion curve identification' }),
    el('div', { class: 'filters' },
      el('label', { class: 'inline' }, 'model ',
        el('select', { id: 'identify-model' }, ...MODELS.map((m) => el('option', { value: m, text: m.replace('_', ' ') })))),
      el('button', { type: 'button', id: 'identify', class: 'primary', onclick: () => identify() }, 'Identify'),
      el('progress', { id: 'identify-progress', hidden: true, 'aria-label': 'identification in progress' }),
      el('span', { id: 'identify-status', class: 'result', role: 'status', 'aria-live': 'polite' })),
    el('table', { id: 'identify-table' }, el('thead'), el('tbody')));
  const anchor = $('#det-verdicts') ?? $('#metrics');
  anchor.after(s);
  return s;
}

const COLS = [['model', 'model'], ['mu_peak', 'μ peak'], ['v_peak', 'v peak [m/s]'], ['rms', 'rms'],
  ['slip_range', 'slip range [m/s]'], ['points', 'points'], ['warnings', 'warnings']];

function render(map, errors = []) {
  const rows = Object.values(map ?? {});
  $('#identify-table thead').replaceChildren(el('tr', {}, el('th', { scope: 'col', text: 'phase' }),
    ...COLS.map(([, label]) => el('th', { scope: 'col', text: label }))));
  const cell = (r, k) => {
    if (k === 'model') return String(r.model?.model ?? r.model?.type ?? '–').replace('_', ' ');
    if (k === 'slip_range') return Array.isArray(r.slip_range) ? r.slip_range.map((v) => fmt(v, 3)).join(' – ') : '–';
    if (k === 'warnings') return (r.warnings ?? []).join('; ') || '–';
    return fmt(r[k], k === 'points' ? 6 : 4);
  };
  $('#identify-table tbody').replaceChildren(
    ...rows.map((r) => el('tr', { 'data-phase': r.phase, class: r.warnings?.length ? 'warned' : undefined },
      el('th', { scope: 'row', text: r.phase }),
      ...COLS.map(([k]) => el('td', { class: k === 'warnings' ? 'warn-cell' : 'num', 'data-key': k, text: cell(r, k) })))),
    ...errors.map((e) => el('tr', { 'data-phase': e.phase, class: 'not-identified' },
      el('th', { scope: 'row', text: e.phase }), el('td', { colspan: COLS.length, class: 'hint', text: `not identified: ${e.error}` }))));
  $('#identify-table').hidden = !rows.length && !errors.length;
}

function setBusy(busy, text, kind = '') {
  cur.busy = busy;
  const status = $('#identify-status');
  $('#identify-progress').hidden = !busy;
  $('#identify').disabled = busy || !finished(cur.run);
  clearInterval(cur.timer);
  if (busy) {
    cur.t0 = performance.now();
    const tick = () => { status.textContent = `${text} ${((performance.now() - cur.t0) / 1000).toFixed(1)} s`; };
    tick();
    cur.timer = setInterval(tick, 200);
  } else {
    status.textContent = text;
  }
  status.dataset.kind = kind;
}

const finished = (run) => !!run && run.status !== 'queued' && run.status !== 'running';

export async function identify() {
  const id = cur.id;
  if (!id || cur.busy) return;
  const model = $('#identify-model').value;
  setBusy(true, 'Identifying every phase…');
  const r = await api('POST', `/runs/${encodeURIComponent(id)}/identify`, { model });
  if (cur.id !== id) { cur.busy = false; return; }   // another run was opened meanwhile
  const secs = ((performance.now() - cur.t0) / 1000).toFixed(1);
  if (!r.ok) {
    setBusy(false, `Identification failed: ${r.body?.error ?? r.status}${r.body?.field ? ` [${r.body.field}]` : ''}`, 'error');
    return;
  }
  const list = Array.isArray(r.body) ? r.body : [r.body];
  const ok = list.filter((x) => !x.error);
  // A new fit replaces the phase's earlier one; phases without a fit keep none.
  const map = store(id, ok);
  render(map, list.filter((x) => x.error));
  setBusy(false, `Identified ${ok.length} of ${list.length} phases in ${secs} s (${model.replace('_', ' ')}).`, 'ok');
}

function open(id, run) {
  section();
  cur.id = id; cur.run = run;
  clearInterval(cur.timer);
  cur.busy = false;
  $('#identify-progress').hidden = true;
  $('#identify-status').textContent = '';
  if (!run) { $('#det-identify').hidden = true; return; }
  $('#det-identify').hidden = false;
  $('#identify').disabled = !finished(run);
  $('#identify').title = finished(run) ? 'Fit the adhesion curve to each phase (POST /runs/{id}/identify)'
    : 'The run is still active: identify it when it has ended';
  const stored = run.identifications && typeof run.identifications === 'object' ? Object.values(run.identifications) : [];
  byRun.delete(id);
  const map = stored.length ? store(id, stored) : {};
  render(map);
  if (!stored.length) $('#identify-status').textContent = finished(run) ? 'Not identified yet.' : '';
}

export function startIdentify() {
  on('stored:run', open);
}
