// The live μ–slip view drawn in a worker (scatteroff.js): the same MuSlipPlot on the page's
// canvas transferred as an OffscreenCanvas, so that its path building and raster leave the main
// thread. Messages: {canvas} once, then {size: [w, h]}, {sequence}, {cols}; it answers each
// draw with what it drew ({drawn}).
import { MuSlipPlot } from './scatter.js';

let plot = null;
onmessage = ({ data }) => {
  if (data.canvas) plot = new MuSlipPlot(data.canvas);
  if (!plot) return;
  if (data.sequence !== undefined) plot.setSequence(data.sequence);
  if (data.size) plot.resize(data.size[0], data.size[1]);
  if (data.cols) {
    plot.draw(data.cols);
    postMessage({ drawn: plot.drawn });
  }
};
