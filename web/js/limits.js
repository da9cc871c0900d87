// The limits drawn on the plots, from the server's schemas (GET /schema: the safety
// supervisor's trips, server/core/run.h SafetyConfig; the rig's parameters, plant/rig.h) and,
// for a run, its own effective rig and slip-block parameters (GET /runs/{id} "rig", "params").
// Red: a trip (the supervisor faults the run); yellow: a threshold that changes behaviour.
import { api, emit, fmt } from './util.js';
import { state } from './state.js';

export async function loadSchema() {
  const r = await api('GET', '/schema');
  state.schema = r.ok ? r.body : null;
  emit('schema', state.schema);
}

const defaults = (specs) => Object.fromEntries((specs ?? []).map((p) => [p.name, p.value ?? p.default]));

// {panel id: [{v, level, label}]} for `run` (a GET /runs/{id} body, or null: the defaults).
// Without the schema (an older server) nothing is drawn rather than numbers made up here.
export function limitsFor(run) {
  const sc = state.schema;
  if (!sc) return {};
  const safety = defaults(sc.safety);
  // A stored run's rig is {kind, overrides: {name: value}} (older records: the values bare).
  const rig = { ...defaults(sc.rig), ...(run?.rig?.overrides ?? run?.rig ?? {}) };
  const slip = { ...defaults(state.slipParams), ...(run?.params ?? {}) };
  const out = { torque: [], speed: [], slip: [], mu: [] };
  const num = (x) => typeof x === 'number' && Number.isFinite(x);
  // The slip block saturates at the smaller of the drive's rating and the supervisor's trip.
  const tmax = [rig.T_rated_W, safety.max_torque_Nm].filter(num);
  if (tmax.length) {
    const t = Math.min(...tmax);
    out.torque.push({ v: t, level: 'red', label: `torque limit ${fmt(t)} N·m` }, { v: -t, level: 'red', label: '' });
  }
  // Overspeed is a wheel-motor speed [rad/s]; the panel shows surface speed: ω · r_W / Rg_W.
  if ([safety.max_wheel_speed_rad_s, rig.r_W, rig.Rg_W].every(num)) {
    const v = (safety.max_wheel_speed_rad_s * rig.r_W) / rig.Rg_W;
    out.speed.push({ v, level: 'red', label: `overspeed ${v.toFixed(2)} m/s` });
  }
  if (num(safety.max_slip_mps)) {
    out.slip.push({ v: safety.max_slip_mps, level: 'red', label: `slip trip ${fmt(safety.max_slip_mps)} m/s` },
      { v: -safety.max_slip_mps, level: 'red', label: '' });
  }
  if (num(safety.slip_watchdog_mps)) {
    out.slip.push({ v: safety.slip_watchdog_mps, level: 'yellow',
      label: `slip watchdog ${fmt(safety.slip_watchdog_mps)} m/s for ${fmt(safety.slip_watchdog_s)} s` });
  }
  if (num(slip.detect_mps)) out.slip.push({ v: slip.detect_mps, level: 'yellow', label: `slip detection ${fmt(slip.detect_mps)} m/s` });
  return out;
}
