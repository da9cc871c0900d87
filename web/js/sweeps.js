// The sweep page (issue 11): the sweeps `matbench sweep collect --db` stored (GET /sweeps,
// GET /sweeps/{id}), each job's metrics plotted for one phase and curve family (sequence):
// the chosen quality (utilisation, tracking or steady μ̂) against search time and against
// torque ripple, one colour per strategy, with each strategy's Pareto front (best quality,
// shortest search, least ripple: no other job of the strategy is at least as good in all
// three and better in one) drawn solid and the dominated jobs hollow. A click on a point shows
// its parameters, opens its run, or starts a new run with them (one click).
// A sweep `matbench sweep run --db` is running is listed from its start (schema v6: status
// "running", jobs done, ETA, updated as jobs finish): a progress bar with the ETA, refreshed
// every 2 s while the page shows a running sweep (the list every 5 s otherwise), and its front
// once it is collected.
import { $, api, el, emit, fmt, fmtDate, listOf, on } from './util.js';
import { current } from './views.js';

const COLORS = { constant: '#868e96', po: '#1c7ed6', sg: '#2b8a3e', flc: '#d9480f', pso: '#ae3ec9', es: '#f08c00' };
const QUALITY = [['utilisation', 'utilisation μ̂/μ peak'], ['tracking', 'tracking'], ['mu_hat', 'steady μ̂']];
const AXES = [['search_time_s', 'search time [s]'], ['ripple_pp', 'torque ripple p-p [N·m]']];
const cur = { list: [], sweep: null, phase: null, sequence: null, quality: 'utilisation', points: [], front: new Set(), selected: null, drawn: [] };

const color = (s) => COLORS[s] ?? '#495057';
const num = (v) => (typeof v === 'number' && Number.isFinite(v) ? v : null);

// Jobs of the chosen phase/sequence with the three objectives: {p (the sweep point), m (its
// phase metrics), q, x: [search, ripple]}.
function plotted() {
  const out = [], skipped = [];
  for (const p of cur.sweep?.points ?? []) {
    if (p.run_id === null || p.run_id === undefined) continue;
    if (cur.sequence && p.sequence_name !== cur.sequence) continue;
    const m = (p.phases ?? []).find((ph) => ph.name === cur.phase);
    if (!m) continue;
    const q = num(m[cur.quality]), s = num(m.search_time_s), r = num(m.ripple_pp);
    if (q === null || s === null || r === null) { skipped.push(p); continue; }
    out.push({ p, m, q, x: [s, r] });
  }
  return { out, skipped };
}

// Per strategy: the jobs no other job of the strategy dominates (higher q, lower x0 and x1).
export function paretoFront(pts) {
  const front = new Set();
  for (const a of pts) {
    const dominated = pts.some((b) => b !== a && b.p.strategy === a.p.strategy &&
      b.q >= a.q && b.x[0] <= a.x[0] && b.x[1] <= a.x[1] && (b.q > a.q || b.x[0] < a.x[0] || b.x[1] < a.x[1]));
    if (!dominated) front.add(a);
  }
  return front;
}

