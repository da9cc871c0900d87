#include "control/strategies/pso.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "control/strategies/memory_params.h"

namespace matbench::control {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}

const ParamTable<ParticleSwarm::Config>& ParticleSwarm::Config::table() {
  using C = Config;
  static const ParamTable<C> t(join_rows<C>({
      ParamRows<C>{
        {{"v_min", "m/s", 0.03, 0.001, 3.0,
          "search range low end: below the lowest peak slip the rig shows (0.05 m/s), above zero so "
          "the slip loop stays engaged and ln v exists"},
         &C::v_min},
        {{"v_max", "m/s", 0.8, 0.001, 3.0,
          "search range high end: the highest peak slip the rig shows (0.8 m/s; 2x the built-in "
          "sequences' 0.45) and below the 1.0 m/s constant-slip set point"},
         &C::v_max},
        {{"log_space", "-", 1, 0, 1,
          "1: eqs. 15-16 move ln v_slip, so every step is a share of the slip and one swarm serves "
          "peaks from 0.05 to 0.8 m/s; 0: they move v_slip itself, as the paper writes them"},
         &C::log_space},
        {{"delta_mps", "m/s", 0.04, 0.001, 0.5,
          "slip perturbation per window (the upper bound when delta_rel > 0): 0.04 m/s moves mu by "
          "~0.01 on the flat side (0.1 N*m at 450 N), 30x the torque noise of a window mean (sweep)"},
         &C::delta_mps},
        {{"delta_rel", "-", 0.2, 0.0, 1.0,
          "perturbation as a share of the particle's slip (0: the fixed delta_mps): the same share "
          "of the curve at any peak slip; 0.2 of 0.2 m/s is the 0.04 chosen on the paper's curve"},
         &C::delta_rel},
        {{"delta_min_mps", "m/s", 0.012, 0.0, 0.5,
          "smallest relative perturbation: just above the 0.0105 m/s encoder resolution"},
         &C::delta_min_mps},
        {{"settle_s", "s", 0.03, 0.0, 2.0,
          "unmeasured start of a sub-window after the command has arrived: 2 slip-loop time "
          "constants (~15 ms); the slew already lets the loop follow (battery sweep)"},
         &C::settle_s},
        {{"measure_s", "s", 0.045, 0.001, 2.0,
          "averaged end of a sub-window: 4-5 encoder windows, torque noise / 7 (battery sweep)"},
         &C::measure_s},
        {{"rate_max", "m/s^2", 4.0, 0.0, 1000.0,
          "slew of the slip command between sub-windows (0: a step, as before): a 0.5 m/s jump "
          "takes 0.125 s, so the slip PI follows instead of overshooting into the unstable side"},
         &C::rate_max},
        {{"w", "-", 0.5, 0.0, 1.0, "inertia weight; <= 1 for safety (paper), 0.5 damps the swarm in ~4 sweeps"},
         &C::w},
        {{"c1", "-", 0.8, 0.0, 1.0, "cognitive coefficient; <= 1 for safety (paper) (sweep)"}, &C::c1},
        {{"c2", "-", 1.0, 0.0, 1.0,
          "social coefficient; <= 1 for safety (paper), at the limit for fast convergence to g_best (sweep)"},
         &C::c2},
        {{"u_max", "m/s", 0.3, 0.001, 3.0,
          "velocity clamp in linear space (log_space = 0): a third of the search range per sweep"},
         &C::u_max},
        {{"u_max_rel", "-", 0.7, 0.001, 5.0,
          "velocity clamp in log space: ln 2, at most a doubling or halving of the slip per sweep"},
         &C::u_max_rel},
        {{"eps_spread", "m/s", 0.03, 0.0, 1.0,
          "convergence in linear space: the swarm narrower than this (below the ~0.1 m/s width of "
          "the 1 % band around the dry peak)"},
         &C::eps_spread},
        {{"eps_rel", "-", 0.15, 0.0, 5.0,
          "convergence in log space: ln(max/min) below this, i.e. every particle within ~15 % of "
          "the others (a parabola-like peak loses < 1 % of mu 7 % off its slip) (sweep)"},
         &C::eps_rel},
        {{"max_iter", "-", 3, 1, 100,
          "converged after this many sweeps (~0.3 s per particle, ~1.1 s per sweep): 6 left the "
          "search running through half the battery's 7.5 s phases (battery sweep)"},
         &C::max_iter},
        {{"max_iter_change", "-", 1, 1, 100,
          "change detection: at most this many sweeps in a search after a change; one, since the "
          "probe already put the swarm on the new peak's side (recovery median 3 -> 1.6 s on the "
          "battery at the same utilisation; battery sweep)"},
         &C::max_iter_change},
        {{"objective", "-", 1, 0, 1,
          "fitness: 0 = |dT/dv| alone (the paper's plain objective); 1 = w_slope |dT/dv| x - T, "
          "the window's torque ranked first, so a flat unstable region cannot win"},
         &C::objective},
        {{"w_slope", "-", 0.2, 0.0, 100.0,
          "objective 1: weight of |dT/d ln v| against the window's torque (both N*m); small, the "
          "torque does the ranking and the slope only breaks near-ties on a flat top (battery sweep)"},
         &C::w_slope},
        {{"k_unstable", "-", 1.0, 0.0, 100.0,
          "objective 1: extra cost of a negative slope, biasing ties towards the stable side"},
         &C::k_unstable},
        {{"unimodal", "-", 1, 0, 1,
          "1: a sweep ends at a particle worse than the best whose slope points back, since on one "
          "peak everything beyond is worse (and deeper in the unstable side); 0: every particle"},
         &C::unimodal},
        {{"edge_slope", "-", 0.05, 0.0, 10.0,
          "unimodal: a best at the swarm's edge whose relative slope d ln T / d ln v points out "
          "by more than this moves the swarm beyond it by reseed_span (the peak lies outside; "
          "0.05 is a 0.5 % torque rise over a 10 % slip step, 5x a window's noise) (battery sweep)"},
         &C::edge_slope},
        {{"search_check", "-", 1, 0, 1,
          "change detection during the search: 1 = a particle's two x - delta/2 torques must agree, "
          "and the held torque the one measured at g_best, else the swarm searches again; 0: only "
          "while holding (the paper)"},
         &C::search_check},
        {{"search_check_rel", "-", 0.15, 0.0, 1.0,
          "change detection during the search: the share of the window's torque by which its two "
          "x - delta/2 sub-windows must disagree (beyond what the slope explains); an instant "
          "change moves it by 30 % or more, noise at a few encoder counts of slip by up to 10 %"},
         &C::search_check_rel},
        {{"reseed_span", "-", 3.0, 0.0, 100.0,
          "change detection: a new search after a change seeds the swarm over [x/span, x span] "
          "around the current slip x, forgetting every best (0: the whole range, as the paper) (sweep)"},
         &C::reseed_span},
        {{"tau_monitor_s", "s", 0.1, 0.0, 5.0,
          "low-pass of torque and slip while holding: ignores noise, passes a wetting in ~0.3 s"},
         &C::tau_monitor_s},
        {{"reset_torque_Nm", "N*m", 0.5, 0.0, 30.0,
          "change detection: upper bound of the torque change that starts a new search (mu 0.033 "
          "at 450 N, 10x the held torque's noise)"},
         &C::reset_torque_Nm},
        {{"reset_torque_rel", "-", 0.05, 0.0, 1.0,
          "change detection: a held torque that moves by this share starts a new search (if below "
          "reset_torque_Nm); 5 % is the 0.5 N*m of the paper's 9-10 N*m and scales to mu 0.05"},
         &C::reset_torque_rel},
        {{"reset_torque_min_Nm", "N*m", 0.03, 0.0, 30.0,
          "change detection: floor of the relative torque threshold, 20x the 100-ms filtered "
          "estimate's noise"},
         &C::reset_torque_min_Nm},
        {{"reset_slip_mps", "m/s", 0.1, 0.0, 3.0,
          "change detection: slip change that starts a new search: the slip loop holds +-0.02 "
          "m/s, so 0.1 means it lost control"},
         &C::reset_slip_mps},
        {{"refine", "-", 1, 0, 1,
          "1: after a search converges, a pattern search in ln v around g_best re-measures the best "
          "and its neighbours g_best e^(+-h) and moves to a better one (h doubles) or halves h, "
          "until h < refine_min_rel; a stale best (measured in a transient, or on a curve that "
          "moved) is forgotten and a flat top is climbed to its crest (battery seed 1: p10 of the "
          "down kinds 0.898/0.971 -> 0.947/0.996); 0: hold g_best (paper)"},
         &C::refine},
        {{"refine_rel", "-", 0.1, 0.01, 2.0,
          "first refinement step h in ln v: 0.1 = 10.5 % of the held slip, the window's own +-10 % "
          "perturbation, so the step is a share of the slip at any peak slip (0.15: recovery "
          "medians 1.78-2.34 s instead of 1.58-1.72 s, battery seed 1)"},
         &C::refine_rel},
        {{"refine_min_rel", "-", 0.08, 0.001, 1.0,
          "refinement ends when h falls below this: 0.08 ends after the h = 0.1 round (a 0.05 "
          "round lies inside the window's +-10 % dither and only lengthened the search)"},
         &C::refine_min_rel},
        {{"refine_gain_rel", "-", 0.005, 0.0, 0.2,
          "a neighbour is better (and h doubles) when its torque exceeds the best seen by this "
          "share: 0.5 %, above the torque noise of one sub-window and within the 0.5 % of the peak "
          "the strategy is meant to reach"},
         &C::refine_gain_rel},
        {{"refine_level_rel", "-", 0.001, 0.0, 0.2,
          "a lower-slip neighbour is taken when its torque is within this share of the best seen "
          "(a flat top's crest is its low-slip end); 0.1 %, about the torque noise of one window"},
         &C::refine_level_rel},
        {{"refine_centre", "-", 0, 0, 1,
          "1: refinement re-measures its centre with the three-sub-window pattern (slope, in-window "
          "change check); 0 (default): as one plain sub-window, the direction from the swarm's "
          "slope; 1 had the better battery tails but its +-10 % dither kept paper-sim P3's search "
          "34 % longer"},
         &C::refine_centre},
        {{"probe_best", "-", 0, 0, 1,
          "change detection: 1: the probe window at the current slip after a change also counts as "
          "the swarm's first best; 0 (default): only its slope picks the side, since it is read "
          "while the torque still settles and a transient best outranked every particle"},
         &C::probe_best},
        {{"refine_period_s", "s", 0, 0.0, 60.0,
          "change detection: while holding, refine again after this time (0: never, the default): "
          "sees a change that leaves the torque at the held slip alone, at the cost of two or three "
          "~0.1 s windows of +-10 % slip steps per period; 2 and 3 s did not pay on the battery"},
         &C::refine_period_s},
        {{"slope_z", "-", 2.0, 0.0, 10.0,
          "a window's slope says rising or falling (the probe's side after a change, the unimodal "
          "sweep stop) only when |s| exceeds slope_z times its standard error, "
          "from the spread of the torque samples in each sub-window (se(T2 - (T1+T3)/2) / |dv|); "
          "at a small torque on a flat falling side the slope is noise and a 1-sigma 'rise' sent "
          "the swarm to 0.8 m/s past a peak at 0.07 (issue 8); 0: the plain sign (before)"},
         &C::slope_z},
        {{"change_below", "-", 1, 0, 1,
          "change detection: 1 = after a change, a probe at x0 without a significant rise seeds "
          "the swarm on [x0 / reseed_span, x0] and sweeps it from x0 down, so the rig leaves the "
          "old slip downward within the first second (a flat probe seeded [x0/sqrt(span), "
          "x0 sqrt(span)] and visited up to 0.8 m/s after a drop to a peak at 0.05-0.1 m/s); going "
          "higher needs measured evidence (the edge shift); 0: [x0/sqrt(span), x0 sqrt(span)] "
          "ascending (before)"},
         &C::change_below},
        {{"probe_both", "-", 1, 0, 1,
          "change detection: 1 = the probe at x0 after a change counts as rising only when its "
          "x0 + delta/2 torque beats both x0 - delta/2 torques by slope_z standard errors: the "
          "torque settling after a fall rises monotonically through the window and read as a rise "
          "on the flat tail past a new low-slip peak (PSO commanded 0.77 m/s against a 0.09 m/s "
          "peak); and a probe whose slips are not ordered as commanded is no reading (seeded "
          "[x0/span, x0 span]). Battery seeds 1-5: commanded slip-bound violations 11 -> 7, all "
          "42 -> 40; 0: the pattern's slope alone (before)"},
         &C::probe_both},
        {{"v_start", "m/s", 0.15, 0.0, 3.0,
          "slip command before engagement: just above the 0.1 m/s detection"},
         &C::v_start},
      },
      ceiling_rows<C>(10.0, 1.0),
      ceiling_release_rows<C>(),
  }));
  return t;
}

