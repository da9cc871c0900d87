// Alarms: one banner per fault, E-STOP and link loss, with its time and reason, that stays until
// the operator acknowledges it; and the interlock the server latches after an E-STOP or a
// faulted run (GET /status "interlock", POST /reset): shown with its reason, Start refused
// until Reset.
import { $, api, el, emit, on, onFrame } from './util.js';
import { state } from './state.js';

const banners = new Map();   // key -> {key, kind, level, text, at: Date}

export function raise(key, kind, text, level = 'red') {
  if (banners.has(key)) return;
  banners.set(key, { key, kind, level, text, at: new Date() });
  onFrame('alarms', render);
}
// One banner per incident, one entry per banner: what arrives within 3 s of an E-STOP or a
// fault (the console's own "E-STOP sent", the server's alarm event, the run's end, the
// interlock it latched) joins that incident instead of being listed again. The banner says the
// most serious, most specific report (an E-STOP before a fault before the latch; the server's
// report naming the run before this console's "sent") and, once, that the rig is interlocked.
const RANK = { estop: 3, fault: 2, interlock: 1 };
function raiseIncident(key, kind, text, level = 'red', detail = 1) {
  if (banners.has(key)) return;
  const now = Date.now();
  const recent = [...new Set(banners.values())].reverse()
    .find((b) => b.kind in RANK && now - b.at.getTime() < 3000);
  if (!recent) {
    raise(key, kind, text, level);
    const b = banners.get(key);
    if (kind === 'interlock') b.latched = text; else b.head = { rank: RANK[kind], detail, text };
    b.text = textOf(b);
    return;
  }
  if (kind === 'interlock') recent.latched ??= text;
  else if (!recent.head || RANK[kind] > recent.head.rank || (RANK[kind] === recent.head.rank && detail > recent.head.detail))
    recent.head = { rank: RANK[kind], detail, text };
  if ((RANK[kind] ?? 0) > (RANK[recent.kind] ?? 0)) recent.kind = kind;
  recent.text = textOf(recent);
  recent.keys = [...(recent.keys ?? []), key];
  banners.set(key, recent);   // a later event with the same key finds it, and is not repeated
  onFrame('alarms', render);
}
function textOf(b) {
  if (!b.head) return b.latched;
  return b.latched ? `${b.head.text} · rig interlocked — Reset to start again` : b.head.text;
}
export function acknowledge(key) {
  const b = banners.get(key);
  for (const k of [key, ...(b?.keys ?? []), b?.key]) banners.delete(k);
  onFrame('alarms', render);
}
export const activeAlarms = () => [...new Set(banners.values())];

function render() {
  const box = $('#alarms');
  box.replaceChildren(...[...new Set(banners.values())].map((b) => el('div', {
    class: 'alarm', role: 'alert', 'data-kind': b.kind, 'data-level': b.level, 'data-key': b.key,
  }, el('time', { datetime: b.at.toISOString(), text: b.at.toLocaleTimeString() }),
  el('span', { class: 'what', text: b.text }),
  el('button', { type: 'button', class: 'ack', onclick: () => acknowledge(b.key), 'aria-label': `Acknowledge: ${b.text}` }, 'Acknowledge'))));
}

function renderInterlock() {
  const il = state.interlock;
  const box = $('#interlock');
  const latched = !!il?.latched;
  box.hidden = !latched;
  if (latched) {
    const since = il.since ? new Date(il.since).toLocaleTimeString() : '';
    $('#interlock-text').textContent = `Interlocked: ${il.reason ?? 'unknown reason'}` +
      `${il.run ? ` (run #${il.run})` : ''}${since ? ` since ${since}` : ''}. Start is refused until Reset.`;
    $('#reset').disabled = !!state.activeRun || state.link !== 'up';
  }
  emit('interlock', il);
}

async function reset() {
  const out = $('#reset-result');
  const r = await api('POST', '/reset', {});
  if (r.ok) {
    out.textContent = '';
    if (r.body?.interlock) state.interlock = r.body.interlock;
  } else {
    out.textContent = `Reset refused: ${r.body?.error ?? `HTTP ${r.status}`}`;
    out.dataset.kind = 'error';
  }
  onFrame('interlock', renderInterlock);
}

export function startAlarms() {
  $('#reset').addEventListener('click', reset);
  on('live:event', (m) => {
    const run = m.run ? `run #${m.run}` : 'no run';
    const at = typeof m.t === 'number' ? ` at t = ${m.t.toFixed(2)} s` : '';
    if (m.kind === 'alarm' && m.alarm === 'abort_requested') {
      // an operator's Abort: not a fault, no banner (the events list and history say it)
    } else if (m.kind === 'alarm' && m.alarm === 'estop') {
      raiseIncident(`estop:${m.run}`, 'estop', `E-STOP — ${run}${at}: torque zeroed at once, wheel drive disabled`, 'red', m.run ? 3 : 2);
    } else if (m.kind === 'alarm') {
      raiseIncident(`alarm:${m.run}:${m.alarm}`, 'fault', `FAULT ${m.alarm ?? ''} — ${run}${at}: torque zeroed, wheel drive disabled`, 'red', 3);
    } else if (m.kind === 'run_end' && m.status === 'faulted') {
      if (![...banners.keys()].some((k) => k.startsWith(`alarm:${m.run}:`)))
        raiseIncident(`alarm:${m.run}:end`, 'fault', `FAULT — ${run} ended faulted${m.reason ? `: ${m.reason}` : ''}${at}`);
    } else if (m.kind === 'run_end' && /e-?stop/i.test(m.reason ?? '')) {
      raiseIncident(`estop:${m.run}`, 'estop', `E-STOP — ${run} stopped${at}`, 'red', 2);
    } else if (m.kind === 'interlock') {
      state.interlock = { latched: !!m.latched, reason: m.reason ?? null, run: m.run ?? null, since: m.since ?? null };
      if (m.latched) raiseIncident(`interlock:${m.reason}:${m.run}`, 'interlock', `INTERLOCK latched: ${m.reason ?? '?'}${m.run ? ` (run #${m.run})` : ''} — Reset to start again`);
      onFrame('interlock', renderInterlock);
    }
  });
  on('estop:sent', (ok, err) => {
    if (ok) raiseIncident(`estop:local:${Date.now()}`, 'estop', 'E-STOP sent from this console: torque to zero at once, wheel drive disabled', 'red', 1);
    else raise(`estop:fail:${Date.now()}`, 'estop', `E-STOP could NOT be delivered: ${err} — use the hardware E-STOP`);
  });
  on('link', (s) => {
    if (s === 'lost') raise(`link:${Date.now()}`, 'link', 'Connection to the server lost: the rig state is unknown', 'yellow');
  });
  on('status', () => onFrame('interlock', renderInterlock));
  on('link', () => onFrame('interlock', renderInterlock));
}