function drawScatter(canvas, axis, pts) {
  const g = canvas.getContext('2d');
  const W = canvas.width, H = canvas.height, L = 50, B = 34, R = 10, T = 10;
  g.clearRect(0, 0, W, H);
  const xs = pts.map((p) => p.x[axis]), qs = pts.map((p) => p.q);
  const span = (v, pad) => {
    if (!v.length) return [0, 1];
    let lo = Math.min(...v), hi = Math.max(...v);
    if (hi - lo < 1e-9) { lo -= 0.5 * (Math.abs(lo) || 1) * 0.02 + 1e-3; hi += 0.5 * (Math.abs(hi) || 1) * 0.02 + 1e-3; }
    const d = (hi - lo) * pad;
    return [lo - d, hi + d];
  };
  const [x0, x1] = span(xs, 0.05), [y0, y1] = span(qs, 0.08);
  const X = (v) => L + ((v - x0) / (x1 - x0)) * (W - L - R), Y = (v) => H - B - ((v - y0) / (y1 - y0)) * (H - B - T);
  g.strokeStyle = '#adb5bd'; g.lineWidth = 1; g.fillStyle = '#495057'; g.font = '11px system-ui';
  g.beginPath(); g.moveTo(L, T); g.lineTo(L, H - B); g.lineTo(W - R, H - B); g.stroke();
  for (let k = 0; k <= 4; k++) {
    const yv = y0 + ((y1 - y0) * k) / 4, xv = x0 + ((x1 - x0) * k) / 4;
    g.fillText(fmt(yv, 4), 4, Y(yv) + 4);
    g.textAlign = k === 4 ? 'right' : k === 0 ? 'left' : 'center';
    g.fillText(fmt(xv, 3), X(xv), H - B + 14);
    g.textAlign = 'left';
  }
  g.fillText(AXES[axis][1], (W - L) / 2, H - 4);
  g.fillText(QUALITY.find(([k]) => k === cur.quality)?.[1] ?? cur.quality, L + 6, T + 10);
  const drawn = [];
  // Dominated jobs first (hollow), then each strategy's front (solid, joined in x order).
  for (const p of pts) {
    if (cur.front.has(p)) continue;
    g.strokeStyle = color(p.p.strategy); g.globalAlpha = 0.55;
    g.beginPath(); g.arc(X(p.x[axis]), Y(p.q), 3, 0, 2 * Math.PI); g.stroke();
    drawn.push({ p, px: X(p.x[axis]), py: Y(p.q) });
  }
  g.globalAlpha = 1;
  const byStrategy = new Map();
  for (const p of cur.front) if (pts.includes(p)) {
    if (!byStrategy.has(p.p.strategy)) byStrategy.set(p.p.strategy, []);
    byStrategy.get(p.p.strategy).push(p);
  }
  for (const [s, list] of byStrategy) {
    list.sort((a, b) => a.x[axis] - b.x[axis]);
    g.strokeStyle = color(s); g.fillStyle = color(s); g.lineWidth = 1; g.setLineDash([3, 3]);
    g.beginPath();
    list.forEach((p, i) => (i ? g.lineTo(X(p.x[axis]), Y(p.q)) : g.moveTo(X(p.x[axis]), Y(p.q))));
    g.stroke(); g.setLineDash([]);
    for (const p of list) {
      g.beginPath(); g.arc(X(p.x[axis]), Y(p.q), 4.5, 0, 2 * Math.PI); g.fill();
      drawn.push({ p, px: X(p.x[axis]), py: Y(p.q) });
    }
  }
  if (cur.selected) {
    const s = pts.find((p) => p.p.job === cur.selected.job);
    if (s) { g.strokeStyle = '#000'; g.lineWidth = 2; g.beginPath(); g.arc(X(s.x[axis]), Y(s.q), 7, 0, 2 * Math.PI); g.stroke(); }
  }
  canvas.dataset.points = String(pts.length);
  canvas.dataset.front = String([...cur.front].filter((p) => pts.includes(p)).length);
  return drawn;
}

function root() { return $('#sweeps-root'); }

function build() {
  if ($('#sweep-list')) return;
  root().append(
    el('table', { id: 'sweep-list' },
      el('caption', { class: 'sr', text: 'Stored sweeps, newest first' }),
      el('thead', {}, el('tr', {}, ...['Id', 'Created', 'Status', 'Strategies', 'Sampling', 'Sequences', 'Jobs', 'Results', 'Missing']
        .map((h) => el('th', { scope: 'col', class: /Jobs|Results|Missing/.test(h) ? 'num' : undefined, text: h })))),
      el('tbody')),
    el('div', { id: 'sweep-detail', hidden: true },
      el('h3', { id: 'sweep-h' }),
      el('p', { id: 'sweep-progress', class: 'hint' }),
      el('form', { class: 'filters', id: 'sweep-controls', onsubmit: (e) => e.preventDefault() },
        el('label', { class: 'inline' }, 'phase ', el('select', { id: 'sweep-phase', onchange: (e) => { cur.phase = e.target.value; draw(); } })),
        el('label', { class: 'inline' }, 'curves (sequence) ', el('select', { id: 'sweep-sequence', onchange: (e) => { cur.sequence = e.target.value; draw(); } })),
        el('label', { class: 'inline' }, 'quality ', el('select', { id: 'sweep-quality', onchange: (e) => { cur.quality = e.target.value; draw(); } },
          ...QUALITY.map(([k, label]) => el('option', { value: k, text: label })))),
        el('span', { id: 'sweep-legend', class: 'legend' })),
      el('div', { class: 'sweep-plots' },
        ...AXES.map(([k, label], i) => el('figure', { class: 'plot' },
          el('figcaption', {}, el('b', { text: `quality vs ${label}` }), el('span', { class: 'hint', text: ' (solid: Pareto front per strategy)' })),
          el('canvas', { id: `sweep-plot-${i}`, width: 460, height: 260, role: 'img', 'aria-label': `quality against ${label}, one point per job`,
            onclick: (e) => pick(e, i) })))),
      el('p', { id: 'sweep-skipped', class: 'hint' }),
      el('div', { id: 'sweep-point', class: 'sweep-point', hidden: true }),
      el('h4', { text: 'Pareto front' }),
      el('table', { id: 'sweep-front' }, el('thead'), el('tbody'))));
}