// ceiling_release_rel: the share of the torque level at the last runaway below which the learned
// ceiling is released (a drop of the curve): battery seeds 1-5, PSO phases < 0.97 0.7: 65, 0.85:
// 65, 0.9 (hold 5 s): 91.

double ParticleSwarm::reset_threshold(double torque) const {
  return std::min(cfg_.reset_torque_Nm,
                  std::max(cfg_.reset_torque_rel * std::abs(torque), cfg_.reset_torque_min_Nm));
}

ParticleSwarm::ParticleSwarm(const Config& cfg, std::uint64_t seed)
    : cfg_(cfg), seed_(seed), rng_(seed) {
  Config::table().validate(cfg_);
  if (cfg_.v_min >= cfg_.v_max) {
    throw ParamError("v_min", "v_min = " + format_number(cfg_.v_min) +
                                  " must be below v_max = " + format_number(cfg_.v_max) + " m/s");
  }
  auto whole = [](const char* name, double v, bool switch01) {
    if (v != std::floor(v))
      throw ParamError(name, std::string(name) + " = " + format_number(v) + " must be a whole number" +
                                 (switch01 ? " (0 or 1)" : ""));
  };
  whole("max_iter", cfg_.max_iter, false);
  whole("max_iter_change", cfg_.max_iter_change, false);
  whole("log_space", cfg_.log_space, true);
  whole("objective", cfg_.objective, true);
  whole("unimodal", cfg_.unimodal, true);
  whole("search_check", cfg_.search_check, true);
  whole("refine", cfg_.refine, true);
  whole("probe_best", cfg_.probe_best, true);
  whole("refine_centre", cfg_.refine_centre, true);
  whole("change_below", cfg_.change_below, true);
  whole("probe_both", cfg_.probe_both, true);
  if (cfg_.reseed_span != 0 && cfg_.reseed_span < 1.1) {
    throw ParamError("reseed_span", "reseed_span = " + format_number(cfg_.reseed_span) +
                                        " must be 0 (the whole range) or at least 1.1");
  }
  torque_f_.set_tau(cfg_.tau_monitor_s);
  slip_f_.set_tau(cfg_.tau_monitor_s);
  reset();
}

