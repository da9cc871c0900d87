// What the plots show: the paper's four time panels (its Figs. 9-13: torque, speeds, slip, μ)
// with human labels, units and the safety supervisor's trips as red limits (README, "Safety
// supervisor"; server/core/safety) and the slip detection threshold as a yellow one.

// Wheel motor overspeed trip 130 rad/s at the wheel surface: 130 · r_W / R_gW = 130 · 0.125 / 3.75.
const OVERSPEED_MS = (130 * 0.125) / 3.75;

export const PANELS = [
  {
    id: 'torque', title: 'Torque', unit: 'N·m',
    series: [
      { ch: 'torque_ref', label: 'reference T*', color: '#495057', dash: [6, 3] },
      { ch: 'torque_cmd', label: 'command T″', color: '#d9480f' },
      { ch: 'torque_est', label: 'drive estimate T̂', color: '#1c7ed6' },
    ],
    limits: [{ v: 28.1, level: 'red', label: 'torque limit 28.1 N·m' }, { v: -28.1, level: 'red', label: '' }],
  },
  {
    id: 'speed', title: 'Surface speeds', unit: 'm/s',
    series: [
      { ch: 'v_wheel', label: 'wheel v_W', color: '#d9480f' },
      { ch: 'v_roller', label: 'roller v_R', color: '#1c7ed6' },
    ],
    limits: [{ v: OVERSPEED_MS, level: 'red', label: `overspeed ${OVERSPEED_MS.toFixed(2)} m/s` }],
  },
  {
    id: 'slip', title: 'Slip velocity', unit: 'm/s',
    series: [
      { ch: 'v_slip_ref', label: 'slip reference v*', color: '#495057', dash: [6, 3] },
      { ch: 'v_slip', label: 'slip v_slip', color: '#d9480f' },
    ],
    limits: [{ v: 3, level: 'red', label: 'slip trip 3 m/s' }, { v: -3, level: 'red', label: '' },
      { v: 0.10, level: 'yellow', label: 'slip detection 0.10 m/s' }],
  },
  {
    id: 'mu', title: 'Adhesion μ', unit: '–',
    series: [
      { ch: 'mu_hat', label: 'μ̂ estimate', color: '#d9480f' },
      { ch: 'mu_true', label: 'μ true (sim)', color: '#2b8a3e' },
      { ch: 'mu_peak', label: 'μ peak of curve (sim)', color: '#868e96', dash: [2, 3] },
    ],
    limits: [],
  },
];

// Every channel a panel needs, t first: the column order the plot component works with.
export const PLOT_CHANNELS = ['t', ...new Set(PANELS.flatMap((p) => p.series.map((s) => s.ch))),
  'v_peak', 'wetness', 'phase'];

export const LIMIT_COLORS = { red: '#e03131', yellow: '#f08c00' };
