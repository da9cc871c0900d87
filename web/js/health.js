// Health page: the server's cumulative counters (since it started), kept off the header so that
// the header shows only what concerns the run in progress.
import { $, el, fmt, on, onFrame } from './util.js';
import { state } from './state.js';
import { live } from './live.js';
import { current } from './views.js';

function render() {
  if (current !== 'health') return;
  const st = state.status;
  const q = st?.queues ?? {}, lv = st?.live ?? {}, loop = st?.loop ?? {};
  const rows = st ? [
    ['server version', st.version], ['uptime', `${fmt(st.uptime_s, 4)} s`], ['loop cycles (all runs)', loop.cycles],
    ['recorder samples dropped (all runs)', q.recorder_dropped], ['live samples dropped by the loop queue', q.live_dropped],
    ['events lost', q.events_lost], ['live clients', lv.clients], ['WebSocket samples dropped (all clients)', lv.samples_dropped],
    ['slow clients disconnected', lv.disconnected_slow], ['messages sent', lv.messages_sent],
    ['live samples dropped for this client', live.dropped],
    ['SCHED_FIFO', loop.realtime?.sched_fifo ? 'yes' : `no ${loop.realtime?.note ?? ''}`],
    ['memory locked', loop.realtime?.memory_locked ? 'yes' : 'no'],
  ] : [['server', 'unreachable']];
  $('#health-list').replaceChildren(...rows.flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: String(v ?? '–') })]));
}

export function startHealth() {
  on('status', () => onFrame('health', render));
  on('view', (v) => { if (v === 'health') render(); });
}