void ParticleSwarm::reset() {
  ceiling_ = RunawayCeiling{};
  rng_.seed(seed_);
  st_ = Status{};
  st_.g_best = cfg_.v_start;
  sub_ = 0;
  sub_t_ = sum_t_ = sum_v_ = sum_t2_ = 0;
  sweep_offset_ = 0;
  n_ = 0;
  cmd_.reset(cfg_.v_start);
  arrived_ = false;
  stop_sweep_ = false;
  torque_f_.reset();
  slip_f_.reset();
  hold_t_ = ref_t_ = ref_v_ = 0;
  ref_set_ = false;
}

double ParticleSwarm::uniform() {
  return static_cast<double>(rng_() >> 11) * 0x1.0p-53;  // 53 random bits, portable
}

ParticleSwarm::Move ParticleSwarm::move(const Config& c, double x, double u, double p_best,
                                        double g_best, double r1, double r2) {
  if (c.log_space != 0) {  // (15)-(16) on y = ln x: u in ln units
    const double y = std::log(x);
    double u1 = c.w * u + c.c1 * r1 * (std::log(p_best) - y) + c.c2 * r2 * (std::log(g_best) - y);  // (15)
    u1 = std::clamp(u1, -c.u_max_rel, c.u_max_rel);
    const double y1 = std::clamp(y + u1, std::log(c.v_min), std::log(c.v_max));  // (16)
    return {std::exp(y1), y1 - y};
  }
  double u1 = c.w * u + c.c1 * r1 * (p_best - x) + c.c2 * r2 * (g_best - x);  // (15)
  u1 = std::clamp(u1, -c.u_max, c.u_max);
  const double x1 = std::clamp(x + u1, c.v_min, c.v_max);  // (16)
  return {x1, x1 - x};
}

