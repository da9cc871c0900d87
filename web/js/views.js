// Which view fills the main area: live, stored run, compare, health or sweeps (one at a time; the run
// panel, history and alarms stay). The URL hash says it, so a view can be shared.
import { $, emit } from './util.js';

const VIEWS = ['live', 'stored', 'compare', 'health', 'sweeps'];
export let current = 'live';

export function showView(name, hash) {
  current = name;
  for (const v of VIEWS) $(`#view-${v}`).hidden = v !== name;
  document.body.dataset.view = name;
  if (hash !== undefined && location.hash !== hash) history.replaceState(null, '', hash || location.pathname);
  emit('view', name);
}
