// Small helpers shared by every module: REST calls, DOM building, number formatting, and a
// per-animation-frame scheduler so that DOM writes are batched (one layout per frame at most).
export const API = '/api/v1';
export const $ = (sel, root = document) => root.querySelector(sel);
export const $$ = (sel, root = document) => [...root.querySelectorAll(sel)];

// Resolves to {status, ok, body}; never throws on HTTP errors. A network error (server down)
// comes back as status 0 with {error}.
export async function api(method, path, body, { timeoutMs = 0 } = {}) {
  const init = { method, headers: {} };
  if (body !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = typeof body === 'string' ? body : JSON.stringify(body);
  }
  let ctl = null, timer = null;
  if (timeoutMs > 0) { ctl = new AbortController(); init.signal = ctl.signal; timer = setTimeout(() => ctl.abort(), timeoutMs); }
  let res;
  try {
    res = await fetch(API + path, init);
  } catch (e) {
    clearTimeout(timer);
    return { status: 0, ok: false, body: { error: `server unreachable (${e.name === 'AbortError' ? 'timed out' : e.message})` } };
  }
  // Authentication on and no (or an expired) session: the login form, except for the E-STOP,
  // whose failure the page must report where it is.
  if (res.status === 401 && path !== '/estop' && path !== '/login' && path !== '/whoami' &&
      location.pathname !== '/login.html') {
    location.href = '/login.html';
  }
  const text = await res.text().catch(() => '');
  clearTimeout(timer);
  let parsed = null;
  try { parsed = text ? JSON.parse(text) : null; } catch { parsed = { error: text }; }
  return { status: res.status, ok: res.ok, body: parsed };
}

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children) if (c !== null && c !== undefined && c !== false) e.append(c);
  return e;
}

export const fmt = (v, digits = 3) =>
  v === null || v === undefined || (typeof v === 'number' && !Number.isFinite(v))
    ? '–' : typeof v === 'number' ? Number(v.toPrecision(digits)).toString() : String(v);

// A list that may come bare or wrapped ({strategies:[…]}, {items:[…]}, …).
export function listOf(body, ...keys) {
  if (Array.isArray(body)) return body;
  for (const k of [...keys, 'items', 'data']) if (body && Array.isArray(body[k])) return body[k];
  return [];
}

export function fmtDate(v) {
  if (v === undefined || v === null || v === '') return '–';
  const d = typeof v === 'number' ? new Date(v < 1e12 ? v * 1000 : v) : new Date(v);
  return Number.isNaN(d.getTime()) ? String(v) : d.toLocaleString();
}

// Units as the schema writes them (N*m, m/s, 1/s) in their printed form.
export const prettyUnit = (u) => (!u || u === '-' ? '' : String(u).replace(/\*/g, '·').replace(/\bohm\b/g, 'Ω'));

// DOM writes queued here run together in the next animation frame; a key replaces an earlier
// write of the same key (the sample counter is written once a frame, not once a message).
const pending = new Map();
let scheduled = false;
export function onFrame(key, fn) {
  pending.set(key, fn);
  if (scheduled) return;
  scheduled = true;
  requestAnimationFrame(() => {
    scheduled = false;
    const jobs = [...pending.values()];
    pending.clear();
    for (const j of jobs) {
      try { j(); } catch (e) { console.error(e); }
    }
  });
}

// Sets textContent only when it changes (no layout for an unchanged value).
export function setText(node, text) {
  if (node && node.textContent !== text) node.textContent = text;
}

// A tiny event bus between modules (status changes, run started, link up/down…).
const handlers = new Map();
export function on(name, fn) {
  if (!handlers.has(name)) handlers.set(name, []);
  handlers.get(name).push(fn);
}
export function emit(name, ...args) {
  for (const fn of handlers.get(name) ?? []) {
    try { fn(...args); } catch (e) { console.error(e); }
  }
}