double ParticleSwarm::fitness(const Config& c, double x, double slope, double torque) {
  if (!std::isfinite(slope) || !std::isfinite(torque) || !std::isfinite(x)) return kInf;
  if (c.objective == 0) return std::abs(slope);
  return c.w_slope * (std::abs(slope) + c.k_unstable * std::max(0.0, -slope)) * x - torque;
}

double ParticleSwarm::delta_at(const Config& c, double x) {
  if (c.delta_rel <= 0) return c.delta_mps;
  return std::clamp(c.delta_rel * x, std::min(c.delta_min_mps, c.delta_mps), c.delta_mps);
}

namespace {
// Indices sorted by position, ascending on even sweeps and descending on odd ones.
void serpentine(const std::array<double, ParticleSwarm::kParticles>& x, int sweep,
                std::array<int, ParticleSwarm::kParticles>& order) {
  for (int i = 0; i < ParticleSwarm::kParticles; ++i) order[i] = i;
  for (int i = 1; i < ParticleSwarm::kParticles; ++i)  // insertion sort: 4 elements, no allocation
    for (int k = i; k > 0 && x[order[k]] < x[order[k - 1]]; --k) std::swap(order[k], order[k - 1]);
  if (sweep % 2 == 1) std::reverse(order.begin(), order.end());
}
}  // namespace

void ParticleSwarm::start_search(bool after_change, double around) {
  st_.phase = Phase::searching;
  st_.iteration = 0;
  st_.particle = 0;
  ++st_.searches;
  if (after_change) ++st_.changes;
  iter_limit_ = static_cast<int>(after_change ? cfg_.max_iter_change : cfg_.max_iter);
  sweep_offset_ = 0;
  // Stratified seeding over [lo, hi]: the whole range, or around the current slip after a change.
  double lo = cfg_.v_min, hi = cfg_.v_max;
  if (after_change && cfg_.reseed_span > 0 && std::isfinite(around)) {
    const double x0 = std::clamp(around, cfg_.v_min, cfg_.v_max);
    lo = std::max(cfg_.v_min, x0 / cfg_.reseed_span);
    hi = std::min(cfg_.v_max, x0 * cfg_.reseed_span);
  }
  const bool logs = cfg_.log_space != 0;
  const double a = logs ? std::log(lo) : lo, b = logs ? std::log(hi) : hi;
  for (int i = 0; i < kParticles; ++i) {
    const double y = a + (i + uniform()) / kParticles * (b - a);
    st_.x[i] = logs ? std::exp(y) : y;
    st_.u[i] = 0;
    st_.p_best[i] = st_.x[i];
    st_.p_fit[i] = kInf;  // stale bests are forgotten
  }
  st_.g_fit = kInf;
  st_.g_best = st_.x[0];
  st_.g_torque = 0;
  serpentine(st_.x, 0, st_.order);
  // Directional re-seed (unimodal): first one window at the current slip, whose slope says on
  // which side of it the new peak lies (probe_done seeds the swarm there).
  probing_ = after_change && cfg_.reseed_span > 0 && cfg_.unimodal != 0 && std::isfinite(around);
  if (probing_) {
    st_.x[0] = std::clamp(around, cfg_.v_min, cfg_.v_max);
    st_.p_best[0] = st_.x[0];
    st_.order = {0, 1, 2, 3};
  }
  begin_particle();
}

void ParticleSwarm::seed(double lo, double hi, bool descending) {
  const bool logs = cfg_.log_space != 0;
  const double a = logs ? std::log(lo) : lo, b = logs ? std::log(hi) : hi;
  for (int i = 0; i < kParticles; ++i) {
    const double y = a + (i + uniform()) / kParticles * (b - a);
    st_.x[i] = logs ? std::exp(y) : y;
    st_.u[i] = 0;
    st_.p_best[i] = st_.x[i];
    st_.p_fit[i] = kInf;
  }
  st_.iteration = 0;
  st_.particle = 0;
  sweep_offset_ = descending ? 1 : 0;
  serpentine(st_.x, sweep_offset_, st_.order);
  begin_particle();
}

