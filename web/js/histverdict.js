// History by verdict and test record (issue 12): a verdict filter (GET /runs?verdict=) and a
// search box (GET /runs?q=: a substring of specimen, operator, notes or a tag) in the history
// filters, and each run's verdict as a badge beside its status. history.js emits
// 'history:query' with the query it is about to send and 'history:rows' with what it rendered.
import { $, el, on } from './util.js';
import { hist, loadHistory } from './history.js';
import { verdictBadge } from './verdicts.js';

function build() {
  if ($('#f-verdict')) return;
  const anchor = $('#f-status')?.closest('label');
  const verdict = el('label', { class: 'inline' }, 'verdict ',
    el('select', { id: 'f-verdict' }, el('option', { value: '', text: 'all' }), el('option', { value: 'pass', text: 'pass' }),
      el('option', { value: 'fail', text: 'fail' }), el('option', { value: 'not_measured', text: 'not measured' })));
  const search = el('label', { class: 'inline' }, 'record ',
    el('input', { id: 'f-q', type: 'search', size: 14, placeholder: 'specimen, operator, tag…', 'aria-label': 'search specimen, operator, notes and tags' }));
  if (anchor) anchor.after(verdict, search); else $('#hist-filter')?.prepend(verdict, search);
  const reload = () => { hist.offset = 0; loadHistory(); };
  $('#f-verdict').addEventListener('change', reload);
  let timer = null;
  $('#f-q').addEventListener('input', () => { clearTimeout(timer); timer = setTimeout(reload, 300); });
}

export function startHistoryVerdicts() {
  build();
  on('history:query', (q) => {
    if ($('#f-verdict')?.value) q.set('verdict', $('#f-verdict').value);
    if ($('#f-q')?.value.trim()) q.set('q', $('#f-q').value.trim());
  });
  on('history:rows', (rows) => {
    for (const run of rows) {
      const td = $(`#runs tbody tr[data-id="${run.id}"] td.st`);
      if (td && run.verdict) td.append(' ', verdictBadge(run.verdict));
    }
  });
}
