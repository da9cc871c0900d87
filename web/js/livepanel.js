// The live view: the plot component fed from the live ring (window of the last N s, min/max
// decimated to the pixel width), the μ–slip view, the stream meta line and the events list.
import { $, el, emit, on, onFrame, setText } from './util.js';
import { live } from './live.js';
import { state } from './state.js';
import { Painter } from './painter.js';
import { TimePlots, phasesOf } from './plot.js';
import { liveMuSlipPlot } from './scatteroff.js';
import { PLOT_CHANNELS } from './channels.js';
import { fitPlots } from './layout.js';
import { selectedSequence } from './sequences.js';
import { limitsFor } from './limits.js';

let plots, scatter, viewLive;
let dropRunBase = 0;
const markers = [];

export function logEvent({ kind, text, t, status }) {
  const list = $('#events');
  const li = el('li', { class: `ev ev-${kind}`, 'data-kind': kind, 'data-status': status ?? '' },
    el('time', { text: new Date().toLocaleTimeString() }), ' ',
    typeof t === 'number' ? el('span', { class: 'ev-t', text: `t=${t.toFixed(2)} s ` }) : null, text);
  list.prepend(li);
  while (list.children.length > 200) list.lastChild.remove();
}

function runSequence() {
  const info = live.runId ? state.runInfo.get(live.runId) : null;
  return info?.sequence ?? selectedSequence();
}

// Repaints are scheduled, not polled (painter.js): new data, a zoom, a resize or the window
// selector mark the canvases dirty; each time panel is repainted about as often as its trace
// moves by a pixel (plot width / window span, 8–15 Hz: at 20 s on a 348 px panel, 15 Hz), the
// μ–slip view at about 10 Hz (a whole fraction of theirs; drawn in a worker, scatteroff.js),
// those due in one animation frame.
// The decimated columns (a min/max pair per 2 px) are computed once per frame that paints, from
// the ring's typed columns.
// 15 Hz at most: at 1920×1080 the pixel rule asks for 20 Hz, measured at 34.5 % main-thread
// busy; 15 Hz still scrolls in steps under 2 px there.
const TIME_HZ = [8, 15], SCATTER_HZ = 10;
const SCATTER_CHANNELS = ['t', 'v_slip', 'mu_hat', 'mu_true', 'wetness', 'mu_peak', 'v_peak'];   // what it draws
let painter, cols = null, colsKey = '';
let dataVersion = 0;

function schedule() { dataVersion++; painter?.invalidate(); }

function liveView() {
  const win = Number($('#window').value);
  const tEnd = live.ring?.len ? live.lastT : win;
  return [Math.max(0, tEnd - win), Math.max(win, tEnd)];
}

function prepare() {
  const view = liveView();
  const [a, b] = plots.zoom ?? view;
  // One min/max pair per two pixel columns: the envelope keeps every peak at 2 px resolution and
  // the four panels paint in 2.6 ms instead of 3.8 (in-page, with raster).
  const groups = Math.max(50, Math.round(plots.panels[0].u.width / 2));
  const key = `${dataVersion}|${a}|${b}|${groups}`;
  if (key === colsKey && cols) return;
  colsKey = key;
  cols = live.ring.decimated(PLOT_CHANNELS, a, b, groups);
  cols.view = view;
}

function timeHz(k) {
  const [a, b] = plots.xRange();
  const px = plots.panels[k].u.width / Math.max(1e-3, b - a);
  return Math.min(TIME_HZ[1], Math.max(TIME_HZ[0], px));
}

function startPainter() {
  const freeze = $('#freeze');
  painter = new Painter({
    enabled: () => !!live.ring && !freeze.checked && !viewLive.hidden,
    prepare,
  });
  plots.panels.forEach((p, k) => painter.add({
    name: p.def.id, el: p.fig, hz: () => timeHz(k), paint: () => plots.setData(cols, cols.view, [k]),
  }));
  painter.add({
    // A whole fraction of the time panels' rate, so that it is painted in their frames.
    name: 'scatter', el: $('#plot-scatter'), hz: () => timeHz(0) / Math.max(1, Math.round(timeHz(0) / SCATTER_HZ)),
    paint: () => scatter.draw(Object.fromEntries(SCATTER_CHANNELS.map((n) => [n, cols[PLOT_CHANNELS.indexOf(n)]]))),
  });
  live.painter = painter;
}

function meta() {
  const rw = live.rateWin.filter(([w]) => performance.now() - w < 2000);
  setText($('#sample-count'), String(live.samples));
  if (rw.length > 1) {
    const dt = (rw[rw.length - 1][0] - rw[0][0]) / 1000, ds = rw[rw.length - 1][1] - rw[0][1];
    setText($('#live-rate'), dt > 0 ? `×${(ds / dt).toFixed(1)} real time · t=${live.lastT.toFixed(1)} s` : '–');
  }
}

