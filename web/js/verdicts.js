// Verdicts of a stored run (issue 12, OpenHTF-style measurements with validators): the run's
// overall verdict, each phase's, and each criterion's limit, measured value and verdict, as
// GET /runs/{id} gives them (phases[].criteria: {metric, min|max, value, verdict}). A run whose
// sequence has no criteria has no verdict (null), and says so.
import { $, el, fmt, on } from './util.js';

const LABEL = { pass: 'pass', fail: 'FAIL', not_measured: 'not measured' };

export function verdictBadge(v) {
  if (!v) return el('span', { class: 'badge v-none', 'data-verdict': '', text: 'no verdict' });
  return el('span', { class: `badge v-${v}`, 'data-verdict': v, text: LABEL[v] ?? v });
}

function section() {
  let s = $('#det-verdicts');
  if (s) return s;
  s = el('section', { id: 'det-verdicts', class: 'analysis', 'aria-labelledby': 'det-verdicts-h' },
    el('h3', { id: 'det-verdicts-h' }, 'Verdict ', el('span', { id: 'det-verdict' })),
    el('table', { id: 'criteria' },
      el('thead', {}, el('tr', {}, ...['phase', 'phase verdict', 'metric', 'limit', 'value', 'verdict']
        .map((h) => el('th', { scope: 'col', class: h === 'value' ? 'num' : undefined, text: h })))),
      el('tbody')),
    el('p', { id: 'criteria-none', class: 'hint', hidden: true }));
  $('#metrics').after(s);
  return s;
}

const phasesOf = (run) => {
  const p = run.phases ?? run.metrics ?? [];
  return Array.isArray(p) ? p : Object.entries(p).map(([name, m]) => ({ name, ...m }));
};
const limitOf = (c) => (c.min !== undefined && c.min !== null ? `≥ ${fmt(c.min, 4)}` : c.max !== undefined && c.max !== null ? `≤ ${fmt(c.max, 4)}` : '–');

export function renderVerdicts(id, run) {
  const s = section();
  if (!run) { s.hidden = true; return; }
  s.hidden = false;
  $('#det-verdict').replaceChildren(verdictBadge(run.verdict));
  const rows = [];
  for (const p of phasesOf(run)) {
    const crit = Array.isArray(p.criteria) ? p.criteria : [];
    crit.forEach((c, i) => rows.push(el('tr', { 'data-phase': p.name, 'data-metric': c.metric, 'data-verdict': c.verdict ?? '' },
      i === 0 ? el('th', { scope: 'row', rowspan: crit.length, text: p.name }) : null,
      i === 0 ? el('td', { rowspan: crit.length }, verdictBadge(p.verdict)) : null,
      el('td', { text: c.metric }),
      el('td', { text: limitOf(c) }),
      el('td', { class: 'num', text: fmt(c.value, 4) }),
      el('td', {}, verdictBadge(c.verdict)))));
  }
  $('#criteria tbody').replaceChildren(...rows);
  $('#criteria').hidden = !rows.length;
  const none = $('#criteria-none');
  none.hidden = rows.length > 0;
  none.textContent = run.status === 'queued' || run.status === 'running'
    ? 'The verdict is given when the run has ended.'
    : 'This run\'s sequence has no criteria: no verdict.';
}

export function startVerdicts() {
  on('stored:run', renderVerdicts);
}
