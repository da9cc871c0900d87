#include "control/slip_controller.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace matbench::control {

const ParamTable<SlipControlConfig>& SlipControlConfig::table() {
  using C = SlipControlConfig;
  static const ParamTable<C> t({
      {{"kp", "N*m/(m/s)", 8.0, 0.0, 100.0,
        "slip PI proportional gain: ~130 rad/s loop bandwidth with J_W = 0.002 kg*m^2; chosen on paper-sim profile changes (README)"},
       &C::kp},
      {{"ki", "N*m/m", 200.0, 0.0, 5000.0,
        "slip PI integral gain: corner ki/kp = 25 rad/s, a fifth of the P bandwidth"},
       &C::ki},
      {{"detect_mps", "m/s", 0.10, 0.01, 2.0,
        "slip detection threshold; below every built-in curve's peak slip so MAT can search"},
       &C::detect_mps},
      {{"release_mps", "m/s", 0.05, 0.0, 2.0,
        "once the torque reference is back to zero, release the slip controller below this"},
       &C::release_mps},
      {{"accel_fb", "-", 0.8, 0.0, 0.95,
        "slip-acceleration feedback against a runaway: the PI gives up this share of J_m a_slip / k_W, the measured torque that accelerates the wheel against the roller (0 = off, as in the paper's presets; 0.8: battery seeds 1-5 faulted runs 82 -> 50, README); below 1, since on the inertia this loop's gain is this share and the speed estimate delays it ~10 ms (1 and more limit-cycle)"},
       &C::accel_fb},
      {{"accel_band_rel", "-", 0.02, 0.0, 1.0,
        "slip-acceleration feedback acts only on the accelerating torque beyond this share of |T*|: a search's slip steps and encoder quantisation stay below it (battery seed 1 sweep, README)"},
       &C::accel_band_rel},
      {{"accel_tau_s", "s", 0.005, 1e-4, 0.1,
        "time constant of the slip acceleration a_slip = (v_slip - v_slip_f) / tau: half the encoder window, so a runaway shows within it"},
       &C::accel_tau_s},
  });
  return t;
}

std::vector<ParamSpec> SlipControlConfig::all_specs() {
  std::vector<ParamSpec> v = table().specs();
  for (const auto& s : DisturbanceObserverConfig::table().specs()) v.push_back(s);
  return v;
}

bool SlipControlConfig::has(std::string_view name) {
  return table().find(name) || DisturbanceObserverConfig::table().find(name);
}

bool SlipControlConfig::set(std::string_view name, double value) {
  if (table().find(name)) {
    table().set(*this, name, value);
    return true;
  }
  if (DisturbanceObserverConfig::table().find(name)) {
    DisturbanceObserverConfig::table().set(dob, name, value);
    return true;
  }
  return false;
}

void SlipControlConfig::validate() const {
  table().validate(*this);
  DisturbanceObserverConfig::table().validate(dob);
  if (release_mps > detect_mps) {
    throw ParamError("release_mps", "release_mps = " + format_number(release_mps) +
                                        " must not exceed detect_mps = " + format_number(detect_mps));
  }
  if (!(torque_limit_Nm > 0) || !(r_W > 0) || !(Rg_W > 0) || !(r_R > 0) || !(Rg_R > 0)) {
    throw ParamError("slip_controller", "torque limit, radii and gear ratios must be > 0");
  }
}

SlipController::SlipController(const SlipControlConfig& cfg, std::unique_ptr<Strategy> strategy)
    : cfg_(cfg), strategy_(std::move(strategy)), dob_((cfg.validate(), cfg.dob)), roller_f_(cfg.dob.tau_s),
      slip_f_(cfg.accel_tau_s) {
  if (!strategy_) throw std::invalid_argument("SlipController needs a strategy");
}

void SlipController::reset() {
  strategy_->reset();
  dob_.reset();
  integ_ = 0;
  active_ = false;
  last_cmd_ = 0;
  sigma_ = 1;
  roller_f_.reset();
  slip_f_.reset();
}