void ParticleSwarm::probe_done(double x0, double f, double slope, double torque, bool unsteady,
                               bool significant) {
  probing_ = false;
  const double span = cfg_.reseed_span;
  const double e = std::isfinite(f) && std::abs(torque) > 0 ? slope * x0 / std::abs(torque) : 0.0;
  // The probe's slope picks the side; its torque is not a best: it is measured right after the
  // change, while the torque still settles (a best from a transient outranks every particle).
  if (std::isfinite(f) && cfg_.probe_best != 0) {
    st_.g_fit = f;
    st_.g_best = x0;
    st_.g_torque = torque;
    st_.g_slope = slope;
  }
  double lo = x0 / std::sqrt(span), hi = x0 * std::sqrt(span);  // near the peak already
  bool down = false;  // sweep from x0 down
  if (std::isfinite(f) && e > cfg_.edge_slope && significant) {
    lo = x0;
    hi = x0 * span;
  } else if (std::isfinite(f) && cfg_.change_below != 0) {
    // No measured rise: the new peak is at or below x0 as far as the rig can tell. Going
    // higher costs slip (and on a steep falling side the slip loop's hold); the edge shift
    // takes the swarm up again where a rise is measured.
    lo = x0 / span;
    hi = x0;
    down = true;
  } else if (std::isfinite(f) && e < -cfg_.edge_slope) {
    lo = x0 / span;
    hi = x0;
  } else if (unsteady) {  // the probe disagreed with itself: the slip loop holds below x0
    lo = x0 / span;
    hi = x0;
  } else if (!std::isfinite(f)) {
    lo = x0 / span;
    hi = x0 * span;
  }
  seed(std::max(cfg_.v_min, lo), std::min(cfg_.v_max, hi), down);
}

void ParticleSwarm::begin_particle() {
  sub_ = 0;
  sub_t_ = sum_t_ = sum_v_ = sum_t2_ = 0;
  n_ = 0;
  arrived_ = false;
  limited_ = false;
}

ParticleSwarm::Window ParticleSwarm::read_window(double x) const {
  Window w;
  const double dv = mv_[1] - 0.5 * (mv_[0] + mv_[2]);
  const double dT = mt_[1] - 0.5 * (mt_[0] + mt_[2]);
  w.t_mean = (mt_[0] + mt_[1] + mt_[2]) / 3.0;
  w.slope = dT / dv;
  // A window whose slip did not follow the command, or whose torque was held by the operator's
  // T* (the Min selector), says nothing about the curve.
  w.valid = !limited_ && std::abs(dv) >= 0.25 * delta_at(cfg_, x);
  // se(T2 - (T1 + T3)/2) from each sub-window's sample spread; the slope's is that / |dv|.
  const double se_dT = std::sqrt(se_t_[1] * se_t_[1] + 0.25 * (se_t_[0] * se_t_[0] + se_t_[2] * se_t_[2]));
  w.significant = cfg_.slope_z <= 0 || std::abs(dT) > cfg_.slope_z * se_dT;
  w.changed = cfg_.search_check != 0 && w.valid &&
              std::abs(mt_[2] - mt_[0] - w.slope * (mv_[2] - mv_[0])) >
                  std::max(cfg_.search_check_rel * std::abs(w.t_mean), reset_threshold(w.t_mean));
  return w;
}

