#include "control/strategies/es.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "control/strategies/memory_params.h"

namespace matbench::control {

const ParamTable<ExtremumSeeking::Config>& ExtremumSeeking::Config::table() {
  using C = Config;
  static const ParamTable<C> t(join_rows<C>({
      ParamRows<C>{
        {{"freq_hz", "Hz", 4.0, 0.2, 50.0,
          "dither frequency: well below the slip loop (~20 Hz) and the observer (8 Hz corner) so "
          "mu^ follows the dither, yet 16 dither periods in the 4 s the search may take (sweep)"},
         &C::freq_hz},
        {{"a_rel", "-", 0.1, 0.0, 1.0,
          "dither amplitude relative to the slip centre: costs ~0.5 % of the peak on a dry curve "
          "(mu ~ mu_p (1 - ((v - v_p)/v_p)^2)), the same share at any peak slip (sweep)"},
         &C::a_rel},
        {{"a_min", "m/s", 0.012, 0.0, 0.5,
          "smallest dither amplitude: just above the 0.0105 m/s encoder resolution"},
         &C::a_min},
        {{"a_max", "m/s", 0.08, 0.0, 1.0, "largest dither amplitude: bounds the torque ripple at large slip"},
         &C::a_max},
        {{"phase_rad", "rad", 0.0, -3.2, 3.2,
          "demodulation phase: the loop and observer lag (~0.7 rad at 4 Hz) is offset by the high-"
          "pass's lead; the battery sweep (0, 0.3, 0.6, 0.9) was best at 0 (docs/strategies.md)"},
         &C::phase_rad},
        {{"demod", "-", 1.0, 0.0, 1.0,
          "1 = lock-in on the torque estimate against the measured slip (the wheel inertia's J a is "
          "in quadrature with the slip, the observer's 20 ms leak is absent: battery seeds 1-5 "
          "ES phases < 0.97 fall, docs/strategies.md); 0 = mu^ against the commanded dither"},
         &C::demod},
        {{"tau_hp_s", "s", 0.15, 0.001, 10.0,
          "high-pass on mu^: corner ~1 Hz, a quarter of the dither, removes the adhesion level"},
         &C::tau_hp_s},
        {{"tau_lp_s", "s", 0.15, 0.001, 10.0,
          "change detection (continuous gradient re-estimation): low-pass of the demodulated "
          "products; 0.6 dither period. With the lock-in (demod 1) 0.15 rather than 0.25 s: battery "
          "seeds 1-5 recovery medians 0.82-1.85 -> 0.70-1.13 s, phases < 0.97 92 -> 87"},
         &C::tau_lp_s},
        {{"gain", "1/s", 4.0, 0.0, 100.0,
          "integrator gain on v^^2 s: about 0.25 s to the peak of a double exponential, whose "
          "relative curvature is ~1 (sweep)"},
         &C::gain},
        {{"rate_max", "m/s^2", 1.5, 0.01, 50.0,
          "bound on the centre's rate: 0.8 m/s of peak slip range in ~0.5 s, slow enough for the "
          "dither demodulation to keep up"},
         &C::rate_max},
        {{"mu_floor", "-", 0.02, 1e-4, 1.0,
          "lowest mu level the slope is normalised by (below the 0.03 of the very-low braking tests)"},
         &C::mu_floor},
        {{"v_min", "m/s", 0.03, 0.0, 3.0, "lowest slip centre: below every peak the rig shows (0.05 m/s)"},
         &C::v_min},
        {{"v_max", "m/s", 1.5, 0.0, 3.0, "highest slip centre: the slip watchdog limit"}, &C::v_max},
        {{"v_start", "m/s", 0.15, 0.0, 3.0,
          "slip centre at engagement: just above the 0.1 m/s detection, on the stable side"},
         &C::v_start},
      },
      ceiling_rows<C>(5.0, 0.5),
      ceiling_release_rows<C>(),
      ParamRows<C>{
        {{"scan_rise", "-", 0.0, 0.0, 1.0,
          "change detection, scan after a rise: the mean |mu^| over a dither period this fraction "
          "above the best of two periods before, once the best point has settled, is a rise of the "
          "curve (its new peak may lie at much less slip behind a flat tail, where the gradient the "
          "dither measures is zero): the centre scans down in slip, the integrator frozen; 0 = off "
          "(default: each scan step takes a dither period, so at 0.1 the battery's recovery median "
          "after a rise was 1.45 s rather than 0.92 s, phases < 0.97 13 -> 12, docs/strategies.md)"},
         &C::scan_rise},
      },
      scan_step_rows<C>(),
      ParamRows<C>{
        {{"drop_rel", "-", 0.05, 0.001, 0.9,
          "scan after a rise: the scan steps on while the period-mean |mu^| stays within this "
          "fraction of the best; a level this far below the best for forget_s restarts the memory "
          "(and the centre after a drop of restart_drop); the memory's go-backs are not used (the "
          "gradient walk follows small drops)"},
         &C::drop_rel},
        {{"forget_s", "s", 0.25, 0.0, 10.0,
          "change detection, memory: a level below the best by drop_rel this long (one dither "
          "period at freq_hz 4) restarts the memory, so a later rise is measured on the present curve, and after "
          "a drop of restart_drop restarts the centre (0.5 until session 14, when the restart came; "
          "with restart_drop 0.4 and restart_rel 0.5, forget_s 0.5 gave recovery medians after a "
          "fall of 1.04 / 1.04 s on seeds 1-5 and 1.09 / 1.05 s on 11-15, against 0.94 / 0.92 and "
          "1.03 / 0.92 s at 0.25, traction / braking)"},
         &C::forget_s},
        {{"restart_drop", "-", 0.4, 0.0, 1.0,
          "change detection, restart after a large drop: the period-mean |mu^| this fraction below "
          "the best for forget_s moves the centre to restart_rel of the period-mean slip (demodulators "
          "restarted), since on a new curve's flat tail the dither sees no slope and the walk took "
          "seconds to come back past a sharp low-slip peak (battery seeds 1-5 / 6-10 / 11-15: slip-bound "
          "violations 8 / 12 / 13 -> 2 / 9 / 6, phases < 0.97 27 / 18 / 30 -> 24 / 18 / 26; 0.3: 2 / 6 / 4 "
          "violations but recovery after a fall 1.09-1.15 s on seeds 6-15); 1 = off"},
         &C::restart_drop},
        {{"restart_rel", "-", 0.7, 0.0, 1.0,
          "restart after a large drop: the centre moves to this fraction of the period-mean slip "
          "(0.5: recovery after a fall 1.00-1.03 s on seeds 6-15, 0.6 and 0.7: <= 1.00 s)"},
         &C::restart_rel},
      },
  }));
  return t;
}

ExtremumSeeking::ExtremumSeeking(const Config& cfg) : cfg_(cfg) {
  Config::table().validate(cfg_);
  if (cfg_.v_min >= cfg_.v_max)
    throw ParamError("v_min", "v_min = " + format_number(cfg_.v_min) + " must be below v_max = " +
                                  format_number(cfg_.v_max) + " m/s");
  if (cfg_.v_start < cfg_.v_min || cfg_.v_start > cfg_.v_max)
    throw ParamError("v_start", "v_start = " + format_number(cfg_.v_start) + " must lie in [v_min, v_max] = [" +
                                    format_number(cfg_.v_min) + ", " + format_number(cfg_.v_max) + "] m/s");
  if (cfg_.a_min > cfg_.a_max)
    throw ParamError("a_min", "a_min = " + format_number(cfg_.a_min) + " must not exceed a_max = " +
                                  format_number(cfg_.a_max) + " m/s");
  hp_base_.set_tau(cfg_.tau_hp_s);
  t_hp_.set_tau(cfg_.tau_hp_s);
  v_hp_.set_tau(cfg_.tau_hp_s);
  for (LowPass* f : {&ti_, &tq_, &vi_, &vq_, &t_level_}) f->set_tau(cfg_.tau_lp_s);
  grad_f_.set_tau(cfg_.tau_lp_s);
  level_f_.set_tau(cfg_.tau_lp_s);
  reset();
}

void ExtremumSeeking::reset() {
  st_ = Status{};
  st_.v_centre = cfg_.v_start;
  hp_base_.reset();
  grad_f_.reset();
  level_f_.reset();
  for (LowPass* f : {&t_hp_, &v_hp_, &ti_, &tq_, &vi_, &vq_, &t_level_}) f->reset();
  engaged_ = false;
  ceiling_ = RunawayCeiling{};
  period_s_ = sum_mu_ = sum_v_ = 0;
  jump_hold_s_ = 0;
}

double ExtremumSeeking::command_slope(double mu, double level, double dt) {
  const double mu_hp = mu - hp_base_.step(mu, dt);
  st_.gradient = grad_f_.step(mu_hp * std::sin(st_.phase - cfg_.phase_rad), dt);
  return st_.amplitude > 0 ? 2 * st_.gradient / (st_.amplitude * level) : 0.0;
}

// Share of the commanded dither amplitude the measured slip must show for its phasor to be read.
constexpr double follow_min_frac = 0.2;
// Dither amplitudes the slip may be short of v^ before it counts as not reaching it: 3 lengthened
// the paper-dry-wet dry search 0.34 -> 0.39 s, 5 overshot the dry peak (1.9 s), 4 gives 0.32 s
// (seeds 1-5).
constexpr double lag_amplitudes = 4;

// The torque balance of the wheel is T^_e = T_l + J a + beta omega. At the dither frequency the
// J a term is 90 degrees ahead of the slip, so its projection on the measured slip's phasor is
// zero whatever J, the plant's or the observer's: dT_l/dv = Re(T conj V) / |V|^2. Both signals
// pass the same high-pass and demodulators, so their lags cancel in the ratio, as does the slip
// loop's lag (no phase to tune). The relative slope divides by the torque level, which is mu^'s
// level scaled (T_l = mu F_N r_W / Rg_W), floored at mu_floor as in the mu^ form.
double ExtremumSeeking::lock_in_slope(const StrategyInput& in, double mu_level, double dt) {
  const double t_e = finite_or(in.torque_est, t_level_.value());
  const double v_s = finite_or(in.v_slip, v_hp_.value());
  const double t_hp = t_e - t_hp_.step(t_e, dt);
  const double v_hp = v_s - v_hp_.step(v_s, dt);
  const double sn = std::sin(st_.phase - cfg_.phase_rad), cs = std::cos(st_.phase - cfg_.phase_rad);
  const double ti = ti_.step(t_hp * sn, dt), tq = tq_.step(t_hp * cs, dt);
  const double vi = vi_.step(v_hp * sn, dt), vq = vq_.step(v_hp * cs, dt);
  const double t_lev = t_level_.step(t_e, dt);
  // |V| is half the slip amplitude after the demodulator. A slip that stays short of the centre
  // and does not follow the dither (torque-limited during a ramp below the peak: the PI is at T*)
  // carries no slope, only the ramp: below follow_min_frac of the commanded response the centre
  // holds (it wound up to 0.87 m/s under a 20 N*m/s ramp and ran away at the peak, battery seed 1
  // case 94).
  const double v_ref = follow_min_frac * 0.5 * st_.amplitude;
  const double v2 = vi * vi + vq * vq;
  const bool lagging = v_hp_.value() < st_.v_centre - lag_amplitudes * st_.amplitude;  // short of v^
  if ((lagging && !(v2 >= v_ref * v_ref)) || !(v2 > 0)) {
    st_.gradient = 0;
    return 0.0;
  }
  double g_t = (ti * vi + tq * vq) / v2;  // [N*m/(m/s)]
  // Nor does v^ climb after engagement until the wheel has once reached it: a slip rising
  // through the engagement ramp leaks its trend into both demodulators (paper-dry-wet: v^ 0.55
  // m/s against a 0.25 peak, search time 0.34 -> 1.7 s). Later (a change up or down) it may:
  // the same rule throughout slowed the battery's recovery median 1.4 -> 1.8 s.
  if (!lagging) reached_ = true;
  if (lagging && !reached_) g_t = std::min(g_t, 0.0);
  st_.gradient = g_t;
  if (!(std::abs(t_lev) > 1e-9)) return 0.0;
  return g_t / std::abs(t_lev) * std::min(1.0, std::abs(mu_level) / cfg_.mu_floor);
}

// Before its restart after a large drop (session 14, memory_update below, which releases it too),
// ES had no best-point memory whose restart releases the ceiling after a large drop of the curve
// (runaway_ceiling.h): it releases when the mu level falls below ceiling_release_rel (0.7) of the
// level at the last runaway. A drop runs the wheel away at the old peak's slip (the level is still the old
// one, the 0.15 s low-pass) and again while the centre is still there, which confirmed a ceiling
// below the new curve's peak (battery seeds 1-5, ES phases < 0.97 in the down phases: 7
// without the ceiling, 22 with it alone, 3 with this release; keep 0.5: 8, 0.85: 3, 0.95: 7;
// all phases 81 -> 50 -> 28).

// [dither periods] the integrator holds after a restart's jump of the centre, while the
// demodulators restart (a scan's jump holds two): a jump down reads as a secant slope for a
// moment, but the walk after a fall must not wait (battery seeds 1-5, restart_drop 0.3: recovery
// after a fall 1.24 / 1.28 s holding 2 periods, 1.04 / 1.10 at 1, 0.98 / 1.00 at 0.5, 1.00 / 1.04
// at 0).
constexpr double kRestartHoldPeriods = 0.5;
// [dither periods] the same hold after a scan's jump (session 13: without it the walk after the
// scan's return climbed from 0.12 back to 0.29 m/s).
constexpr double kScanHoldPeriods = 2.0;

// The memory (scan_rise > 0 or restart_drop < 1): updated once per dither period with the
// period's means of |mu^| and of the measured slip, in which the dither cancels. While a scan is
// under way the centre is the scan's command (held between updates; the integrator frozen); the
// memory's return to the best point ends it and the gradient walk resumes there. A restart after
// a large drop moves the centre to restart_rel of the period-mean slip. The memory's other
// go-backs are not used (the gradient walk follows small drops). True when the memory set or
// holds the centre at this step.
bool ExtremumSeeking::memory_update(const StrategyInput& in, double mu, double dt) {
  if (!(cfg_.scan_rise > 0) && !(cfg_.restart_drop < 1)) return false;
  period_s_ += dt;
  sum_mu_ += std::abs(mu) * dt;
  sum_v_ += finite_or(in.v_slip, st_.v_centre) * dt;
  const double period = 1.0 / cfg_.freq_hz;
  if (period_s_ >= period - 1e-9) {
    const bool was_scanning = st_.best.scanning();
    const double v_mean = sum_v_ / period_s_, mu_mean = sum_mu_ / period_s_;
    const BestPoint::Scan scan{cfg_.scan_rise, cfg_.scan_rel, cfg_.scan_settle_s, cfg_.v_min};
    // The memory counts in whole dither periods (its forget_s of 0.25 s is one period), whatever
    // the measured periods' jitter summed to.
    const BestPoint::Action act = st_.best.update(v_mean, mu_mean, period, cfg_.drop_rel, cfg_.forget_s,
                                                  cfg_.restart_drop, {}, st_.v_centre, scan);
    period_s_ = sum_mu_ = sum_v_ = 0;
    const bool restart = act == BestPoint::Action::restart;
    if (restart || act == BestPoint::Action::scan || (was_scanning && act == BestPoint::Action::back_to_best)) {
      const double target = std::clamp(st_.best.target(act, v_mean, cfg_.restart_rel), cfg_.v_min, cfg_.v_max);
      if (target != st_.v_centre) {
        // A jump of the centre is a step in the slip and the torque, which the high-passes pass
        // and the demodulators read as the secant slope between the two points: the walk after
        // a scan's return climbed from 0.12 back to 0.29 m/s. The demodulators restart and the
        // integrator holds while the high-passes settle.
        for (LowPass* f : {&ti_, &tq_, &vi_, &vq_}) f->reset(0);
        jump_hold_s_ = (restart ? kRestartHoldPeriods : kScanHoldPeriods) * period;
      }
      if (restart) ceiling_.release();  // a large drop: the ceiling learned on the old curve is gone
      st_.v_centre = target;
      return true;
    }
  }
  if (jump_hold_s_ > 0) {
    jump_hold_s_ -= dt;
    return true;
  }
  return st_.best.scanning();  // between a scan's steps the centre holds its last one
}

StrategyOutput ExtremumSeeking::step(const StrategyInput& in) {
  const double dt = usable_dt(in);
  const double v_r = roller_or_wheel(in);
  const double mu = finite_or(in.mu_hat, level_f_.value());
  if (!in.active) {
    // Hold the start command; keep the mu filters primed so engagement has no transient.
    engaged_ = false;
    st_.v_centre = cfg_.v_start;
    st_.phase = 0;
    hp_base_.step(mu, dt);
    level_f_.step(mu, dt);
    t_hp_.step(finite_or(in.torque_est, t_hp_.value()), dt);
    v_hp_.step(finite_or(in.v_slip, v_hp_.value()), dt);
    t_level_.step(finite_or(in.torque_est, t_level_.value()), dt);
    grad_f_.reset();
    for (LowPass* f : {&ti_, &tq_, &vi_, &vq_}) f->reset();
    st_.gradient = st_.slope = 0;
    st_.best = BestPoint{};
    period_s_ = sum_mu_ = sum_v_ = 0;
    jump_hold_s_ = 0;
    ceiling_.untrack();
    return {cfg_.v_start, v_r + cfg_.v_start};
  }
  if (!engaged_) {
    engaged_ = true;
    st_.v_centre = cfg_.v_start;
    st_.phase = 0;
    grad_f_.reset(0);
    grad_f_.step(0, 0);
    reached_ = false;
    for (LowPass* f : {&ti_, &tq_, &vi_, &vq_}) {
      f->reset(0);
      f->step(0, 0);
    }
  }
  const double two_pi = 2 * std::numbers::pi;
  st_.phase = std::fmod(st_.phase + two_pi * cfg_.freq_hz * dt, two_pi);
  const double level = std::max(std::abs(level_f_.step(mu, dt)), cfg_.mu_floor);
  st_.amplitude = std::clamp(cfg_.a_rel * st_.v_centre, cfg_.a_min, cfg_.a_max);
  st_.slope = cfg_.demod > 0.5 ? lock_in_slope(in, level_f_.value(), dt) : command_slope(mu, level, dt);
  double rate = cfg_.gain * st_.v_centre * st_.v_centre * st_.slope;
  rate = std::isfinite(rate) ? std::clamp(rate, -cfg_.rate_max, cfg_.rate_max) : 0.0;
  if (!memory_update(in, mu, dt))  // a scan or a restart sets the centre itself
    st_.v_centre = std::clamp(st_.v_centre + rate * dt, cfg_.v_min, cfg_.v_max);
  double v_cmd = st_.v_centre + st_.amplitude * std::sin(st_.phase);
  if (cfg_.ceiling_hold_s > 0) {  // learned ceiling (runaway_ceiling.h)
    ceiling_.release_below(level_f_.value(), cfg_.ceiling_release_rel);
    const double cap = ceiling_.step(in.v_slip, v_cmd, dt, cfg_.ceiling_hold_s, cfg_.ceiling_margin,
                                     cfg_.ceiling_jump_mps, cfg_.ceiling_jump_rel);
    ceiling_.track_level(level_f_.value());
    if (std::isfinite(cap)) {
      // The centre is held at the cap (so the integrator does not wind up against it) and the
      // dither's top clipped there: with the dither kept wholly below the cap (centre at cap - A)
      // battery seeds 1-5 ES phases < 0.97 were 50 rather than 28.
      st_.v_centre = std::max(std::min(st_.v_centre, cap), cfg_.v_min);
      v_cmd = std::max(std::min(v_cmd, cap), cfg_.v_min);
    }
  }
  return {v_cmd, v_r + v_cmd};
}

}  // namespace matbench::control
