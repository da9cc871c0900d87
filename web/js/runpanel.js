// Run panel: strategy, sequence, pace, seed and Start in view; the strategy's parameters in a
// drawer, grouped, from the server's schema (GET /strategies). A server error naming a field is
// shown at that field, which is scrolled into view. While a run is active (started here or by
// any other client) the fields show that run's settings, read-only.
import { $, $$, api, el, emit, fmt, listOf, on, onFrame, prettyUnit } from './util.js';
import { state } from './state.js';
import { CUSTOM, customSequence } from './sequences.js';

const specDefault = (p) => p.default ?? p.default_value ?? p.value;
const paramSpecs = (s) => listOf(s.params ?? s.parameters ?? s.schema ?? [], 'params');
let following = null;   // id of the run whose settings the form shows, or null

// The preset selector sits under the strategy select; it is built here so the start form's
// markup stays as it is. Options come from GET /strategies ("default" first, then "paper").
function presetSelect() {
  let sel = document.getElementById('preset');
  if (!sel) {
    const label = el('label', { for: 'preset', text: 'Preset' });
    sel = el('select', { id: 'preset', name: 'preset',
      title: 'default: matbench\'s robust strategy; paper: the algorithm as literally as the paper gives it' });
    $('#strategy').after(label, sel);
    sel.addEventListener('change', applyPreset);
  }
  return sel;
}
const presetsOf = (s) => listOf(s?.presets ?? [], 'presets');

// Fills the parameter inputs with the schema defaults overridden by the selected preset's values
// (these become what "Reset to defaults" restores).
function applyPreset() {
  const s = state.strategies.find((x) => x.id === $('#strategy').value);
  const chosen = presetsOf(s).find((p) => p.name === presetSelect().value);
  const values = chosen?.values ?? {};
  for (const i of $$('#param-fields input')) {
    const base = i.dataset.schemaDefault ?? i.dataset.default;
    i.dataset.schemaDefault = base;
    i.dataset.default = i.name in values ? values[i.name] : base;
    i.value = i.dataset.default;
  }
}
let ownValues = null;   // the operator's form values, restored when the followed run ends

export function renderParamForm() {
  const s = state.strategies.find((x) => x.id === $('#strategy').value);
  const box = $('#param-fields');
  box.replaceChildren();
  if (!s) return;
  $('#strategy-desc').textContent = s.description ?? s.title ?? '';
  const GROUP_TITLES = { strategy: `${s.title ?? s.id} (${s.id})`, slip: 'Slip controller (all strategies)' };
  const groups = new Map();
  for (const p of paramSpecs(s)) {
    const g = p.group ?? 'strategy';
    if (!groups.has(g)) groups.set(g, []);
    groups.get(g).push(p);
  }
  let n = 0;
  for (const [group, specs] of groups) {
    if (groups.size > 1) box.append(el('h4', { text: GROUP_TITLES[group] ?? group }));
    for (const p of specs) {
      n++;
      const id = `param-${p.name}`;
      const d = specDefault(p);
      // Arrow-key step: about a hundredth of the range, rounded to a power of ten.
      const span = Number(p.max) - Number(p.min);
      const step = p.step ?? (Number.isFinite(span) && span > 0
        ? Number((10 ** Math.floor(Math.log10(span / 100))).toPrecision(1)) : 'any');
      box.append(el('div', { class: 'param', 'data-group': group },
        el('label', { for: id, title: p.description ?? '' }, p.name),
        el('input', {
          id, type: 'number', name: p.name, value: d, step, min: p.min, max: p.max,
          'data-default': d, 'data-field': `params.${p.name}`, title: p.description ?? '',
          'aria-describedby': `${id}-range`,
        }),
        el('span', { class: 'unit', title: p.unit ?? '' }, p.unit && p.unit !== '-' ? p.unit : ''),
        el('span', { class: 'range', id: `${id}-range` },
          `${fmt(p.min, 4)} … ${fmt(p.max, 4)} ${prettyUnit(p.unit)}${p.description ? ' — ' + p.description : ''}`)));
    }
  }
  $('#params-count').textContent = `(${n})`;
  if (!n) box.append(el('p', { class: 'hint', text: 'No parameters.' }));
  const sel = presetSelect();
  const keep = sel.value;
  const presets = presetsOf(s);
  sel.replaceChildren(...(presets.length ? presets : [{ name: 'default' }]).map((p) =>
    el('option', { value: p.name, text: p.name, title: p.description ?? '' })));
  sel.value = presets.some((p) => p.name === keep) ? keep : 'default';
  applyPreset();
}

