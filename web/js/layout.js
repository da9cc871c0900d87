// Sizes a plot grid (3 columns × 2 rows) so that both rows fit under the header at the
// viewport height: at 1366×768 the four time panels and the run panel are visible together.
export function fitPlots(root, plots, scatter, onResized) {
  const resize = () => {
    const fig = root.querySelector('figure.plot');
    if (!fig) return;
    const w = Math.max(200, Math.floor(fig.clientWidth - 8));
    const top = Math.max(0, root.getBoundingClientRect().top + window.scrollY);
    const avail = window.innerHeight - Math.min(top, 160) - 16;
    const h = Math.round(Math.min(440, Math.max(130, avail / 2 - 30)));
    plots.resize(w, h);
    if (scatter) scatter.resize(w, h);
    onResized?.();
  };
  new ResizeObserver(() => requestAnimationFrame(resize)).observe(root);
  window.addEventListener('resize', () => requestAnimationFrame(resize));
  resize();
}
