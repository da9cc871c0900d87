// The test record (issue 12): specimen (wheel/roller pair id), operator, notes and tags.
//  - Start form: a "Test record" fieldset whose values go into POST /runs (runpanel.js emits
//    'run:body' with the request body before sending it); the server validates them and
//    names the field (specimen, operator, notes, tags[i]).
//  - Run page: the record as stored, and the notes editable after the run (PATCH /runs/{id}
//    {"notes"}; the server keeps each edit as a notes_edited event, listed here).
import { $, api, el, fmtDate, listOf, on } from './util.js';

const cur = { id: null };

// "wet, issue 12 ,,x" -> ["wet", "issue 12", "x"]
export const parseTags = (text) => String(text ?? '').split(',').map((t) => t.trim()).filter(Boolean);

function startFields() {
  if ($('#record-fields')) return;
  const field = (id, label, input) => [el('label', { for: id, text: label }), input];
  const box = el('details', { id: 'record-fields', class: 'record' },
    el('summary', { text: 'Test record' }),
    ...field('rec-specimen', 'Specimen (wheel/roller pair)', el('input', { id: 'rec-specimen', name: 'specimen', maxlength: 100, autocomplete: 'off' })),
    ...field('rec-operator', 'Operator', el('input', { id: 'rec-operator', name: 'operator', maxlength: 100 })),
    ...field('rec-tags', 'Tags (comma-separated)', el('input', { id: 'rec-tags', name: 'tags', autocomplete: 'off' })),
    ...field('rec-notes', 'Notes', el('textarea', { id: 'rec-notes', name: 'notes', rows: 2 })));
  const anchor = $('#run-fields');
  anchor.after(box);
  // The operator's name stays for the next run on this browser.
  try { $('#rec-operator').value = localStorage.getItem('matbench.operator') ?? ''; } catch { /* no storage */ }
}

function addToBody(body) {
  const v = (id) => $(id)?.value.trim() ?? '';
  if (v('#rec-specimen')) body.specimen = v('#rec-specimen');
  if (v('#rec-operator')) {
    body.operator = v('#rec-operator');
    try { localStorage.setItem('matbench.operator', body.operator); } catch { /* no storage */ }
  }
  if (v('#rec-notes')) body.notes = $('#rec-notes').value;
  const tags = parseTags($('#rec-tags')?.value);
  if (tags.length) body.tags = tags;
}

function section() {
  let s = $('#det-record');
  if (s) return s;
  s = el('section', { id: 'det-record', class: 'analysis', 'aria-labelledby': 'det-record-h' },
    el('h3', { id: 'det-record-h', text: 'Test record' }),
    el('dl', { id: 'record-meta', class: 'meta-grid' }),
    el('label', { for: 'record-notes', text: 'Notes' }),
    el('textarea', { id: 'record-notes', rows: 3 }),
    el('div', { class: 'row' },
      el('button', { type: 'button', id: 'record-save', onclick: () => saveNotes() }, 'Save notes'),
      el('span', { id: 'record-result', class: 'result', role: 'status', 'aria-live': 'polite' })),
    el('ol', { id: 'record-edits', class: 'events-list' }));
  $('#det-meta').after(s);
  return s;
}

function renderRecord(run) {
  const tags = Array.isArray(run.tags) ? run.tags : [];
  $('#record-meta').replaceChildren(
    ...[['specimen', run.specimen], ['operator', run.operator]].flatMap(([k, v]) =>
      [el('dt', { text: k }), el('dd', { 'data-key': k, text: v || '–' })]),
    el('dt', { text: 'tags' }),
    el('dd', { 'data-key': 'tags' }, ...(tags.length ? tags.map((t) => el('span', { class: 'badge tag', text: t })) : ['–'])));
  $('#record-notes').value = run.notes ?? '';
  const edits = listOf(run.events ?? [], 'events').filter((e) => e.type === 'notes_edited');
  $('#record-edits').replaceChildren(...edits.map((e) => el('li', { class: 'ev' },
    `notes edited${e.at || e.created_at ? ` ${fmtDate(e.at ?? e.created_at)}` : ''}: `,
    el('del', { text: e.data?.old ?? '' }), ' → ', el('ins', { text: e.data?.new ?? '' }))));
}

async function saveNotes() {
  const id = cur.id;
  if (!id) return;
  const out = $('#record-result');
  out.textContent = 'Saving…'; out.dataset.kind = '';
  const r = await api('PATCH', `/runs/${encodeURIComponent(id)}`, { notes: $('#record-notes').value });
  if (cur.id !== id) return;
  if (!r.ok) {
    out.textContent = `Not saved: ${r.body?.error ?? r.status}${r.body?.field ? ` [${r.body.field}]` : ''}`;
    out.dataset.kind = 'error';
    return;
  }
  renderRecord(r.body);
  out.textContent = 'Notes saved (the edit is kept in the run\'s events).';
  out.dataset.kind = 'ok';
}

function open(id, run) {
  const s = section();
  cur.id = id;
  $('#record-result').textContent = '';
  if (!run) { s.hidden = true; return; }
  s.hidden = false;
  renderRecord(run);
}

export function startRecord() {
  startFields();
  on('run:body', addToBody);
  on('stored:run', open);
}