export async function loadStrategies() {
  const r = await api('GET', '/strategies');
  state.strategies = listOf(r.body, 'strategies');
  state.slipParams = r.body?.slip_params ?? [];
  $('#strategy').replaceChildren(...state.strategies.map((s) =>
    el('option', { value: s.id, text: s.title ? `${s.title} (${s.id})` : s.id })));
  $('#f-strategy').replaceChildren(el('option', { value: '', text: 'all' }),
    ...state.strategies.map((s) => el('option', { value: s.id, text: s.id })));
  if (!r.ok) emit('message', `Could not load strategies: ${r.body?.error ?? r.status}`, 'error');
  renderParamForm();
}

export async function loadSequences() {
  const r = await api('GET', '/sequences');
  state.sequences = listOf(r.body, 'sequences').map((s) => (typeof s === 'string' ? { name: s } : s));
  $('#sequence').replaceChildren(
    ...state.sequences.map((s) => {
      const id = s.id ?? s.name;
      const dur = s.duration_s ?? s.sequence?.duration_s;
      return el('option', { value: id, text: dur ? `${id} (${dur} s)` : id });
    }),
    el('option', { value: CUSTOM, text: 'Custom (paste or upload)…' }));
}

function clearFieldErrors() {
  for (const e of $$('[aria-invalid="true"]')) e.removeAttribute('aria-invalid');
  for (const e of $$('.field-error')) e.remove();
}

// Marks the input that the server's {"field"} names ("params.v_slip_ref", "seed", "pace",
// "strategy", "sequence…"), writes the message under it, opens the drawer and scrolls it into view.
function showFieldError(field, message) {
  if (!field) return null;
  const f = String(field);
  const pname = f.replace(/^params\./, '').replace(/^strategy\.params\./, '');
  let target = document.getElementById(`param-${pname}`);
  if (!target && f.startsWith('sequence')) target = $('#sequence').value === CUSTOM ? $('#seq-json') : $('#sequence');
  if (!target && /^(strategy|preset|pace|seed)$/.test(f)) target = document.getElementById(f);
  if (!target) return null;
  target.setAttribute('aria-invalid', 'true');
  if (target.closest('#params-drawer')) $('#params-drawer').open = true;
  const msg = el('p', { class: 'field-error', role: 'alert', id: `${target.id}-error`, text: message });
  const holder = target.closest('.param');
  if (holder) holder.append(msg); else target.after(msg);
  target.setAttribute('aria-errormessage', msg.id);
  target.scrollIntoView({ block: 'center' });
  target.focus({ preventScroll: true });
  return target;
}

function collectRunBody() {
  const params = {};
  for (const input of $$('#param-fields input')) {
    if (input.value === '') continue;
    params[input.name] = Number(input.value);   // the server owns the range check
  }
  let sequence = $('#sequence').value;
  if (sequence === CUSTOM) {
    const p = customSequence();
    if (p.error) return { error: p.error, field: 'sequence' };
    sequence = p.value;
  }
  const body = { strategy: $('#strategy').value, preset: presetSelect().value, params, sequence, pace: $('#pace').value };
  const seed = $('#seed').value;
  if (seed !== '') body.seed = Number(seed);
  emit('run:body', body);   // other modules add their fields (record.js: the test record)
  return { body };
}

async function submit(ev) {
  ev.preventDefault();
  clearFieldErrors();
  const out = $('#start-result');
  if (state.interlock?.latched) {
    out.textContent = `Refused: the rig is interlocked (${state.interlock.reason}). Reset the interlock first.`;
    out.dataset.kind = 'error';
    return;
  }
  const c = collectRunBody();
  if (c.error) { out.textContent = c.error; out.dataset.kind = 'error'; showFieldError(c.field, c.error); return; }
  $('#start').disabled = true;
  out.textContent = 'Starting…'; out.dataset.kind = '';
  const r = await api('POST', '/runs', c.body);
  updateStart();
  if (r.status === 201 || r.ok) {
    out.textContent = `Run #${r.body?.id} started.`;
    out.dataset.kind = 'ok';
    state.startedHere.add(r.body?.id);
    emit('run:started', r.body?.id, c.body);
  } else if (r.status === 409 && r.body?.field === 'interlock') {
    out.textContent = `Refused: ${r.body?.error ?? 'the rig is interlocked'}. Reset the interlock first.`;
    out.dataset.kind = 'error';
    emit('refresh-status');
  } else if (r.status === 409) {
    out.textContent = `The rig is busy: ${r.body?.error ?? 'another run holds it'}. Wait for it or abort it.`;
    out.dataset.kind = 'error';
  } else {
    const field = r.body?.field;
    const text = `Not started: ${r.body?.error ?? `HTTP ${r.status}`}${field ? ` [${field}]` : ''}`;
    out.textContent = text;
    out.dataset.kind = 'error';
    showFieldError(field, r.body?.error ?? text);
  }
}

