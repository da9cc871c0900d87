// Header: rig state, run state, run, strategy, sequence, phase, t, loop health and link, each
// in its own field. Polls GET /status every second and at once after every live event; on
// link loss every field that depends on the server turns grey "unknown — connection lost".
import { $, api, emit, fmt, on, onFrame, setText } from './util.js';
import { state } from './state.js';
import { live } from './live.js';

let ticket = 0;
let restUp = true;
let restFailures = 0;

export async function refreshStatus() {
  const t = ++ticket;
  const r = await api('GET', '/status', undefined, { timeoutMs: 2500 });
  if (t !== ticket) return;   // a newer answer is on its way
  if (r.ok && r.body) {
    restUp = true;
    restFailures = 0;
    state.status = r.body;
    const prev = state.activeRun;
    state.activeRun = r.body.run ?? null;
    if (r.body.interlock !== undefined) state.interlock = r.body.interlock;
    if (state.activeRun && !state.runInfo.has(state.activeRun.id)) loadRunInfo(state.activeRun.id);
    emit('status', state.status, prev);
  } else if (r.status === 0 && ++restFailures >= 2) {
    // Two unanswered polls in a row: the server is gone even if the socket has not noticed.
    // (The WebSocket's close is what normally reports a lost server, within milliseconds.)
    restUp = false;
  }
  updateLink();
  onFrame('header', render);
}

async function loadRunInfo(id) {
  state.runInfo.set(id, null);
  const r = await api('GET', `/runs/${encodeURIComponent(id)}`);
  if (r.ok) { state.runInfo.set(id, r.body); emit('runinfo', id, r.body); onFrame('header', render); }
  else state.runInfo.delete(id);
}

function updateLink() {
  // The live stream is the first to know: its close event fires as the server goes away.
  const s = live.link === 'up' && restUp ? 'up' : live.link === 'down' || !restUp ? 'lost' : 'connecting';
  if (s !== state.link) {
    state.link = s;
    emit('link', s);
    onFrame('header', render);
  }
}

function render() {
  const st = state.status;
  const lost = state.link !== 'up';
  const link = $('#st-link');
  link.dataset.link = state.link === 'up' ? 'up' : state.link === 'lost' ? 'lost' : 'down';
  setText(link, state.link === 'up' ? 'live' : state.link === 'lost' ? 'connection lost — retrying' : 'connecting…');
  const fields = ['#st-rig', '#st-state', '#st-run', '#st-strategy', '#st-sequence', '#st-phase', '#st-t', '#st-p99', '#st-drops'];
  if (lost || !st) {
    for (const f of fields) setText($(f), '?');
    setText($('#st-state'), 'unknown — connection lost');
    $('#st-state').dataset.state = 'unknown';
    $('#st-rig').dataset.state = 'unknown';
    $('#abort').disabled = true;
    return;
  }
  const rig = st.rig ?? {};
  setText($('#st-rig'), `${rig.kind ?? '–'} · ${rig.state ?? '–'}`);
  $('#st-rig').dataset.state = rig.state ?? '';
  const run = state.activeRun;
  const rstate = run?.state ?? 'no run';
  setText($('#st-state'), rstate);
  $('#st-state').dataset.state = run ? run.state : 'idle';
  setText($('#st-run'), run ? `#${run.id}` : 'none');
  const info = run ? state.runInfo.get(run.id) : null;
  setText($('#st-strategy'), run ? (run.strategy ?? info?.strategy ?? '–') : '–');
  const seq = info?.sequence_name || info?.sequence?.name;
  setText($('#st-sequence'), run ? (seq ?? '…') : '–');
  setText($('#st-phase'), run?.phase ?? '–');
  setText($('#st-t'), run && typeof run.t === 'number' ? `${run.t.toFixed(1)} s` : '–');
  $('#abort').disabled = !run;
  const loop = st.loop ?? {};
  const lat = loop.wake_latency_us ?? {};
  setText($('#st-p99'), loop.pace === 'realtime' && lat.count ? `${fmt(lat.p99, 3)} / ${fmt(lat.max, 3)} µs` : '–');
  const missed = loop.missed_periods ?? 0, over = loop.overruns ?? 0;
  setText($('#st-drops'), `${missed} · ${over}`);
  $('#st-drops').classList.toggle('warn', missed > 0 || over > 0);
}

export function startStatus() {
  const poll = async () => { await refreshStatus(); setTimeout(poll, 1000); };
  poll();
  on('live:link', () => { updateLink(); onFrame('header', render); if (live.link === 'up') refreshStatus(); });
  on('live:event', () => refreshStatus());   // the header follows state changes at once
}
