// Stored comparisons on the compare page: GET /comparisons (newest first, paged) with each
// one's entries, strategies, sequence and date; Open shows it (#compare?c=ID), Delete removes
// it (DELETE /comparisons/{id}: the admin role when authentication is on, as REST requires;
// a refusal shows the server's own message at the list).
import { $, api, el, emit, fmtDate, listOf, on, setText } from './util.js';
import { whoami } from './access.js';
import { current } from './views.js';

const PAGE = 20;
const list = { offset: 0, total: null, rows: [], open: null };

// The strategy ids a comparison ran: its request's strategies (ids or {strategy, label}), or
// the stored runs it compared.
function strategiesOf(c) {
  const req = c.request ?? {};
  if (Array.isArray(req.runs)) return `runs ${req.runs.map((r) => `#${r}`).join(', ')}`;
  const ids = listOf(req.strategies ?? []).map((s) => (typeof s === 'string' ? s : s?.strategy)).filter(Boolean);
  return [...new Set(ids)].join(', ') || '–';
}

export async function loadComparisons() {
  const r = await api('GET', `/comparisons?limit=${PAGE}&offset=${list.offset}`);
  const tbody = $('#cmp-list tbody');
  list.rows = r.ok ? listOf(r.body, 'comparisons') : [];
  list.total = r.ok ? r.body.total ?? null : null;
  const admin = !whoami()?.auth || whoami()?.role === 'admin';
  tbody.replaceChildren(...list.rows.map((c) => el('tr', { 'data-id': String(c.id), class: c.id === list.open ? 'open' : undefined },
    el('td', { class: 'num', text: `#${c.id}` }),
    el('td', { text: listOf(c.labels ?? []).join(', ') || '–' }),
    el('td', { text: strategiesOf(c) }),
    el('td', { text: c.sequence ?? '–' }),
    el('td', { text: fmtDate(c.created_at) }),
    el('td', { class: 'acts' },
      el('button', { type: 'button', class: 'open', onclick: () => emit('compare-open', c.id), 'aria-label': `Open comparison ${c.id}` }, 'Open'),
      el('button', { type: 'button', class: 'del', onclick: () => remove(c.id), 'aria-label': `Delete comparison ${c.id}`,
        title: admin ? undefined : `the server lets the admin role delete (you are ${whoami()?.role})` }, 'Delete')))));
  if (!list.rows.length) {
    tbody.append(el('tr', {}, el('td', { colspan: 6, class: 'hint', text: r.ok ? 'No stored comparisons.' : `Comparisons unavailable: ${r.body?.error ?? r.status}` })));
  }
  setText($('#cmp-stored-count'), list.total !== null ? `(${list.total})` : '');
  const from = list.rows.length ? list.offset + 1 : list.offset;
  setText($('#cmp-page-info'), `${from}–${list.offset + list.rows.length}${list.total !== null ? ` of ${list.total}` : ''}`);
  $('#cmp-prev').disabled = list.offset === 0;
  $('#cmp-next').disabled = list.total !== null ? list.offset + list.rows.length >= list.total : list.rows.length < PAGE;
}

async function remove(id) {
  if (!confirm(`Delete comparison #${id}? Its runs stay in the history.`)) return;
  const out = $('#cmp-list-result');
  const r = await api('DELETE', `/comparisons/${encodeURIComponent(id)}`);
  out.textContent = r.ok ? `Comparison #${id} deleted.` : `Delete of comparison #${id} failed: ${r.body?.error ?? r.status}`;
  out.dataset.kind = r.ok ? 'ok' : 'error';
  if (r.ok && list.open === id) emit('compare-deleted', id);
  if (r.ok && list.rows.length === 1 && list.offset > 0) list.offset = Math.max(0, list.offset - PAGE);
  loadComparisons();
}

// The comparison shown now (its row is marked), or null.
export function markOpen(id) {
  list.open = id;
  for (const tr of document.querySelectorAll('#cmp-list tbody tr[data-id]')) tr.classList.toggle('open', Number(tr.dataset.id) === id);
}

export function startComparisonList() {
  $('#cmp-prev').addEventListener('click', () => { list.offset = Math.max(0, list.offset - PAGE); loadComparisons(); });
  $('#cmp-next').addEventListener('click', () => { list.offset += PAGE; loadComparisons(); });
  on('view', (v) => { if (v === 'compare') loadComparisons(); });
  on('access', () => { if (current === 'compare') loadComparisons(); });   // the role is known now
}
export { list as cmpList };
