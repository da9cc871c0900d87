// matbench operator console: plain ES modules, no build step (the server serves web/ as its
// root; uPlot comes from web/node_modules, pinned by package-lock.json). This file only wires
// the modules under js/ together:
//   live.js      live stream client (WebSocket /api/v1/live)   plot.js     plot component
//   livepanel.js live view                                        stored.js   stored-run view
//   runpanel.js  run panel (start form, parameter drawer)          history.js  history table
//   status.js    header (rig/run state, link)                      alarms.js   banners, interlock
//   compare.js   compare page        sequences.js custom sequences  health.js   health page
//   limits.js    limit lines from the server's schema (GET /schema)
import { $, api, emit, on } from './js/util.js';
import { state } from './js/state.js';
import { live } from './js/live.js';
import { startStatus, refreshStatus } from './js/status.js';
import { startAlarms } from './js/alarms.js';
import { startRunPanel, loadStrategies, loadSequences } from './js/runpanel.js';
import { startSequences } from './js/sequences.js';
import { startLivePanel } from './js/livepanel.js';
import { startHistory, loadHistory } from './js/history.js';
import { startStored, openRun, storedState } from './js/stored.js';
import { startCompare, fillCompareForm, openComparison, openRunComparison, cmp, tableCsv } from './js/compare.js';
import { startHealth } from './js/health.js';
import { showView } from './js/views.js';
import { startAccess } from './js/access.js';
// Issues 7, 11, 12 (run page: verdicts, test record, identification, report; drive link; sweeps).
import { startVerdicts } from './js/verdicts.js';
import { startRecord } from './js/record.js';
import { startIdentify, identificationsOf } from './js/identify.js';
import { startRunLinks } from './js/runlinks.js';
import { startLinkState } from './js/linkstate.js';
import { startSweeps, openSweep, sweepsState } from './js/sweeps.js';
import { startHistoryVerdicts } from './js/histverdict.js';
import { loadSchema } from './js/limits.js';

// Replies to the operator's commands (not alarms: those stay in js/alarms.js until
// acknowledged). A confirmation fades after 15 s; an error stays until the next message.
let messageTimer = null;
function message(text, kind = 'error') {
  const b = $('#banner');
  clearTimeout(messageTimer);
  if (!text) { b.hidden = true; return; }
  b.textContent = text;
  b.dataset.kind = kind;
  b.hidden = false;
  if (kind !== 'error') messageTimer = setTimeout(() => { b.hidden = true; }, 15000);
}
on('message', message);
// "Abort requested for run #N." is over once run N ended (its end is in the events and history).
on('live:event', (m) => {
  const b = $('#banner');
  if (m.kind === 'run_end' && !b.hidden && b.textContent === `Abort requested for run #${m.run}.`) message('');
});

// E-STOP: always sent, whatever the page believes (link lost included); says if it failed.
async function estop() {
  const r = await api('POST', '/estop', {}, { timeoutMs: 2000 });
  // Sent: the alarm banner says so (one incident, one entry); not sent: said here as well.
  if (!r.ok) message(`E-STOP failed: ${r.body?.error ?? r.status} — use the hardware E-STOP`, 'error');
  emit('estop:sent', r.ok, r.body?.error ?? r.status);
  refreshStatus();
}
$('#estop').addEventListener('click', estop);
document.addEventListener('keydown', (e) => {
  if (e.key === 'Escape' && !e.repeat) { e.preventDefault(); estop(); }
});
$('#abort').addEventListener('click', async () => {
  const run = state.activeRun;
  if (!run) return;
  const r = await api('POST', `/runs/${encodeURIComponent(run.id)}/abort`, {});
  message(r.ok ? `Abort requested for run #${run.id}.` : `Abort failed: ${r.body?.error ?? r.status}`, r.ok ? 'warn' : 'error');
});

function route() {
  const h = location.hash;
  let m;
  if ((m = /^#run\/(\d+)/.exec(h))) openRun(Number(m[1]));
  else if ((m = /^#compare\?c=(\d+)/.exec(h))) openComparison(Number(m[1]));
  else if ((m = /^#compare\?runs=([\d,]+)/.exec(h))) openRunComparison(m[1].split(',').filter(Boolean).map(Number));
  else if (h === '#compare') showView('compare');
  else if (h === '#health') showView('health');
  else if ((m = /^#sweep\/(\d+)/.exec(h))) { showView('sweeps'); openSweep(Number(m[1])); }
  else if (h === '#sweeps') showView('sweeps');
  else showView('live');
}

async function main() {
  startLivePanel();
  startStatus();
  startAlarms();
  startRunPanel();
  startHistory();
  startStored();
  startCompare();
  startHealth();
  startVerdicts(); startRecord(); startIdentify(); startRunLinks(); startLinkState(); startSweeps(); startHistoryVerdicts();
  live.connect();
  startAccess();
  await Promise.all([loadStrategies(), loadSequences()]);
  await loadSchema();   // after the slip block's schema: the limits need both
  startSequences();
  fillCompareForm();
  on('open-run', (id) => { history.replaceState(null, '', `#run/${id}`); openRun(id); });
  on('compare-runs', (ids) => openRunComparison(ids));
  on('run:started', () => showView('live', ''));
  for (const [btn, view] of [['#stored-back', 'live'], ['#cmp-back', 'live'], ['#health-back', 'live'], ['#nav-compare', 'compare'], ['#nav-health', 'health'], ['#sweeps-back', 'live'], ['#nav-sweeps', 'sweeps']])
    $(btn).addEventListener('click', () => showView(view, view === 'live' ? '' : `#${view}`));
  window.addEventListener('hashchange', route);
  route();
  await loadHistory();
  document.body.dataset.ready = 'true';
}
main();

// For the browser test and for poking at it from the devtools console.
window.matbench = { live, state, api, stored: storedState, cmp, cmpCsv: tableCsv, identified: identificationsOf, sweeps: sweepsState };
