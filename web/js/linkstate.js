// The drive link in the header (issue 7): the CAN rig's state as GET /status gives it
// (rig.link) and as the live stream's `link` event brings it the moment a node's NMT or CiA 402
// state, a heartbeat, the bus state, the error counters, the send drops or the fault change.
// On the simulated rig there is no drive link: the field says "sim".
import { $, el, fmt, on, onFrame, setText } from './util.js';

const cur = { link: null };

const SHORT = { operational: 'op', 'pre-operational': 'pre-op', stopped: 'stopped', boot: 'boot', unknown: '?' };

// -> { state: 'sim' | 'ok' | 'warn' | 'fault' | 'down', text, title }
export function describeLink(link) {
  if (!link) return { state: 'unknown', text: '?', title: 'unknown: no answer from the server' };
  if (link.kind === 'sim' || link.state === 'sim') return { state: 'sim', text: 'sim', title: link.text ?? 'simulated rig: no drive link' };
  if (link.state === 'not connected') return { state: 'down', text: 'CAN not connected', title: `bus ${link.bus ?? ''}` };
  const nodes = Array.isArray(link.nodes) ? link.nodes : [];
  const parts = nodes.map((n) => `${(n.name ?? '?')[0].toUpperCase()} ${SHORT[n.nmt] ?? n.nmt ?? '?'}` +
    (n.cia402 ? `/${n.cia402}` : '') + (n.heartbeat_timed_out ? ' (no heartbeat)' : ''));
  const counters = link.error_counters ?? {};
  const lines = [
    `bus ${link.bus ?? ''} ${link.bitrate ? `${link.bitrate / 1000} kbit/s` : ''}: ${link.bus_state ?? '?'}, ${link.link_up === false ? 'link DOWN' : 'link up'}`,
    `master ${link.state ?? '?'}, ${fmt(link.frames_per_s, 4)} frames/s, dropped on send ${link.tx_dropped ?? 0}`,
    `error frames ${link.error_frames ?? 0}, error counters tx ${counters.tx ?? 0} / rx ${counters.rx ?? 0}`,
    ...nodes.map((n) => `${n.name} (node ${n.node}): NMT ${n.nmt ?? '?'}${n.cia402 ? `, CiA 402 ${n.cia402}` : ''}, ` +
      `heartbeat ${n.heartbeat_timed_out ? 'TIMED OUT' : `${fmt(n.heartbeat_age_ms, 3)} ms ago`}` +
      (n.tpdo_age_ms !== undefined ? `, TPDO ${fmt(n.tpdo_age_ms, 3)} ms ago` : '')),
    link.last_emcy ? `last EMCY: ${link.last_emcy}` : null,
    link.fault ? `FAULT: ${link.fault.text ?? link.fault.reason}` : null,
  ].filter(Boolean);
  let state = 'ok';
  if (link.fault || link.link_up === false || link.bus_state === 'bus-off' || link.state === 'failed') state = 'fault';
  else if ((link.bus_state && link.bus_state !== 'error-active') || nodes.some((n) => n.heartbeat_timed_out) || (link.tx_dropped ?? 0) > 0) state = 'warn';
  const text = link.fault ? `FAULT ${link.fault.reason ?? ''}` : link.link_up === false ? 'link down'
    : `${parts.join(' · ')} · bus ${link.bus_state ?? '?'}`;
  return { state, text, title: lines.join('\n') };
}

function ensureField() {
  let dd = $('#st-drive');
  if (dd) return dd;
  dd = el('dd', { id: 'st-drive', 'data-link-state': '' }, '–');
  const box = el('div', {}, el('dt', { title: 'The drive link: CAN nodes, heartbeats, bus state (sim: simulated rig)' }, 'Drive link'), dd);
  const wsLink = $('#st-link')?.parentElement;
  if (wsLink) wsLink.after(box); else $('#status')?.append(box);
  return dd;
}

function render() {
  const dd = ensureField();
  const d = describeLink(cur.link);
  setText(dd, d.text);
  dd.title = d.title;
  dd.dataset.linkState = d.state;
}

function update(link) {
  if (!link || typeof link !== 'object') return;
  cur.link = link;
  onFrame('drive-link', render);
}

export function linkState() { return cur.link; }

export function startLinkState() {
  ensureField();
  on('status', (st) => update(st?.rig?.link));
  on('live:event', (m) => { if (m.kind === 'link') update(m.link); });
  // The server gone: what the field showed is no longer known.
  on('link', (s) => { if (s !== 'up') { cur.link = null; onFrame('drive-link', render); } });
}