void ParticleSwarm::finish_particle() {
  const int i = st_.order[st_.particle];
  const Window w = read_window(st_.x[i]);
  const double slope = w.slope, t_mean = w.t_mean;
  const bool valid = w.valid;
  // The curve changed under this very window.
  if (w.changed) {
    // A probe that disagrees with itself is not a new change: the slip is not under control at
    // x0 (a steep falling side) or still settling; searching again at x0 would repeat it
    // forever. It counts as a failed probe instead.
    if (probing_) return probe_done(st_.x[i], kInf, slope, t_mean, true);
    start_search(true, st_.x[i]);
    return;
  }
  const double f = valid ? fitness(cfg_, st_.x[i], slope, t_mean) : kInf;
  if (probing_) {
    // probe_both: a rise at x0 is x0 + delta/2 beating BOTH x0 - delta/2 sub-windows (by slope_z
    // standard errors). Right after a change the torque still settles towards its new level,
    // monotonically over the window (T1 < T2 <= T3 after a fall, the slip spike subsiding): the
    // symmetric pattern cancels only a linear drift, and the rest of a settling exponential
    // reads T2 - (T1 + T3)/2 > 0, up to half of T3 - T1. A real rise survives the harder test:
    // with a linear drift d per sub-window, T2 - T1 = s delta/2 + d and T2 - T3 = s delta/2 - d.
    // A probe whose slips are not ordered as commanded (x0 + delta/2 above both x0 - delta/2
    // sub-windows) was taken while the slip still subsided from the change's spike: its slope is
    // the settling, not the curve, and it reads as no reading (seeded on [x0 / span, x0 span]).
    if (cfg_.probe_both != 0 && !(mv_[1] > mv_[0] && mv_[1] > mv_[2])) {
      probe_done(st_.x[i], kInf, slope, t_mean, false, false);
      return;
    }
    bool rise = w.significant;
    if (cfg_.probe_both != 0) {
      const double z = cfg_.slope_z;
      rise = rise && mt_[1] - mt_[0] > z * std::hypot(se_t_[0], se_t_[1]) &&
             mt_[1] - mt_[2] > z * std::hypot(se_t_[1], se_t_[2]);
    }
    probe_done(st_.x[i], f, slope, t_mean, false, rise);
    return;
  }
  // Clearly past the best: its torque is below the best's by more than the change threshold
  // (a noisy slope sign near the peak, or at a few encoder counts of slip, does not end a sweep).
  // Or no better and its slope points back significantly (slope_z > 0) and by more than
  // edge_slope in relative terms: on a flat falling side the torque deficit stays under the
  // threshold while the slope already says the peak lies behind.
  const double e_rel = std::abs(t_mean) > 0 ? slope * st_.x[i] / std::abs(t_mean) : 0.0;
  const bool worse = f >= st_.g_fit &&
                     (t_mean < st_.g_torque - reset_threshold(st_.g_torque) ||
                      (cfg_.slope_z > 0 && w.significant && std::abs(e_rel) > cfg_.edge_slope));
  if (f < st_.p_fit[i]) {
    st_.p_fit[i] = f;
    st_.p_best[i] = st_.x[i];
  }
  if (f < st_.g_fit) {
    st_.g_fit = f;
    st_.g_best = st_.x[i];
    st_.g_torque = t_mean;
    st_.g_slope = slope;
  }
  // Unimodal: worse than the best and the slope points back along the sweep (ascending: s < 0,
  // descending: s > 0): the rest of this sweep lies further beyond the peak.
  if (cfg_.unimodal != 0 && worse && std::isfinite(f)) {
    const bool ascending = (st_.iteration + sweep_offset_) % 2 == 0;
    if ((ascending && slope < 0) || (!ascending && slope > 0)) stop_sweep_ = true;
  }
  begin_particle();
  if (++st_.particle < kParticles && !stop_sweep_) return;

  // A sweep is complete: converged, or move the swarm (eqs. 15-16).
  st_.particle = 0;
  stop_sweep_ = false;
  ++st_.iteration;
  const auto [lo, hi] = std::minmax_element(st_.x.begin(), st_.x.end());
  if (cfg_.unimodal != 0 && shift_range(*lo, *hi)) return;
  const bool narrow = cfg_.log_space != 0 ? std::log(*hi / *lo) < cfg_.eps_rel : (*hi - *lo) < cfg_.eps_spread;
  const bool converged = narrow || st_.iteration >= iter_limit_;
  if (converged && std::isfinite(st_.g_fit)) {
    if (cfg_.refine != 0) {
      start_refine();
    } else {
      st_.phase = Phase::holding;
      hold_t_ = 0;
      ref_set_ = false;
    }
    return;
  }
  if (converged) {  // nothing measurable (e.g. torque-limited throughout): search again
    --st_.searches;
    start_search(false, st_.g_best);
    return;
  }
  for (int k = 0; k < kParticles; ++k) {
    const double r1 = uniform(), r2 = uniform();
    const Move m = move(cfg_, st_.x[k], st_.u[k], st_.p_best[k], st_.g_best, r1, r2);
    st_.x[k] = m.x;
    st_.u[k] = m.u;
  }
  serpentine(st_.x, st_.iteration + sweep_offset_, st_.order);
}

void ParticleSwarm::start_refine() {
  st_.phase = Phase::refining;
  rc_ = st_.g_best;
  rh_ = cfg_.refine_rel;
  rstage_ = 0;  // re-measure the centre first: g_best's torque may be stale
  // The swarm's three-sub-window slope at g_best says whether the curve still rises there; a
  // level lower slip is only taken on a top that does not (one-window torques carry a bias of
  // the step's direction that a slowly rising Polach curve does not outweigh).
  rising_ = std::abs(st_.g_torque) > 0 && st_.g_slope * rc_ / std::abs(st_.g_torque) > 0;
  rx_ = rc_;
  begin_particle();
}

void ParticleSwarm::refine_go(int stage, double dir) {
  rstage_ = stage;
  rdir_ = dir;
  rx_ = std::clamp(rc_ * std::exp(dir * rh_), cfg_.v_min, cfg_.v_max);
  if (rx_ == rc_ && stage == 1) {  // at a bound: only the other side exists
    rdir_ = -dir;
    rx_ = std::clamp(rc_ * std::exp(-dir * rh_), cfg_.v_min, cfg_.v_max);
  }
  begin_particle();
}

