// History: the stored runs, newest first, filtered and paged; the active run's row follows the
// run live (its state, Delete disabled); a run whose recording is incomplete carries a badge.
// Rows can be selected for the compare page; Details opens the run in the stored-run view.
import { $, $$, api, el, emit, fmt, fmtDate, listOf, on, onFrame, setText } from './util.js';
import { state } from './state.js';

const hist = { offset: 0, total: null, rows: [], ticket: 0, selected: new Set(), lastActive: null };

function phaseMu(run, phase) {
  const m = run.metrics ?? run.phases;
  if (Array.isArray(m)) return m.find((p) => p.name === phase)?.mu_hat;
  return m?.[phase]?.mu_hat;
}
export const seqName = (r) => (typeof r.sequence === 'string' ? r.sequence : r.sequence?.name ?? r.sequence_name ?? '–');
export const recordingIncomplete = (run) => /recording incomplete/.test(run.reason ?? '');

function statusCell(run) {
  const active = state.activeRun && state.activeRun.id === run.id;
  const st = active ? state.activeRun.state : run.status;
  return [el('span', { class: `badge s-${active ? 'running' : run.status}`, text: st ?? '–' }),
    recordingIncomplete(run) ? el('span', { class: 'badge b-loss', title: run.reason, text: 'recording incomplete' }) : null];
}

export async function loadHistory() {
  const limit = Number($('#f-limit').value);
  const q = new URLSearchParams({ limit, offset: hist.offset });
  if ($('#f-strategy').value) q.set('strategy', $('#f-strategy').value);
  if ($('#f-status').value) q.set('status', $('#f-status').value);
  emit('history:query', q);   // other filters (histverdict.js: verdict, record search)
  const ticket = ++hist.ticket;
  const r = await api('GET', `/runs?${q}`);
  if (ticket !== hist.ticket) return;   // a newer request was sent meanwhile: it renders
  const rows = listOf(r.body, 'runs');
  hist.rows = rows;
  hist.total = r.body?.total ?? null;
  const activeId = state.activeRun?.id;
  $('#runs tbody').replaceChildren(...rows.map((run) => {
    const active = run.id === activeId;
    return el('tr', { 'data-id': run.id, 'data-status': run.status, class: active ? 'active-run' : undefined },
      el('td', {}, el('input', { type: 'checkbox', class: 'sel', 'aria-label': `Select run ${run.id} for comparison`,
        checked: hist.selected.has(run.id) ? true : undefined,
        onchange: (e) => { if (e.target.checked) hist.selected.add(run.id); else hist.selected.delete(run.id); updateCompareButton(); } }), ' ',
      el('button', { type: 'button', class: 'link', onclick: () => emit('open-run', run.id), 'aria-label': `Details of run ${run.id}` }, `#${run.id}`)),
      el('td', { text: fmtDate(run.created_at ?? run.created) }),
      el('td', { text: run.strategy ?? '–' }),
      el('td', { text: seqName(run) }),
      el('td', { text: run.pace ?? '–' }),
      el('td', { class: 'st' }, ...statusCell(run)),
      el('td', { class: 'num', text: fmt(phaseMu(run, 'dry')) }),
      el('td', { class: 'num', text: fmt(phaseMu(run, 'wet')) }),
      el('td', { class: 'acts' },
        el('button', { type: 'button', onclick: () => emit('open-run', run.id) }, 'Details'),
        el('button', { type: 'button', class: 'danger del', onclick: () => deleteRun(run.id),
          disabled: active || run.status === 'queued' || run.status === 'running' ? true : undefined,
          'aria-label': `Delete run ${run.id}` }, 'Delete')));
  }));
  emit('history:rows', rows);
  if (!rows.length) $('#runs tbody').append(el('tr', {}, el('td', { colspan: 9, class: 'hint', text: r.ok ? 'No runs.' : `History unavailable: ${r.body?.error ?? r.status}` })));
  const from = rows.length ? hist.offset + 1 : hist.offset;
  $('#page-info').textContent = `${from}–${hist.offset + rows.length}${hist.total !== null ? ` of ${hist.total}` : ''}`;
  $('#prev').disabled = hist.offset === 0;
  $('#next').disabled = hist.total !== null ? hist.offset + rows.length >= hist.total : rows.length < limit;
  updateCompareButton();
}

function updateCompareButton() {
  const b = $('#hist-compare');
  b.disabled = hist.selected.size < 2;
  b.textContent = `Compare selected (${hist.selected.size})`;
}

async function deleteRun(id) {
  if (!confirm(`Delete run #${id} and its samples?`)) return;
  const r = await api('DELETE', `/runs/${encodeURIComponent(id)}`);
  if (!r.ok) emit('message', `Delete failed: ${r.body?.error ?? r.status}`, 'error');
  hist.selected.delete(id);
  emit('run:deleted', id);
  loadHistory();
}

// Each status tick: the active run's row shows its state now; a run appearing or ending reloads.
function followActive() {
  const id = state.activeRun?.id ?? null;
  if (id !== hist.lastActive) {
    hist.lastActive = id;
    loadHistory();
    return;
  }
  if (!id) return;
  const tr = $(`#runs tbody tr[data-id="${id}"]`);
  if (!tr) return;
  const badge = tr.querySelector('td.st .badge');
  if (badge) setText(badge, state.activeRun.state);
  tr.querySelector('button.del')?.setAttribute('disabled', '');
}

export function startHistory() {
  $('#hist-refresh').addEventListener('click', loadHistory);
  for (const id of ['#f-strategy', '#f-status', '#f-limit']) {
    $(id).addEventListener('change', () => { hist.offset = 0; loadHistory(); });
  }
  $('#prev').addEventListener('click', () => { hist.offset = Math.max(0, hist.offset - Number($('#f-limit').value)); loadHistory(); });
  $('#next').addEventListener('click', () => { hist.offset += Number($('#f-limit').value); loadHistory(); });
  $('#hist-compare').addEventListener('click', () => emit('compare-runs', [...hist.selected].sort((a, b) => a - b)));
  on('status', () => onFrame('history-active', followActive));
  on('run:started', () => loadHistory());
  on('live:event', (m) => { if (m.kind === 'run_end') setTimeout(loadHistory, 200); });
  on('link', (s) => { if (s === 'up') loadHistory(); });
}
export { hist };