SlipControlOutput SlipController::step(const SlipControlInput& in) {
  SlipControlOutput out;
  const double kw = cfg_.r_W / cfg_.Rg_W;  // motor rad/s -> wheel surface m/s
  out.v_wheel = in.wheel_speed_rad_s * kw;
  out.v_roller = in.roller_speed_rad_s * cfg_.r_R / cfg_.Rg_R;
  out.v_slip = out.v_wheel - out.v_roller;

  const auto obs = dob_.step(in.wheel_speed_rad_s, in.torque_est, in.dt);
  out.mu_hat = obs.mu_hat;

  // Working direction: the sign of T*, held while it is zero. A flip means the search state
  // belongs to the other side of the curve: reset it and re-arm slip detection.
  const double t_ref = std::clamp(in.torque_ref, -cfg_.torque_limit_Nm, cfg_.torque_limit_Nm);
  const int sigma = t_ref > 0 ? 1 : t_ref < 0 ? -1 : sigma_;
  if (sigma != sigma_) {
    sigma_ = sigma;
    strategy_->reset();
    active_ = false;
  }
  const double sg = sigma_;
  out.direction = sigma_;

  // Slip detection with a latch: engage on slip; release only when the operator has taken the
  // torque away and the wheel has re-adhered.
  if (!active_ && std::abs(out.v_slip) > cfg_.detect_mps) active_ = true;
  if (active_ && std::abs(t_ref) < 1e-6 && std::abs(out.v_slip) < cfg_.release_mps) active_ = false;
  out.active = active_;

  // The strategy's traction frame (header): mirror about the roller speed when braking.
  const double vf = roller_f_.step(out.v_roller, in.dt);
  const double a_r = cfg_.dob.tau_s > 0 ? (out.v_roller - vf) / cfg_.dob.tau_s : 0.0;
  const double a_w = obs.accel_rad_s2 * kw;
  StrategyInput si;
  si.dt = in.dt;
  si.active = active_;
  si.v_wheel = sigma_ > 0 ? out.v_wheel : 2 * out.v_roller - out.v_wheel;
  si.v_roller = out.v_roller;
  si.v_slip = sg * out.v_slip;
  si.a_wheel = sigma_ > 0 ? a_w : 2 * a_r - a_w;  // traction: exactly a_W
  si.torque_est = sg * in.torque_est;
  si.torque_ref = sg * t_ref;
  si.torque_cmd = sg * last_cmd_;
  si.mu_hat = sg * obs.mu_hat;
  const StrategyOutput so = strategy_->step(si);
  out.v_slip_ref = sg * so.v_slip_ref;
  out.v_wheel_ref = sigma_ > 0 ? so.v_wheel_ref : 2 * out.v_roller - so.v_wheel_ref;
  if (sigma_ < 0 && out.v_wheel_ref < 0) out.v_wheel_ref = 0;

  // PI with the dynamic limiter: output confined to [min(0,T*), max(0,T*)]; the integrator is
  // clamped so that kp*e + I stays inside, hence it tracks T* while the PI is not selected.
  const double hi = std::max(0.0, t_ref), lo = std::min(0.0, t_ref);
  const double e = out.v_wheel_ref - out.v_wheel;
  double integ = integ_ + cfg_.ki * e * in.dt;
  const double p = cfg_.kp * e;
  integ = std::clamp(integ, lo - p, hi - p);
  if (!std::isfinite(integ)) integ = 0;
  integ_ = integ;
  // Slip-acceleration feedback (outside the integrator's clamp, so it cannot wind it up): the
  // torque J_m a_slip / k_W that accelerates the wheel against the roller is what exceeds the
  // adhesion, so taking it off follows a sudden drop within the speed estimate's delay instead
  // of waiting for the slip error to build up kp * e (README "Slip-control block").
  const double sf = slip_f_.step(out.v_slip, in.dt);
  const double a_slip = (out.v_slip - sf) / cfg_.accel_tau_s;
  // Only against a runaway: the slip accelerating away (sigma a_slip > 0) while above the
  // reference (sigma e < 0), and only the part beyond accel_band_rel |T*|, so that the search's
  // own slip steps and the encoder's quantisation are not fought.
  const double excess = sg * e < 0 ? sg * cfg_.dob.J_m * a_slip / kw : 0.0;  // [N*m], >= 0 runs away
  const double d = sg * cfg_.accel_fb * std::max(0.0, excess - cfg_.accel_band_rel * std::abs(t_ref));
  out.torque_pi = std::clamp(p + integ_ - (std::isfinite(d) ? d : 0.0), lo, hi);

  // Min selector (in the direction of the reference).
  double cmd = t_ref;
  if (active_) cmd = t_ref >= 0 ? std::min(t_ref, out.torque_pi) : std::max(t_ref, out.torque_pi);
  if (!std::isfinite(cmd)) cmd = 0;
  out.torque_cmd = cmd;
  last_cmd_ = cmd;
  return out;
}

}  // namespace matbench::control
