// Paint scheduling for the live view's canvases (the four time panels and the μ–slip view).
// Each target is repainted on its own clock: only when it has something new (invalidate()),
// only while it is on screen (IntersectionObserver) and the view is enabled, at most hz() times
// a second, and its frames never take more than a fifth of the time (the whole frame's cost up to
// the next task: raster and commit included, so a loaded machine paints less). The targets due
// are painted together in one animation frame, and one due by the next frame joins them
// early: each frame that changes a canvas costs a commit of its own (measured with
// tests/bench/web/mainthread.mjs at 10 Hz: 30–33 % main-thread busy with two canvases per
// frame in turn, 23–24 % with all five in one frame). With nothing to paint the page requests
// no frames at all.
export class Painter {
  constructor({ enabled = () => true, prepare = () => {} } = {}) {
    this.enabled = enabled;
    this.prepare = prepare;   // called once per frame that paints, before its first target
    this.targets = [];
    this.raf = null; this.timer = null;
    this.frames = 0;          // frames that painted something
    this.seen = new IntersectionObserver((entries) => {
      for (const e of entries) {
        const t = this.targets.find((x) => x.el === e.target);
        if (t) t.visible = e.isIntersecting;
      }
      this.kick();
    });
  }

  // name: for the counters; paint(): draws it now; hz(): its repaint rate cap [1/s];
  // el: the element whose visibility decides whether painting it is worth anything.
  add({ name, paint, hz, el }) {
    const t = { name, paint, hz, el, dirty: true, visible: true, last: -Infinity, cost: 0, paints: 0 };
    this.targets.push(t);
    if (el) this.seen.observe(el);
    this.kick();
    return t;
  }

  // New data (or a new range, size, window): every target has something to paint.
  invalidate() {
    for (const t of this.targets) t.dirty = true;
    this.kick();
  }

  interval(t) { return Math.max(1000 / t.hz(), BUDGET * t.cost); }
  waiting(t) { return t.dirty && t.visible; }
  // When the target may paint next. `last` is its ideal paint time, advanced by one interval
  // per paint, so that frames landing a little early (up to half a frame) or a target joining
  // a frame early never raise its average rate above hz().
  next(t) { return t.last + this.interval(t); }

  // Arms one wake-up for the earliest due target: a timer until shortly before it is due,
  // then one animation frame.
  kick() {
    if (this.raf !== null || this.timer !== null || !this.enabled()) return;
    let next = Infinity;
    for (const t of this.targets) if (this.waiting(t)) next = Math.min(next, this.next(t));
    if (next === Infinity) return;
    const ask = () => { this.timer = null; this.raf = requestAnimationFrame(() => this.frame()); };
    const wait = next - performance.now() - FRAME_MS / 2;   // ask for the frame that starts around `next`
    if (wait > 0) this.timer = setTimeout(ask, wait); else ask();
  }

  frame() {
    this.raf = null;
    if (!this.enabled()) return;
    const now = performance.now();
    const waiting = this.targets.filter((t) => this.waiting(t));
    if (waiting.some((t) => now >= this.next(t) - FRAME_MS / 2)) {
      const due = waiting.filter((t) => now >= this.next(t) - 1.5 * FRAME_MS);
      this.prepare();
      this.frames++;
      for (const t of due) {
        // Due itself: keep its cadence (or start afresh when far behind); joined early: from now.
        const ideal = this.next(t);
        t.last = now < ideal - FRAME_MS / 2 || now - ideal >= this.interval(t) ? now : ideal;
        t.dirty = false; t.paints++;
        try { t.paint(); } catch (e) { console.error(e); }
      }
      // The cost up to the next task includes this frame's canvas raster and commit: a slow
      // (or busy) machine paints less often rather than starve the socket.
      setTimeout(() => {
        const cost = performance.now() - now;
        for (const t of due) t.cost = 0.7 * t.cost + 0.3 * cost;
      }, 0);
    }
    this.kick();
  }

  // For the tests and devtools: paints so far per target and their current rate caps.
  stats() {
    return {
      frames: this.frames,
      targets: Object.fromEntries(this.targets.map((t) => [t.name, { paints: t.paints, hz: t.hz(), visible: t.visible, cost_ms: t.cost }])),
    };
  }
}

const FRAME_MS = 1000 / 60;
// A target's repaints, with the frames they share, take at most 1/BUDGET of the main thread.
const BUDGET = 5;
