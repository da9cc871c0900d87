#include "control/strategies/pso.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace matbench::control {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}

const ParamTable<ParticleSwarm::Config>& ParticleSwarm::Config::table() {
  using C = Config;
  static const ParamTable<C> t({
      {{"v_min", "m/s", 0.05, 0.0, 3.0, "search range low end: above zero so the slip loop stays engaged"},
       &C::v_min},
      {{"v_max", "m/s", 0.8, 0.0, 3.0,
        "search range high end: 2x the largest built-in peak slip (0.45 m/s) and below the 1.0 m/s "
        "constant-slip set point, so a particle plus the PI's overshoot stays under 1.2 m/s"},
       &C::v_max},
      {{"delta_mps", "m/s", 0.04, 0.001, 0.5,
        "slip perturbation per window: 0.04 m/s moves mu by ~0.01 on the flat side (0.1 N*m at "
        "450 N), 30x the torque noise of a window mean (sweep)"},
       &C::delta_mps},
      {{"settle_s", "s", 0.06, 0.0, 2.0,
        "unmeasured start of a sub-window: 4 slip-loop time constants (~15 ms) after a step (sweep)"},
       &C::settle_s},
      {{"measure_s", "s", 0.06, 0.001, 2.0,
        "averaged end of a sub-window: 6 encoder windows, torque noise / 8 (sweep)"},
       &C::measure_s},
      {{"w", "-", 0.5, 0.0, 1.0, "inertia weight; <= 1 for safety (paper), 0.5 damps the swarm in ~4 sweeps"},
       &C::w},
      {{"c1", "-", 0.8, 0.0, 1.0, "cognitive coefficient; <= 1 for safety (paper) (sweep)"}, &C::c1},
      {{"c2", "-", 1.0, 0.0, 1.0,
        "social coefficient; <= 1 for safety (paper), at the limit for fast convergence to g_best (sweep)"},
       &C::c2},
      {{"u_max", "m/s", 0.3, 0.001, 3.0,
        "velocity clamp: a third of the search range per sweep, so no jump crosses it whole"},
       &C::u_max},
      {{"eps_spread", "m/s", 0.03, 0.0, 1.0,
        "converged when the swarm is narrower than this: below the ~0.1 m/s width of the 1 % band "
        "around the dry peak"},
       &C::eps_spread},
      {{"max_iter", "-", 6, 1, 100,
        "converged after this many sweeps (~0.36 s per particle, ~1.4 s per sweep) (sweep)"},
       &C::max_iter},
      {{"k_unstable", "-", 1.0, 0.0, 100.0,
        "extra cost of a negative slope: breaks ties against flat unstable regions, biasing "
        "towards the stable side"},
       &C::k_unstable},
      {{"w_torque", "1/(m/s)", 5.0, 0.0, 1000.0,
        "weight of the window's mean torque: 1 N*m more counts like 5 N*m/(m/s) less slope, so the "
        "flat far side (1.3 N*m below the dry peak) loses to the peak (sweep)"},
       &C::w_torque},
      {{"tau_monitor_s", "s", 0.1, 0.0, 5.0,
        "low-pass of torque and slip while holding: ignores noise, passes a wetting in ~0.3 s"},
       &C::tau_monitor_s},
      {{"reset_torque_Nm", "N*m", 0.5, 0.0, 30.0,
        "torque change that re-initialises: mu 0.033 at 450 N, 10x the held torque's noise"},
       &C::reset_torque_Nm},
      {{"reset_torque_rel", "-", 0.05, 0.0, 1.0,
        "change detection: a held torque that moves by this share re-initialises (if below "
        "reset_torque_Nm); 5 % is the 0.5 N*m of the paper's 9-10 N*m and scales to mu 0.05"},
       &C::reset_torque_rel},
      {{"reset_torque_min_Nm", "N*m", 0.03, 0.0, 30.0,
        "floor of the relative torque threshold: 20x the 100-ms filtered estimate's noise"},
       &C::reset_torque_min_Nm},
      {{"reset_slip_mps", "m/s", 0.1, 0.0, 3.0,
        "change detection: slip change that re-initialises: the slip loop holds +-0.02 m/s, so 0.1 "
        "means it lost control"},
       &C::reset_slip_mps},
      {{"v_start", "m/s", 0.15, 0.0, 3.0,
        "slip command before engagement: just above the 0.1 m/s detection"},
       &C::v_start},
  });
  return t;
}