void ParticleSwarm::finish_refine() {
  auto hold = [&] {
    st_.phase = Phase::holding;
    st_.g_best = rc_;
    hold_t_ = 0;
    ref_set_ = false;
  };
  if (rstage_ == 0 && cfg_.refine_centre == 0) {  // the centre as one plain sub-window
    if (limited_ || !std::isfinite(mt_[0])) return hold();
    st_.g_torque = rbest_ = mt_[0];
    return refine_go(1, st_.g_slope >= 0 ? 1.0 : -1.0);  // uphill (the swarm's slope) first
  }
  if (rstage_ == 0) {  // the centre, measured afresh: g_best's torque may be stale
    const Window w = read_window(rx_);
    const double slope = w.slope;
    if (w.changed) {  // (a non-finite mean torque never compares as changed)
      start_search(true, rx_);
      return;
    }
    if (!w.valid || !std::isfinite(w.t_mean)) return hold();
    // The torque at the centre itself: T1, T3 were taken at c - delta/2, corrected by the slope.
    const double t_c = 0.5 * (mt_[0] + mt_[2]) + slope * (rc_ - 0.5 * (mv_[0] + mv_[2]));
    st_.g_torque = t_c;
    st_.g_slope = slope;
    rbest_ = t_c;
    const double e = std::abs(t_c) > 0 ? slope * rc_ / std::abs(t_c) : 0.0;
    return refine_go(1, e >= 0 ? 1.0 : -1.0);  // uphill first
  }
  const double t_x = mt_[0];
  const bool valid = !limited_ && std::isfinite(t_x);
  // Better: move there, and take longer steps the same way. On a flat top (a Polach plateau, a
  // table's flat end) a lower slip that is no worse than the best seen is taken as well: the
  // crest of a flat top is its low-slip end, and the best seen bounds the loss.
  const double tol = cfg_.refine_gain_rel * std::abs(rbest_);
  const bool better = valid && t_x > rbest_ + tol;
  const bool level_down = valid && rx_ < rc_ && !(rising_) && t_x >= rbest_ - cfg_.refine_level_rel * std::abs(rbest_);
  if (better || level_down) {
    st_.g_slope = (t_x - st_.g_torque) / (rx_ - rc_);  // secant: the best estimate of the slope here
    rc_ = rx_;
    st_.g_best = rc_;
    st_.g_torque = t_x;
    rbest_ = std::max(rbest_, t_x);
    ++st_.refinements;
    // A clear gain doubles the step (up to 2 refine_rel, so one window moves the slip by at
    // most ~20 %); a level move keeps it: on a flat top the torque says little about distance.
    if (better) rh_ = std::min(2.0 * rh_, 2.0 * cfg_.refine_rel);
    return refine_go(1, rdir_);
  }
  // The other side only when the slope at the centre does not already say it is downhill.
  const double e = std::abs(st_.g_torque) > 0 ? st_.g_slope * rc_ / std::abs(st_.g_torque) : 0.0;
  if (rstage_ == 1 && !(std::abs(e) > cfg_.edge_slope && e * rdir_ > 0)) return refine_go(2, -rdir_);
  rh_ *= 0.5;  // neither side better: a finer step, or done
  if (rh_ < cfg_.refine_min_rel) return hold();
  refine_go(1, st_.g_slope * rc_ >= 0 ? 1.0 : -1.0);
}

bool ParticleSwarm::shift_range(double lo, double hi) {
  // The best is the swarm's edge and its slope points out of the swarm (relative slope
  // d ln T / d ln v beyond edge_slope): on one peak, the peak lies outside. Seed the swarm
  // beyond the edge, by the re-seed span, keeping the (valid) global best.
  if (!std::isfinite(st_.g_fit) || !(std::abs(st_.g_torque) > 0)) return false;
  const double e = st_.g_slope * st_.g_best / std::abs(st_.g_torque);
  const double span = cfg_.reseed_span > 0 ? cfg_.reseed_span : 3.0;
  double a = 0, b = 0;
  if (st_.g_best >= hi && e > cfg_.edge_slope && st_.g_best < cfg_.v_max) {
    a = st_.g_best;
    b = std::min(cfg_.v_max, st_.g_best * span);
  } else if (st_.g_best <= lo && e < -cfg_.edge_slope && st_.g_best > cfg_.v_min) {
    a = std::max(cfg_.v_min, st_.g_best / span);
    b = st_.g_best;
  } else {
    return false;
  }
  ++st_.shifts;
  st_.iteration = 0;
  st_.particle = 0;
  const bool logs = cfg_.log_space != 0;
  const double ya = logs ? std::log(a) : a, yb = logs ? std::log(b) : b;
  for (int i = 0; i < kParticles; ++i) {
    const double y = ya + (i + uniform()) / kParticles * (yb - ya);
    st_.x[i] = logs ? std::exp(y) : y;
    st_.u[i] = 0;
    st_.p_best[i] = st_.x[i];
    st_.p_fit[i] = kInf;
  }
  serpentine(st_.x, 0, st_.order);
  begin_particle();
  return true;
}

double ParticleSwarm::search_step(double dt, double tq, double vs, bool at_limit) {
  const double x = st_.phase == Phase::refining ? rx_ : st_.x[st_.order[st_.particle]];
  // A refinement neighbour is one plain sub-window at x (its torque is all it needs); the
  // centre and every particle are the three-sub-window pattern.
  const bool point = st_.phase == Phase::refining && (rstage_ != 0 || cfg_.refine_centre == 0);
  const double half = point ? 0.0 : 0.5 * delta_at(cfg_, x) * (sub_ == 1 ? 1.0 : -1.0);
  const double target = std::clamp(x + half, cfg_.v_min, cfg_.v_max);
  const double cmd = cfg_.rate_max > 0 ? cmd_.step(target, cfg_.rate_max, dt) : target;
  if (cfg_.rate_max <= 0) cmd_.reset(cmd);
  if (!arrived_) arrived_ = cmd == target;
  if (!arrived_) return cmd;  // a sub-window's clock starts when the command has arrived
  const double settle = sub_ == 0 ? 2.0 * cfg_.settle_s : cfg_.settle_s;
  sub_t_ += dt;
  if (sub_t_ > settle) {
    limited_ = limited_ || at_limit;
    sum_t_ += tq;
    sum_t2_ += tq * tq;
    sum_v_ += vs;
    ++n_;
  }
  if (sub_t_ >= settle + cfg_.measure_s) {
    mt_[sub_] = n_ > 0 ? sum_t_ / n_ : tq;
    mv_[sub_] = n_ > 0 ? sum_v_ / n_ : vs;
    // Standard error of the mean torque (sample variance / n); none from fewer than 2 samples.
    se_t_[sub_] = n_ > 1 ? std::sqrt(std::max(0.0, sum_t2_ - sum_t_ * sum_t_ / n_) / (n_ - 1) / n_) : 0.0;
    sub_t_ = sum_t_ = sum_v_ = sum_t2_ = 0;
    n_ = 0;
    arrived_ = false;
    if (++sub_ == (point ? 1 : 3)) {
      if (st_.phase == Phase::refining)
        finish_refine();
      else
        finish_particle();
    }
  }
  return cmd;
}

