// Who is logged in and who holds command authority over the rig (`matbench serve --auth on`).
// With authentication off (the loopback default) the header shows nothing of it. A 401 from
// the API sends the page to the login form (js/util.js); E-STOP never waits for a login.
import { $, api, el, emit, on } from './util.js';

let me = null;
// GET /whoami as the page saw it ({auth, user, role}), null before or with authentication off.
export const whoami = () => me;

function render(control) {
  const box = $('#st-access');
  if (!box || !me?.auth) return;
  box.parentElement.hidden = false;
  const holder = control?.holder ?? null;
  const mine = holder === me.user;
  box.replaceChildren(
    el('span', { text: `${me.user} (${me.role})` }), ' · ',
    el('span', { id: 'st-control', 'data-mine': mine ? 'true' : 'false',
                 text: holder ? `control: ${holder}${mine ? ' (you)' : ''}` : 'control: free' }), ' ',
    me.role !== 'viewer' && !mine
      ? el('button', { type: 'button', id: 'take-control', onclick: take, text: 'Take control' }) : null,
    el('button', { type: 'button', id: 'logout', onclick: logout, text: 'Log out' }));
}

async function take() {
  const r = await api('POST', '/control', { action: 'take' });
  if (r.ok) render(r.body);
}

async function logout() {
  await api('POST', '/logout', {});
  location.href = '/login.html';
}

export async function startAccess() {
  const r = await api('GET', '/whoami');
  if (!r.ok || !r.body?.auth) return;
  me = r.body;
  emit('access', me);
  const c = await api('GET', '/control');
  render(c.ok ? c.body : null);
  on('live:event', (m) => { if (m.kind === 'control') render(m); });
}
