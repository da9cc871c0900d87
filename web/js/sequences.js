// Custom sequences: paste JSON or upload a .json file; a table of the steps (time, action,
// values, phase); the server's validation (POST /sequences/validate) shown at the row it names.
import { $, api, el, on, emit } from './util.js';
import { state } from './state.js';

export const CUSTOM = '__custom__';

export function customSequence() {
  try {
    return { value: JSON.parse($('#seq-json').value) };
  } catch (e) {
    return { error: `sequence JSON does not parse: ${e.message}` };
  }
}

// Row index named by a field path such as "steps[2].rate_Nm_per_s" or "sequence.steps[0]".
const rowOf = (field) => { const m = /steps\[(\d+)\]/.exec(field ?? ''); return m ? Number(m[1]) : null; };

function renderTable(seq, bad = null) {
  const tbody = $('#seq-table tbody');
  const steps = Array.isArray(seq?.steps) ? seq.steps : [];
  tbody.replaceChildren(...steps.map((s, i) => {
    const values = Object.entries(s).filter(([k]) => !['at_s', 'action', 'phase'].includes(k))
      .map(([k, v]) => `${k} = ${typeof v === 'object' ? JSON.stringify(v) : v}`).join(', ');
    const isBad = bad && bad.row === i;
    return el('tr', { 'data-row': i, class: isBad ? 'bad' : undefined },
      el('td', { text: String(i) }), el('td', { class: 'num', text: s.at_s ?? '–' }), el('td', { text: s.action ?? '–' }),
      el('td', { text: values }), el('td', { text: s.phase ?? '' }),
      el('td', { class: isBad ? 'bad' : undefined, text: isBad ? bad.message : '' }));
  }));
  if (bad && bad.row === null) tbody.prepend(el('tr', { class: 'bad' }, el('td', { colspan: 6, class: 'bad', text: bad.message })));
}

async function validate() {
  const out = $('#seq-result');
  const p = customSequence();
  $('#seq-json').removeAttribute('aria-invalid');
  if (p.error) { out.textContent = p.error; out.dataset.kind = 'error'; renderTable(null, { row: null, message: p.error }); return false; }
  const r = await api('POST', '/sequences/validate', p.value);
  if (r.ok) {
    const seq = r.body?.sequence ?? p.value;
    const ph = (seq.steps ?? []).filter((st) => st.phase).map((st) => `${st.phase} from ${st.at_s} s`);
    out.textContent = `Valid${seq.duration_s ? `: ${seq.duration_s} s` : ''}.` + (ph.length ? ` Phases: ${ph.join(', ')}.` : ' No metrics phase.');
    out.dataset.kind = 'ok';
    renderTable(seq);
    return true;
  }
  const field = r.body?.field ?? '';
  out.textContent = `${r.body?.error ?? 'invalid'}${field ? ` (field ${field})` : ''}`;
  out.dataset.kind = 'error';
  $('#seq-json').setAttribute('aria-invalid', 'true');
  renderTable(p.value, { row: rowOf(field), message: `${r.body?.error ?? 'invalid'}${field ? ` (${field})` : ''}` });
  return false;
}

function onSequenceChange() {
  const custom = $('#sequence').value === CUSTOM;
  $('#seq-custom').hidden = !custom;
  if (custom) {
    if (!$('#seq-json').value.trim()) loadTemplate();
    $('#seq-custom').scrollIntoView({ block: 'nearest' });
  }
  emit('sequence:selected', selectedSequence());
}

function loadTemplate() {
  const s = state.sequences[0];
  const t = s?.sequence ?? s?.definition ?? (s?.steps ? s : null);
  if (t) { $('#seq-json').value = JSON.stringify(t, null, 2); renderTable(t); }
  else $('#seq-result').textContent = 'The server did not send the built-in definitions.';
}

// The sequence JSON selected in the run panel (built-in or custom), or null.
export function selectedSequence() {
  const v = $('#sequence').value;
  if (v === CUSTOM) return customSequence().value ?? null;
  return state.sequences.find((s) => (s.id ?? s.name) === v) ?? null;
}

export function startSequences() {
  $('#sequence').addEventListener('change', onSequenceChange);
  on('sequence:changed', onSequenceChange);
  $('#seq-load').addEventListener('click', loadTemplate);
  $('#seq-validate').addEventListener('click', validate);
  $('#seq-json').addEventListener('input', () => { const p = customSequence(); if (p.value) renderTable(p.value); });
  $('#seq-file').addEventListener('change', async (e) => {
    const f = e.target.files?.[0];
    if (!f) return;
    $('#seq-json').value = await f.text();
    const p = customSequence();
    if (p.value) renderTable(p.value);
    await validate();
  });
  onSequenceChange();
}