export async function loadSweeps() {
  build();
  const r = await api('GET', '/sweeps?limit=100');
  cur.list = listOf(r.body, 'sweeps');
  $('#sweeps-meta').textContent = r.ok ? `${r.body?.total ?? cur.list.length} stored (matbench sweep collect --db)` : `unavailable: ${r.body?.error ?? r.status}`;
  $('#sweep-list tbody').replaceChildren(...cur.list.map((s) => el('tr', { 'data-id': s.id, class: cur.sweep?.id === s.id ? 'active-run' : undefined },
    el('td', {}, el('button', { type: 'button', class: 'link', onclick: () => { history.replaceState(null, '', `#sweep/${s.id}`); openSweep(s.id); } }, `#${s.id}`)),
    el('td', { text: fmtDate(s.created_at) }),
    el('td', { class: 'sweep-status', 'data-status': s.status ?? 'done' }, ...statusCell(s)),
    el('td', { text: (s.spec?.strategies ?? []).join(', ') }),
    el('td', { text: s.spec?.sampling ? `${s.spec.sampling}${s.spec.count ? ` × ${s.spec.count}` : ''}` : '–' }),
    el('td', { text: (s.spec?.sequences ?? []).map((q) => (typeof q === 'string' ? q : JSON.stringify(q))).join(', ') }),
    el('td', { class: 'num', text: String(s.jobs) }), el('td', { class: 'num', text: String(s.results) }),
    el('td', { class: `num${s.missing ? ' warn' : ''}`, text: String(s.missing) }))));
  if (!cur.list.length) $('#sweep-list tbody').append(el('tr', {}, el('td', { colspan: 9, class: 'hint',
    text: r.ok ? 'No sweeps stored: matbench sweep run SPEC --out DIR --db FILE (or sweep collect DIR --db FILE) on this server\'s database.' : '' })));
}

export async function openSweep(id) {
  build();
  const r = await api('GET', `/sweeps/${encodeURIComponent(id)}`);
  const box = $('#sweep-detail');
  box.hidden = false;
  if (!r.ok) { $('#sweep-h').textContent = `Sweep #${id}: ${r.body?.error ?? r.status}`; cur.sweep = null; draw(); return; }
  cur.sweep = r.body;
  cur.selected = null;
  const pts = cur.sweep.points ?? [];
  const phases = [...new Set(pts.flatMap((p) => (p.phases ?? []).map((ph) => ph.name)))];
  const seqs = [...new Set(pts.filter((p) => p.sequence_name !== undefined).map((p) => p.sequence_name))];
  if (!phases.includes(cur.phase)) cur.phase = phases[0] ?? null;
  if (!seqs.includes(cur.sequence)) cur.sequence = seqs[0] ?? null;
  $('#sweep-phase').replaceChildren(...phases.map((p) => el('option', { value: p, text: p, selected: p === cur.phase ? true : undefined })));
  $('#sweep-sequence').replaceChildren(...seqs.map((s) => el('option', { value: s, text: s, selected: s === cur.sequence ? true : undefined })));
  $('#sweep-quality').value = cur.quality;
  const s = cur.sweep;
  const running = s.status === 'running';
  $('#sweep-h').textContent = `Sweep #${s.id} · ${(s.spec?.strategies ?? []).join(', ')} · ${running ? 'started' : 'created'} ${fmtDate(s.started_at ?? s.created_at)}`;
  $('#sweep-progress').replaceChildren(...(running
    ? [...statusCell(s), ' · the Pareto front appears here when the sweep is collected.']
    : [`${s.results} of ${s.jobs} jobs have a result` +
       (s.missing ? `; ${s.missing} missing (sweep run-one them from ${s.dir}/jobs.txt, then sweep collect again)` : ' (complete)') +
       (s.status === 'interrupted' ? ' — the sweep run was interrupted.' : '.')]));
  $('#sweep-progress').dataset.status = s.status ?? 'done';
  for (const tr of $$rows()) tr.classList.toggle('active-run', Number(tr.dataset.id) === s.id);
  draw();
}
const $$rows = () => [...document.querySelectorAll('#sweep-list tbody tr')];

