#include "control/strategies/es.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace matbench::control {

const ParamTable<ExtremumSeeking::Config>& ExtremumSeeking::Config::table() {
  using C = Config;
  static const ParamTable<C> t({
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
      {{"tau_hp_s", "s", 0.15, 0.001, 10.0,
        "high-pass on mu^: corner ~1 Hz, a quarter of the dither, removes the adhesion level"},
       &C::tau_hp_s},
      {{"tau_lp_s", "s", 0.25, 0.001, 10.0,
        "change detection (continuous gradient re-estimation): low-pass of the demodulated "
        "product; one dither period, attenuates its 2w ripple 12x, a new slope shows within it"},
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
  });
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
  engaged_ = false;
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
    grad_f_.reset();
    st_.gradient = st_.slope = 0;
    return {cfg_.v_start, v_r + cfg_.v_start};
  }
  if (!engaged_) {
    engaged_ = true;
    st_.v_centre = cfg_.v_start;
    st_.phase = 0;
    grad_f_.reset(0);
    grad_f_.step(0, 0);
  }
  const double two_pi = 2 * std::numbers::pi;
  st_.phase = std::fmod(st_.phase + two_pi * cfg_.freq_hz * dt, two_pi);
  const double mu_hp = mu - hp_base_.step(mu, dt);
  const double level = std::max(std::abs(level_f_.step(mu, dt)), cfg_.mu_floor);
  st_.amplitude = std::clamp(cfg_.a_rel * st_.v_centre, cfg_.a_min, cfg_.a_max);
  st_.gradient = grad_f_.step(mu_hp * std::sin(st_.phase - cfg_.phase_rad), dt);
  st_.slope = st_.amplitude > 0 ? 2 * st_.gradient / (st_.amplitude * level) : 0.0;
  double rate = cfg_.gain * st_.v_centre * st_.v_centre * st_.slope;
  rate = std::isfinite(rate) ? std::clamp(rate, -cfg_.rate_max, cfg_.rate_max) : 0.0;
  st_.v_centre = std::clamp(st_.v_centre + rate * dt, cfg_.v_min, cfg_.v_max);
  const double v_cmd = st_.v_centre + st_.amplitude * std::sin(st_.phase);
  return {v_cmd, v_r + v_cmd};
}

}  // namespace matbench::control
