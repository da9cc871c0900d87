// Health page: the loop's health of the run in progress (or the last one), then the server's
// cumulative counters (since it started), kept off the header so that the header shows only
// what concerns the run in progress.
import { $, el, fmt, on, onFrame } from './util.js';
import { state } from './state.js';
import { live } from './live.js';
import { current } from './views.js';

// One run's loop health: missed periods, overruns, wake-up p99/max (GET /status run or loop).
export function runHealthRows(label, h) {
  const lat = h?.wake_latency_us ?? {};
  return [
    [`missed periods (${label})`, h?.missed_periods], [`overruns (${label})`, h?.overruns],
    [`wake-up p99 / max (${label})`, lat.count ? `${fmt(lat.p99, 3)} / ${fmt(lat.max, 3)} µs` : '–'],
    [`loop cycles (${label})`, h?.cycles],
  ];
}

function affinityText(rt) {
  const a = rt?.affinity;
  if (!a) return '–';
  if (a.cpu !== null && a.cpu !== undefined) return `cpu ${a.cpu} alone (${a.others_moved ?? 0} other threads moved off it)`;
  return `not pinned${a.note ? `: ${a.note}` : ''}`;
}

function render() {
  if (current !== 'health') return;
  const st = state.status;
  const q = st?.queues ?? {}, lv = st?.live ?? {}, loop = st?.loop ?? {}, tot = loop.totals ?? {};
  const run = st?.run;
  const perRun = run ? runHealthRows(`run #${run.id}, so far`, run)
    : loop.run ? runHealthRows(`last run #${loop.run}`, loop) : [['loop', 'no run yet']];
  const rows = st ? [
    ...perRun,
    ['server version', st.version], ['uptime', `${fmt(st.uptime_s, 4)} s`],
    ['runs finished', tot.runs], ['loop cycles (all runs)', tot.cycles],
    ['missed periods (all runs)', tot.missed_periods], ['overruns (all runs)', tot.overruns],
    ['recorder samples dropped (all runs)', q.recorder_dropped], ['live samples dropped by the loop queue', q.live_dropped],
    ['events lost', q.events_lost], ['live clients', lv.clients], ['WebSocket samples dropped (all clients)', lv.samples_dropped],
    ['slow clients disconnected', lv.disconnected_slow], ['messages sent', lv.messages_sent],
    ['live samples dropped for this client', live.dropped],
    ['live stream format', live.hello?.format ?? '–'],
    ['SCHED_FIFO', loop.realtime?.sched_fifo ? 'yes' : `no ${loop.realtime?.note ?? ''}`],
    ['memory locked', loop.realtime?.memory_locked ? 'yes' : 'no'],
    ['loop CPU', affinityText(loop.realtime)],
    ['early wake-up spin', loop.realtime?.spin_us !== undefined ? `${fmt(loop.realtime.spin_us, 3)} µs` : '–'],
  ] : [['server', 'unreachable']];
  $('#health-list').replaceChildren(...rows.flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: String(v ?? '–') })]));
}

export function startHealth() {
  on('status', () => onFrame('health', render));
  on('view', (v) => { if (v === 'health') render(); });
}