void ParticleSwarm::hold_step(double dt, double tf, double vf) {
  hold_t_ += dt;
  // Keep refining: a change that leaves the torque at the held slip alone (a peak that moved to
  // a larger slip while the held point's adhesion barely changed) is only seen by looking at the
  // neighbours again.
  if (cfg_.refine != 0 && cfg_.refine_period_s > 0 && hold_t_ >= cfg_.refine_period_s) {
    start_refine();
    return;
  }
  if (!ref_set_ && hold_t_ >= cfg_.settle_s + cfg_.measure_s + 3 * cfg_.tau_monitor_s) {
    ref_t_ = tf;
    ref_v_ = vf;
    ref_set_ = true;
    // The adhesion changed while the swarm was searching: the held torque is not the one
    // measured at g_best.
    if (cfg_.search_check != 0 && std::abs(ref_t_ - st_.g_torque) > reset_threshold(ref_t_)) {
      start_search(true, st_.g_best);
      return;
    }
  }
  if (ref_set_ && (std::abs(tf - ref_t_) > reset_threshold(ref_t_) ||
                   std::abs(vf - ref_v_) > cfg_.reset_slip_mps)) {
    start_search(true, st_.g_best);
  }
}

StrategyOutput ParticleSwarm::step(const StrategyInput& in) {
  const double dt = usable_dt(in);
  const double v_r = roller_or_wheel(in);
  const double tq = finite_or(in.torque_est, torque_f_.value());
  const double vs = finite_or(in.v_slip, slip_f_.value());
  const double tf = torque_f_.step(tq, dt);
  const double vf = slip_f_.step(vs, dt);

  if (!in.active) {
    st_.phase = Phase::idle;
    cmd_.reset(cfg_.v_start);
    ceiling_.untrack();
    return {cfg_.v_start, v_r + cfg_.v_start};
  }
  if (st_.phase == Phase::idle) {
    cmd_.reset(std::isfinite(vs) ? std::max(vs, 0.0) : cfg_.v_start);
    start_search(false, cfg_.v_start);
  }
  double cmd = st_.g_best;
  if (st_.phase == Phase::searching || st_.phase == Phase::refining) {
    // The Min selector passes T* instead of the PI's torque: the slip is not under control.
    const bool at_limit = std::isfinite(in.torque_ref) && std::isfinite(in.torque_cmd) &&
                          in.torque_cmd >= in.torque_ref - 0.01 * std::max(1.0, std::abs(in.torque_ref));
    cmd = search_step(dt, tq, vs, at_limit);
  } else {
    hold_step(dt, tf, vf);
    cmd = st_.phase == Phase::holding ? (cfg_.rate_max > 0 ? cmd_.step(st_.g_best, cfg_.rate_max, dt) : st_.g_best)
                                      : cmd_.value();
  }
  if (!std::isfinite(cmd)) {
    cmd = cfg_.v_start;
    cmd_.reset(cmd);
  }
  if (cfg_.ceiling_hold_s > 0) {  // learned ceiling (runaway_ceiling.h) on the command
    // PSO has no best-point memory whose restart releases it: a drop of the filtered torque below
    // ceiling_release_rel of its value at the last runaway does (as in ES). Without it the down
    // phases' misses rose 10 -> 56 (battery seeds 1-5, hold 5 s): a drop runs the wheel away twice
    // at the old peak's slip and the cap sat below the new peak.
    ceiling_.release_below(tf, cfg_.ceiling_release_rel);
    const double cap = ceiling_.step(in.v_slip, cmd, dt, cfg_.ceiling_hold_s, cfg_.ceiling_margin,
                                     cfg_.ceiling_jump_mps, cfg_.ceiling_jump_rel);
    ceiling_.track_level(tf);
    // The particle (or the held g_best) above the cap is measured at the cap; clamping g_best as
    // well while holding changed nothing on the battery.
    if (std::isfinite(cap) && cmd > cap) {
      cmd = std::max(cap, cfg_.v_min);
      cmd_.reset(cmd);
    }
  }
  if (cfg_.rate_max <= 0) cmd_.reset(cmd);
  return {cmd, v_r + cmd};
}

ParamValues ParticleSwarm::Config::paper_preset() {
  // (The learned ceiling is not the paper's either: off.)
  // The paper's algorithm: eqs. 15-16 on v_slip without a velocity clamp (u_max at its maximum
  // exceeds any move inside the range), the plain |dT/dv| objective, a fixed perturbation, the
  // command stepped, every particle visited, the reset function only while holding and a reset
  // that re-initialises the whole range.
  return {{"log_space", 0},  {"u_max", 3.0},    {"objective", 0},    {"delta_rel", 0},
          {"rate_max", 0},   {"unimodal", 0},   {"search_check", 0}, {"reseed_span", 0},
          {"max_iter_change", 3}, {"refine", 0},   {"slope_z", 0},    {"change_below", 0},
          {"probe_both", 0}, {"ceiling_hold_s", 0}};
}

}  // namespace matbench::control
