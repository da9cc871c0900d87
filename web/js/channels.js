// What the plots show: the paper's four time panels (its Figs. 9-13: torque, speeds, slip, μ)
// with human labels and units. Their limit lines come from the server's schema (limits.js).

export const PANELS = [
  {
    id: 'torque', title: 'Torque', unit: 'N·m', minSpan: 0.5,
    series: [
      { ch: 'torque_ref', label: 'reference T*', color: '#495057', dash: [6, 3] },
      { ch: 'torque_cmd', label: 'command T″', color: '#d9480f' },
      { ch: 'torque_est', label: 'drive estimate T̂', color: '#1c7ed6' },
    ],
  },
  {
    id: 'speed', title: 'Surface speeds', unit: 'm/s', minSpan: 0.05,
    series: [
      { ch: 'v_wheel', label: 'wheel v_W', color: '#d9480f' },
      { ch: 'v_roller', label: 'roller v_R', color: '#1c7ed6' },
    ],
  },
  {
    id: 'slip', title: 'Slip velocity', unit: 'm/s', minSpan: 0.05,
    series: [
      { ch: 'v_slip_ref', label: 'slip reference v*', color: '#495057', dash: [6, 3] },
      { ch: 'v_slip', label: 'slip v_slip', color: '#d9480f' },
    ],
  },
  {
    id: 'mu', title: 'Adhesion μ', unit: '–', minSpan: 0.05,
    series: [
      { ch: 'mu_hat', label: 'μ̂ estimate', color: '#d9480f' },
      { ch: 'mu_true', label: 'μ true (sim)', color: '#2b8a3e' },
      { ch: 'mu_peak', label: 'μ peak of curve (sim)', color: '#868e96', dash: [2, 3] },
    ],
  },
];

// Every channel a panel needs, t first: the column order the plot component works with.
export const PLOT_CHANNELS = ['t', ...new Set(PANELS.flatMap((p) => p.series.map((s) => s.ch))),
  'v_peak', 'wetness', 'phase'];

export const LIMIT_COLORS = { red: '#e03131', yellow: '#f08c00' };
