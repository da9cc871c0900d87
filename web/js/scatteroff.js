// The live μ–slip view with MuSlipPlot's interface, drawn off the main thread (scatterworker.js)
// where the browser can transfer a canvas to a worker; MuSlipPlot on the page otherwise. Its
// paints cost the main thread only the copy of the columns (about 0.1 ms against 3–4 ms of
// path building and raster on the page at 1366×768).
import { MuSlipPlot } from './scatter.js';

export function liveMuSlipPlot(canvas) {
  if (!canvas.transferControlToOffscreen || typeof Worker === 'undefined') return new MuSlipPlot(canvas);
  let worker;
  try {
    worker = new Worker(new URL('./scatterworker.js', import.meta.url), { type: 'module' });
  } catch {
    return new MuSlipPlot(canvas);
  }
  const off = canvas.transferControlToOffscreen();
  worker.postMessage({ canvas: off }, [off]);
  const plot = {
    drawn: { curves: [], points: 0, peak: null },
    size: [canvas.width, canvas.height],
    setSequence(seq) { worker.postMessage({ sequence: seq ?? null }); },
    setIdentified() {},   // the live view has no identified curves
    resize(w, h) {
      if (this.size[0] === w && this.size[1] === h) return;
      this.size = [w, h];
      worker.postMessage({ size: [w, h] });
    },
    draw(cols) { worker.postMessage({ cols }); },
  };
  worker.onmessage = ({ data }) => {
    if (!data.drawn) return;
    plot.drawn = data.drawn;
    canvas.dataset.curves = String(data.drawn.curves.length);
  };
  worker.onerror = (e) => console.error('μ–slip worker:', e.message);
  return plot;
}