function draw() {
  const { out, skipped } = cur.sweep ? plotted() : { out: [], skipped: [] };
  cur.points = out;
  cur.front = paretoFront(out);
  cur.drawn = AXES.map((_, i) => drawScatter($(`#sweep-plot-${i}`), i, out));
  const strategies = [...new Set(out.map((p) => p.p.strategy))];
  $('#sweep-legend').replaceChildren(...strategies.map((s) => el('span', { class: 'lg' },
    el('span', { class: 'k', style: `background:${color(s)}` }), s)));
  $('#sweep-skipped').textContent = skipped.length
    ? `${skipped.length} job(s) of this phase not plotted: a metric is null (e.g. the search never settled).` : '';
  renderFront();
  renderPoint();
}

function paramsText(params) {
  return Object.entries(params ?? {}).map(([k, v]) => `${k}=${fmt(v, 4)}`).join(', ') || '(defaults)';
}

function renderFront() {
  const list = [...cur.front].sort((a, b) => a.p.strategy.localeCompare(b.p.strategy) || b.q - a.q);
  $('#sweep-front thead').replaceChildren(el('tr', {}, ...['job', 'strategy', 'parameters', 'seed', cur.quality, 'search time [s]', 'ripple p-p [N·m]', '']
    .map((h) => el('th', { scope: 'col', text: h }))));
  $('#sweep-front tbody').replaceChildren(...list.map((p) => el('tr', { 'data-job': p.p.job, 'data-strategy': p.p.strategy },
    el('td', { text: String(p.p.job) }), el('td', { text: p.p.strategy }), el('td', { text: paramsText(p.p.params) }),
    el('td', { text: String(p.p.seed ?? '–') }), el('td', { class: 'num', text: fmt(p.q, 4) }),
    el('td', { class: 'num', text: fmt(p.x[0], 4) }), el('td', { class: 'num', text: fmt(p.x[1], 4) }),
    el('td', {}, el('button', { type: 'button', class: 'small', onclick: () => { cur.selected = p.p; draw(); } }, 'Select')))));
}

function pick(ev, axis) {
  const c = ev.currentTarget, rect = c.getBoundingClientRect();
  const x = (ev.clientX - rect.left) * (c.width / rect.width), y = (ev.clientY - rect.top) * (c.height / rect.height);
  let best = null, bd = 100;
  for (const d of cur.drawn[axis] ?? []) {
    const dd = (d.px - x) ** 2 + (d.py - y) ** 2;
    if (dd < bd) { bd = dd; best = d.p; }
  }
  if (!best) return;
  cur.selected = best.p;
  draw();
}

