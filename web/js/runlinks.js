// Links of a stored run's page beside the sample exports: its HTML test report
// (GET /runs/{id}/report, issue 12) and, for a run on the CAN rig, its traffic log in
// candump -L format (GET /runs/{id}/can.log, issue 7).
import { $, API, el, on } from './util.js';

export function renderRunLinks(id, run) {
  const box = $('#exports');
  if (!box || !run) return;
  for (const a of box.querySelectorAll('.run-link')) a.remove();
  const base = `${API}/runs/${encodeURIComponent(id)}`;
  const ended = run.status !== 'queued' && run.status !== 'running';
  box.append(' · ', el('a', {
    href: `${base}/report`, target: '_blank', rel: 'noopener', id: 'report-link', class: 'run-link',
    title: ended ? 'The test report: one self-contained HTML file to file or mail' : 'The report exists when the run has ended',
    'aria-disabled': ended ? undefined : 'true',
  }, 'Report (HTML)'));
  if (run.rig?.kind === 'can') {
    box.append(' · ', el('a', {
      href: `${base}/can.log`, download: `run-${id}.can.log`, id: 'canlog-link', class: 'run-link',
      title: 'CAN traffic of the run (candump -L; canplayer, log2asc)',
    }, 'CAN log'));
  }
}

export function startRunLinks() {
  on('stored:run', renderRunLinks);
}