double ParticleSwarm::reset_threshold() const {
  const double held = ref_set_ ? std::abs(ref_t_) : std::abs(st_.g_torque);
  return std::min(cfg_.reset_torque_Nm, std::max(cfg_.reset_torque_rel * held, cfg_.reset_torque_min_Nm));
}

ParticleSwarm::ParticleSwarm(const Config& cfg, std::uint64_t seed)
    : cfg_(cfg), seed_(seed), rng_(seed) {
  Config::table().validate(cfg_);
  if (cfg_.v_min >= cfg_.v_max) {
    throw ParamError("v_min", "v_min = " + format_number(cfg_.v_min) +
                                  " must be below v_max = " + format_number(cfg_.v_max) + " m/s");
  }
  if (cfg_.max_iter != std::floor(cfg_.max_iter)) {
    throw ParamError("max_iter", "max_iter = " + format_number(cfg_.max_iter) + " must be a whole number");
  }
  torque_f_.set_tau(cfg_.tau_monitor_s);
  slip_f_.set_tau(cfg_.tau_monitor_s);
  reset();
}

void ParticleSwarm::reset() {
  rng_.seed(seed_);
  st_ = Status{};
  st_.g_best = cfg_.v_start;
  sub_ = 0;
  sub_t_ = sum_t_ = sum_v_ = 0;
  n_ = 0;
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
  double u1 = c.w * u + c.c1 * r1 * (p_best - x) + c.c2 * r2 * (g_best - x);  // (18)
  u1 = std::clamp(u1, -c.u_max, c.u_max);
  const double x1 = std::clamp(x + u1, c.v_min, c.v_max);  // (19)
  return {x1, x1 - x};
}