function renderPoint() {
  const box = $('#sweep-point');
  const sel = cur.selected && cur.points.find((p) => p.p.job === cur.selected.job);
  box.hidden = !sel;
  if (!sel) return;
  const p = sel.p;
  box.dataset.job = String(p.job);
  box.replaceChildren(
    el('h4', { text: `Job ${p.job}: ${p.strategy} · ${p.sequence_name} · seed ${p.seed}${cur.front.has(sel) ? ' · on the front' : ''}` }),
    el('p', {}, el('b', { text: 'parameters: ' }), el('code', { id: 'sweep-point-params', text: paramsText(p.params) })),
    el('p', { text: `${cur.phase}: ${cur.quality} ${fmt(sel.q, 4)}, search time ${fmt(sel.x[0], 4)} s, ripple p-p ${fmt(sel.x[1], 4)} N·m` }),
    el('div', { class: 'row' },
      el('button', { type: 'button', onclick: () => emit('open-run', p.run_id) }, `Open run #${p.run_id}`),
      el('button', { type: 'button', class: 'primary', id: 'sweep-start', onclick: () => startWith(p) }, 'Start a run with these parameters'),
      el('span', { id: 'sweep-start-result', class: 'result', role: 'status', 'aria-live': 'polite' })));
}

// The job's strategy, parameters, sequence and seed as a new run on the server's rig.
async function startWith(p) {
  const out = $('#sweep-start-result');
  out.textContent = 'Starting…'; out.dataset.kind = '';
  const run = await api('GET', `/runs/${encodeURIComponent(p.run_id)}`);
  const seq = run.ok && run.body?.sequence?.steps ? run.body.sequence : p.sequence_name;
  const body = { strategy: p.strategy, params: p.params ?? {}, sequence: seq, seed: p.seed, pace: $('#pace')?.value || 'fast' };
  const r = await api('POST', '/runs', body);
  if (!r.ok) {
    out.textContent = `Not started: ${r.body?.error ?? r.status}${r.body?.field ? ` [${r.body.field}]` : ''}`;
    out.dataset.kind = 'error';
    return;
  }
  out.textContent = `Run #${r.body.id} started.`;
  out.dataset.kind = 'ok';
  emit('run:started', r.body.id, body);
}

export function sweepsState() {
  return { list: cur.list, sweep: cur.sweep?.id ?? null, phase: cur.phase, sequence: cur.sequence, quality: cur.quality,
    plotted: cur.points.length, front: [...cur.front].map((p) => p.p.job), selected: cur.selected?.job ?? null,
    // canvas pixels of each drawn point of the first plot (for tests: click one)
    positions: (cur.drawn[0] ?? []).map((d) => ({ job: d.p.p.job, x: d.px, y: d.py })) };
}

// Status of a sweep: a progress bar of the jobs done with the ETA while it runs; its state after.
function statusCell(s) {
  if (s.status !== 'running') return [s.status ?? 'done'];
  const stale = s.updated_at && Date.now() - Date.parse(s.updated_at) > 30000;
  return [el('progress', { max: String(s.jobs), value: String(s.done ?? s.results), 'aria-label': `sweep ${s.id}: jobs done` }), ' ',
    el('span', { class: 'sweep-eta', text: `${s.done ?? s.results} / ${s.jobs} jobs · ${eta(s.eta_s)}${stale ? ` · no progress since ${fmtDate(s.updated_at)}` : ''}` })];
}

function eta(sec) {
  if (typeof sec !== 'number' || !Number.isFinite(sec)) return 'ETA –';
  const t = Math.round(sec);
  return `ETA ${t >= 3600 ? `${Math.floor(t / 3600)} h ${Math.floor((t % 3600) / 60)} min` : t >= 60 ? `${Math.floor(t / 60)} min ${t % 60} s` : `${t} s`}`;
}

// While the page is shown: the list again every 5 s (a sweep started on a terminal appears), every
// 2 s and the open sweep too while one runs; the open one is reloaded once it is collected, so
// its front appears.
let polling = null;
function follow() {
  clearTimeout(polling);
  polling = null;
  if (current !== 'sweeps') return;
  const running = cur.list.some((s) => s.status === 'running');
  polling = setTimeout(async () => {
    if (current !== 'sweeps') return;
    const wasRunning = cur.sweep?.status === 'running' ? cur.sweep.id : null;
    await loadSweeps();
    if (wasRunning && cur.list.some((s) => s.id === wasRunning)) await openSweep(wasRunning);
    follow();
  }, running ? 2000 : 5000);
}

export function startSweeps() {
  build();
  on('view', (v) => { if (v === 'sweeps') loadSweeps().then(follow); });
}
