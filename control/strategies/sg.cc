#include "control/strategies/sg.h"

#include <algorithm>
#include <cmath>

namespace matbench::control {

const ParamTable<SteepestGradient::Config>& SteepestGradient::Config::table() {
  using C = Config;
  static const ParamTable<C> t({
      {{"alpha", "(m/s)^2", 0.02, 0.0, 10.0,
        "adaptation constant: on the dry curve's 0.7 /(m/s) slope at 0.15 m/s it steps 0.014 m/s "
        "per update, on the flat far side (-0.15) 0.003 m/s (sweep)"},
       &C::alpha},
      {{"update_s", "s", 0.05, 0.002, 2.0,
        "difference interval; 50 ms lets the slip loop (~15 ms) settle after each step, so the "
        "differences see the curve, not the transient (sweep)"},
       &C::update_s},
      {{"tau_slip_s", "s", 0.02, 0.0, 1.0,
        "slip low-pass; 20 ms averages the 0.01 m/s encoder quantisation, equal to the mu filter "
        "so both differences have the same lag"},
       &C::tau_slip_s},
      {{"tau_mu_s", "s", 0.02, 0.0, 1.0,
        "mu^ low-pass; 20 ms, the same lag as the slip filter"},
       &C::tau_mu_s},
      {{"eps_dv", "m/s", 0.004, 1e-6, 1.0,
        "slip differences below this are noise (filtered quantisation ~0.002 m/s): guard path"},
       &C::eps_dv},
      {{"probe_mps", "m/s", 0.01, 0.0, 0.5,
        "change detection: guard-path probing step (turned round at v_min/v_max: bound detection); "
        "larger than eps_dv so the next difference is measurable, small enough to dither within "
        "1 % of the peak mu"},
       &C::probe_mps},
      {{"step_max", "m/s", 0.05, 1e-4, 1.0,
        "clamp of one update's step; bounds the paper's large corrections on steep curves"},
       &C::step_max},
      {{"v_min", "m/s", 0.05, 0.0, 3.0, "lowest slip command; keeps the slip loop engaged"},
       &C::v_min},
      {{"v_max", "m/s", 1.5, 0.0, 3.0,
        "highest slip command; 1.5x the constant-slip set point, bounds the flat-curve drift"},
       &C::v_max},
      {{"v_start", "m/s", 0.15, 0.0, 3.0,
        "slip command at engagement: just above the 0.1 m/s detection, on the stable side"},
       &C::v_start},
      {{"track_band", "m/s", 0.1, 0.0, 3.0,
        "eq. (11) uses the measured slip within this of the last command (10x the PI's tracking "
        "error), so a transient excursion after an adhesion drop is not adopted as the command"},
       &C::track_band},
  });
  return t;
}

SteepestGradient::SteepestGradient(const Config& cfg) : cfg_(cfg) {
  Config::table().validate(cfg_);
  if (cfg_.v_min >= cfg_.v_max) {
    throw ParamError("v_min", "v_min = " + format_number(cfg_.v_min) +
                                  " must be below v_max = " + format_number(cfg_.v_max) + " m/s");
  }
  if (cfg_.v_start < cfg_.v_min || cfg_.v_start > cfg_.v_max) {
    throw ParamError("v_start", "v_start = " + format_number(cfg_.v_start) + " must lie in [v_min, v_max] = [" +
                                    format_number(cfg_.v_min) + ", " + format_number(cfg_.v_max) + "] m/s");
  }
  slip_f_.set_tau(cfg_.tau_slip_s);
  mu_f_.set_tau(cfg_.tau_mu_s);
  reset();
}

void SteepestGradient::reset() {
  st_ = Status{};
  slip_f_.reset();
  mu_f_.reset();
  v_cmd_ = cfg_.v_start;
  prev_v_ = prev_mu_ = 0;
  cadence_.reset();
}

StrategyOutput SteepestGradient::step(const StrategyInput& in) {
  const double dt = usable_dt(in);
  const double v_r = roller_or_wheel(in);
  const double vs = slip_f_.step(finite_or(in.v_slip, slip_f_.value()), dt);
  const double mu = mu_f_.step(finite_or(in.mu_hat, mu_f_.value()), dt);

  const SearchCadence::Tick tick = cadence_.step(in.active, dt, cfg_.update_s);
  if (tick.idle) {
    st_ = Status{};
    v_cmd_ = cfg_.v_start;
    return {v_cmd_, v_r + v_cmd_};
  }
  if (tick.first) {
    prev_v_ = vs;
    prev_mu_ = mu;
    v_cmd_ = std::clamp(cfg_.v_start, cfg_.v_min, cfg_.v_max);
  }

  if (tick.update) {
    const double dv = vs - prev_v_;   // (13)
    const double dmu = mu - prev_mu_; // (12)
    double step = 0;
    if (std::abs(dv) < cfg_.eps_dv) {
      st_.guarded = true;
      step = cfg_.probe_mps * st_.direction;
    } else {
      st_.guarded = false;
      st_.slope = dmu / dv;  // (14)
      step = std::clamp(cfg_.alpha * st_.slope, -cfg_.step_max, cfg_.step_max);
      if (step > 0) st_.direction = 1;
      if (step < 0) st_.direction = -1;
    }
    if (!std::isfinite(step)) step = 0;
    st_.step = step;
    const double base = std::clamp(vs, v_cmd_ - cfg_.track_band, v_cmd_ + cfg_.track_band);
    v_cmd_ = std::clamp(base + step, cfg_.v_min, cfg_.v_max);  // (11)
    // Bound detection: a command resting on a limit means the peak is inside the range (e.g. the
    // curve rose after an ice patch while SG sat at v_min): the probe turns round.
    if (v_cmd_ <= cfg_.v_min && step < 0) st_.direction = 1;
    if (v_cmd_ >= cfg_.v_max && step > 0) st_.direction = -1;
    prev_v_ = vs;
    prev_mu_ = mu;
  }
  return {v_cmd_, v_r + v_cmd_};
}

ParamValues SteepestGradient::Config::paper_preset() { return {}; }  // TODO(issue 14): fill

}  // namespace matbench::control