// Start is refused (disabled, with the reason) while the link is lost or the rig interlocked.
function updateStart() {
  const btn = $('#start');
  let why = '';
  if (state.link !== 'up') why = 'connection to the server lost';
  else if (state.interlock?.latched) why = `interlocked (${state.interlock.reason ?? '?'})`;
  btn.disabled = !!why;
  btn.title = why ? `Start refused: ${why}` : 'Start the run';
  btn.textContent = why ? `Start refused: ${why}` : 'Start';
}

// Another client's run (or ours): show its settings, read-only, until it ends.
function follow() {
  const run = state.activeRun;
  const info = run ? state.runInfo.get(run.id) : null;
  const note = $('#follow-note');
  if (run && info && following !== run.id) {
    if (following === null) ownValues = snapshot();
    following = run.id;
    if ([...$('#strategy').options].some((o) => o.value === info.strategy) && $('#strategy').value !== info.strategy) {
      $('#strategy').value = info.strategy; renderParamForm();
    }
    if (info.preset && [...presetSelect().options].some((o) => o.value === info.preset)) presetSelect().value = info.preset;
    for (const [k, v] of Object.entries(info.params ?? {})) {
      const i = document.getElementById(`param-${k}`);
      if (i) i.value = v;
    }
    const sname = info.sequence_name || info.sequence?.name;
    if ([...$('#sequence').options].some((o) => o.value === sname)) $('#sequence').value = sname;
    if (info.pace) $('#pace').value = info.pace;
    if (info.seed !== undefined && info.seed !== null) $('#seed').value = info.seed;
    $('#run-fields').disabled = true;
    $('#param-fields').inert = true;
    note.hidden = false;
    note.textContent = `Showing the settings of run #${run.id} (${state.startedHere.has(run.id) ? 'started here' : 'started by another client'}), read-only while it runs.`;
  } else if (!run && following !== null) {
    following = null;
    $('#run-fields').disabled = false;
    $('#param-fields').inert = false;
    note.hidden = true;
    if (ownValues) restore(ownValues);
    ownValues = null;
  }
}
function snapshot() {
  return { strategy: $('#strategy').value, preset: presetSelect().value, sequence: $('#sequence').value,
    pace: $('#pace').value, seed: $('#seed').value, params: Object.fromEntries($$('#param-fields input').map((i) => [i.name, i.value])) };
}
function restore(v) {
  $('#strategy').value = v.strategy; renderParamForm();
  presetSelect().value = v.preset; applyPreset();
  for (const [k, x] of Object.entries(v.params)) { const i = document.getElementById(`param-${k}`); if (i) i.value = x; }
  $('#sequence').value = v.sequence; $('#pace').value = v.pace; $('#seed').value = v.seed;
  emit('sequence:changed');
}

export function startRunPanel() {
  $('#start-form').addEventListener('submit', submit);
  $('#strategy').addEventListener('change', renderParamForm);
  $('#params-reset').addEventListener('click', () => {
    for (const i of $$('#param-fields input')) i.value = i.dataset.default;
    clearFieldErrors();
  });
  on('status', () => onFrame('runpanel', () => { follow(); updateStart(); }));
  on('runinfo', () => onFrame('runpanel', () => { follow(); updateStart(); }));
  on('link', () => onFrame('runpanel', updateStart));
  on('interlock', () => onFrame('runpanel', updateStart));
  // "Run #N started." is true only while it runs: its end replaces it (an E-STOP or fault would
  // otherwise leave a green "started" under the red interlock box).
  on('live:event', (m) => {
    const out = $('#start-result');
    if (m.kind !== 'run_end') return;
    // "The rig is busy: run N holds the rig" is over once run N ended.
    if (out.dataset.kind === 'error' && new RegExp(`\\brun #?${m.run} holds`).test(out.textContent)) {
      out.textContent = ''; out.dataset.kind = ''; return;
    }
    if (out.dataset.kind !== 'ok' || out.textContent !== `Run #${m.run} started.`) return;
    out.textContent = `Run #${m.run} ended: ${m.status ?? '?'}${m.reason ? ` (${m.reason})` : ''}.`;
    out.dataset.kind = m.status === 'completed' ? 'done' : 'warn';
  });
}