double ParticleSwarm::fitness(const Config& c, double slope, double torque) {
  if (!std::isfinite(slope) || !std::isfinite(torque)) return kInf;
  return std::abs(slope) + c.k_unstable * std::max(0.0, -slope) - c.w_torque * torque;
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

void ParticleSwarm::start_search() {
  st_.phase = Phase::searching;
  st_.iteration = 0;
  st_.particle = 0;
  ++st_.searches;
  const double span = cfg_.v_max - cfg_.v_min;
  for (int i = 0; i < kParticles; ++i) {
    st_.x[i] = cfg_.v_min + (i + uniform()) / kParticles * span;
    st_.u[i] = 0;
    st_.p_best[i] = st_.x[i];
    st_.p_fit[i] = kInf;
  }
  st_.g_fit = kInf;
  st_.g_best = st_.x[0];
  serpentine(st_.x, 0, st_.order);
  sub_ = 0;
  sub_t_ = sum_t_ = sum_v_ = 0;
  n_ = 0;
}

void ParticleSwarm::finish_particle() {
  const int i = st_.order[st_.particle];
  const double dv = mv_[1] - 0.5 * (mv_[0] + mv_[2]);
  const double dT = mt_[1] - 0.5 * (mt_[0] + mt_[2]);
  const double t_mean = (mt_[0] + mt_[1] + mt_[2]) / 3.0;
  const double f = std::abs(dv) < 0.25 * cfg_.delta_mps ? kInf : fitness(cfg_, dT / dv, t_mean);
  if (f < st_.p_fit[i]) {
    st_.p_fit[i] = f;
    st_.p_best[i] = st_.x[i];
  }
  if (f < st_.g_fit) {
    st_.g_fit = f;
    st_.g_best = st_.x[i];
    st_.g_torque = t_mean;
  }
  if (++st_.particle < kParticles) return;

  // A sweep is complete: converged, or move the swarm (eqs. 18-19).
  st_.particle = 0;
  ++st_.iteration;
  const auto [lo, hi] = std::minmax_element(st_.x.begin(), st_.x.end());
  const bool converged = (*hi - *lo) < cfg_.eps_spread || st_.iteration >= static_cast<int>(cfg_.max_iter);
  if (converged && std::isfinite(st_.g_fit)) {
    st_.phase = Phase::holding;
    hold_t_ = 0;
    ref_set_ = false;
    return;
  }
  if (converged) {  // nothing measurable (e.g. torque-limited throughout): search again
    --st_.searches;
    start_search();
    return;
  }
  for (int k = 0; k < kParticles; ++k) {
    const double r1 = uniform(), r2 = uniform();
    const Move m = move(cfg_, st_.x[k], st_.u[k], st_.p_best[k], st_.g_best, r1, r2);
    st_.x[k] = m.x;
    st_.u[k] = m.u;
  }
  serpentine(st_.x, st_.iteration, st_.order);
}

StrategyOutput ParticleSwarm::step(const StrategyInput& in) {
  const double dt = usable_dt(in);
  const double v_r = roller_or_wheel(in);
  const double tq = finite_or(in.torque_est, torque_f_.value());
  const double vs = finite_or(in.v_slip, slip_f_.value());
  const double tf = torque_f_.step(tq, dt);
  const double vf = slip_f_.step(vs, dt);

  if (!in.active) {
    if (st_.phase != Phase::idle) {
      st_.phase = Phase::idle;
    }
    return {cfg_.v_start, v_r + cfg_.v_start};
  }
  if (st_.phase == Phase::idle) start_search();

  double cmd = st_.g_best;
  if (st_.phase == Phase::searching) {
    const double x = st_.x[st_.order[st_.particle]];
    const double half = 0.5 * cfg_.delta_mps * (sub_ == 1 ? 1.0 : -1.0);
    cmd = std::clamp(x + half, cfg_.v_min, cfg_.v_max);
    const double settle = sub_ == 0 ? 2.0 * cfg_.settle_s : cfg_.settle_s;
    sub_t_ += dt;
    if (sub_t_ > settle) {
      sum_t_ += tq;
      sum_v_ += vs;
      ++n_;
    }
    if (sub_t_ >= settle + cfg_.measure_s) {
      mt_[sub_] = n_ > 0 ? sum_t_ / n_ : tq;
      mv_[sub_] = n_ > 0 ? sum_v_ / n_ : vs;
      sub_t_ = sum_t_ = sum_v_ = 0;
      n_ = 0;
      if (++sub_ == 3) {
        sub_ = 0;
        finish_particle();
      }
    }
  } else {  // holding at g_best; watch for a new adhesion condition
    hold_t_ += dt;
    if (!ref_set_ && hold_t_ >= cfg_.settle_s + cfg_.measure_s + cfg_.tau_monitor_s) {
      ref_t_ = tf;
      ref_v_ = vf;
      ref_set_ = true;
      if (std::abs(ref_t_ - st_.g_torque) > reset_threshold()) {  // changed while searching
        start_search();
        return {st_.g_best, v_r + st_.g_best};
      }
    }
    if (ref_set_ && (std::abs(tf - ref_t_) > reset_threshold() ||
                     std::abs(vf - ref_v_) > cfg_.reset_slip_mps)) {
      start_search();
    }
    cmd = st_.g_best;
  }
  if (!std::isfinite(cmd)) cmd = cfg_.v_start;
  return {cmd, v_r + cmd};
}

ParamValues ParticleSwarm::Config::paper_preset() { return {}; }  // TODO(issue 14): fill

}  // namespace matbench::control