function setBands() {
  plots.setLimits(limitsFor(live.runId ? state.runInfo.get(live.runId) : null));
  const seq = runSequence();
  scatter.setSequence(seq);
  plots.setPhases(phasesOf(seq));
  schedule();
}

export function startLivePanel() {
  const root = $('#live-plots');
  viewLive = $('#view-live');
  on('view', (v) => { if (v === 'live') schedule(); });
  const scat = $('#plot-scatter');
  plots = new TimePlots(root, { syncKey: 'live', readoutHz: 2, onRange: (r) => { $('#live-unzoom').hidden = !r; schedule(); } });
  root.insertBefore(scat, $('#plot-readout', root));
  scatter = liveMuSlipPlot($('#scatter'));
  live.plots = plots.panels;
  live.view = plots;
  live.scatter = scatter;
  startPainter();
  fitPlots(root, plots, scatter, schedule);
  schedule();
  $('#live-unzoom').addEventListener('click', () => plots.resetZoom());
  $('#window').addEventListener('change', schedule);
  $('#freeze').addEventListener('change', schedule);

  // The counter and rate line change at most twice a second: text written on every message
  // cost one page layout per message (issue 10: 999 layouts in 20 s).
  let metaAt = 0;
  on('live:samples', () => {
    schedule();
    const now = performance.now();
    if (now - metaAt >= 500) { metaAt = now; onFrame('live-meta', meta); }
  });
  // Samples this client lost in this run (the server's count is per connection and
  // cumulative). A fast run is streamed decimated by design: said so, not flagged as a loss.
  on('live:dropped', () => onFrame('live-dropped', () => {
    const n = Math.max(0, live.dropped - dropRunBase);
    const pace = state.runInfo.get(live.runId)?.pace ?? state.activeRun?.pace;
    const d = $('#live-dropped');
    d.hidden = !(n > 0);
    d.classList.toggle('warn', pace !== 'fast');
    setText(d, pace === 'fast' ? `fast pace: ${n} samples not streamed (all recorded)` : `dropped ${n} samples`);
  }));
  on('live:run', (id) => {
    dropRunBase = live.dropped;
    onFrame('live-dropped', () => { $('#live-dropped').hidden = true; });
    markers.length = 0;
    plots.setMarkers(markers);
    plots.resetZoom();
    setBands();
    onFrame('live-meta', () => {
      setText($('#live-run'), id ? `run #${id}` : 'no run');
      $('#live-run').dataset.status = '';
      meta();
    });
  });
  on('runinfo', (id) => { if (id === live.runId) setBands(); });
  on('schema', setBands);
  on('sequence:selected', () => { if (!live.runId || !state.runInfo.get(live.runId)) setBands(); });
  on('live:hello', (msg) => logEvent({ kind: 'link', text: `connected to server ${msg.version ?? ''} (session ${msg.session ?? '?'})` }));
  on('link', (s) => { if (s === 'lost') logEvent({ kind: 'link', text: 'connection lost, reconnecting…' }); });
  // Which run the stream carries: samples messages do not say, so the run's own events and
  // the status do. Samples since the hello belong to the first run seen; a later one starts afresh.
  const adopt = (id) => {
    if (!id || id === live.runId) return;
    if (live.runId === null) { live.runId = id; emit('live:run', id); } else live.resetRun(id);
  };
  on('status', () => { if (state.activeRun) adopt(state.activeRun.id); });
  on('run:started', (id) => adopt(id));
  on('live:event', (m) => {
    if (m.kind === 'state' && m.state === 'arming') adopt(m.run);
    else if (live.runId === null && m.run) adopt(m.run);
    let text;
    switch (m.kind) {
      case 'state': text = `state ${m.state ?? ''}`; break;
      case 'phase': text = `phase ${m.phase ?? ''}`; break;
      case 'alarm': text = `ALARM ${m.alarm ?? ''} ${m.message ?? ''}`; break;
      case 'run_end':
        text = `run #${m.run ?? '?'} ended: ${m.status ?? '?'}${m.reason ? ` (${m.reason})` : ''}`;
        onFrame('live-run-end', () => {
          setText($('#live-run'), `run #${m.run ?? live.runId} ${m.status ?? 'ended'}`);
          $('#live-run').dataset.status = m.status ?? '';
        });
        break;
      case 'interlock': text = `interlock ${m.latched ? 'latched' : 'released'}${m.reason ? ` (${m.reason})` : ''}`; break;
      default: text = `${m.kind} ${JSON.stringify(m)}`;
    }
    if (typeof m.t === 'number' && ['phase', 'alarm', 'run_end'].includes(m.kind) && m.run === live.runId) {
      markers.push({ t: m.t, kind: m.kind, label: m.phase ?? m.alarm ?? m.status });
      plots.setMarkers(markers);
    }
    logEvent({ kind: m.kind, text, t: m.t, status: m.status });
  });
}
