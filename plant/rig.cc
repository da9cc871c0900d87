#include "plant/rig.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <Eigen/Dense>

namespace matbench::plant {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kRpmToRadS = kTwoPi / 60.0;
// Wetness moves continuously, so the blended peak is refreshed only after this much change:
// at most ~1000 refreshes per full wet-dry cycle, and mu_peak is off by far less than 1e-3.
constexpr double kPeakRefreshWetness = 1e-3;

double finite_or_zero(double x) { return std::isfinite(x) ? x : 0.0; }

}  // namespace

const ParamTable<RigConfig>& RigConfig::table() {
  using C = RigConfig;
  static const ParamTable<RigConfig> t({
      {{"r_W", "m", 0.125, 0.01, 2.0, "wheel radius; Table 1: 0.125 m"}, &C::r_W},
      {{"Rg_W", "-", 3.75, 0.1, 100.0,
        "wheel gear ratio motor speed / wheel speed; Table 1: 90/24"},
       &C::Rg_W},
      {{"J_W", "kg*m^2", 0.002, 1e-5, 10.0,
        "wheel-side inertia referred to the motor shaft; Table 1: 0.002"},
       &C::J_W},
      {{"beta_W", "N*m*s/rad", 0.001, 0.0, 1.0,
        "wheel-side viscous friction at the motor shaft; not in Table 1, small bearing loss"},
       &C::beta_W},
      {{"T_rated_W", "N*m", 28.1, 0.1, 1000.0,
        "wheel motor rated torque, the drive's torque limit; Table 1: 28.1"},
       &C::T_rated_W},
      {{"torque_lag_s", "s", 0.0015, 0.0, 0.1,
        "wheel drive torque-loop time constant; 1.5 ms is typical of RFOC (domain.md: 1-2 ms)"},
       &C::torque_lag_s},
      {{"speed_limit_gain_Nms_per_rad", "N*m*s/rad", 1.0, 0.0, 100.0,
        "gain of the wheel drive's torque-mode speed limit (torque = gain x distance below the "
        "band's edge): J_W/gain = 2 ms, with the torque lag a damping of ~0.6; 0 = no limit"},
       &C::speed_limit_gain_Nms_per_rad},
      {{"r_R", "m", 0.25, 0.01, 2.0, "roller radius; Table 1: 0.25 m"}, &C::r_R},
      {{"Rg_R", "-", 192.0 / 26.0, 0.1, 100.0,
        "roller gear ratio motor speed / roller speed; Table 1: 192/26"},
       &C::Rg_R},
      {{"J_R", "kg*m^2", 0.007, 1e-5, 10.0,
        "roller-side inertia referred to the motor shaft; Table 1: 0.007"},
       &C::J_R},
      {{"beta_R", "N*m*s/rad", 0.002, 0.0, 1.0,
        "roller-side viscous friction at the motor shaft; not in Table 1, small bearing loss"},
       &C::beta_R},
      {{"T_rated_R", "N*m", 28.5, 0.1, 1000.0,
        "roller motor rated torque, the drive's torque limit; Table 1: 28.5"},
       &C::T_rated_R},
      {{"roller_kp", "N*m*s/rad", 2.0, 0.0, 1000.0,
        "roller drive speed-PI proportional gain; 2 gives J_R/kp = 3.5 ms, a stiff drive"},
       &C::roller_kp},
      {{"roller_ki", "N*m/rad", 60.0, 0.0, 1e5,
        "roller drive speed-PI integral gain; 60 puts the PI zero at 30 rad/s, well damped"},
       &C::roller_ki},
      {{"roller_accel_rpm_per_s", "rpm/s", 120.0, 1.0, 1e5,
        "roller speed-reference ramp (roller side); 120 reaches 60 rpm in 0.5 s"},
       &C::roller_accel_rpm_per_s},
      {{"normal_force_N", "N", 843.0, 0.0, 20000.0,
        "spring load; Table 1: 843 N (sequences set it per test, 0 lifts the wheel)"},
       &C::normal_force_N},
      {{"tau_wet_s", "s", 2.0, 0.01, 1000.0,
        "wetting time constant while spraying; domain.md: about 2 s"},
       &C::tau_wet_s},
      {{"tau_dry_s", "s", 20.0, 0.01, 10000.0,
        "drying time constant after spraying; domain.md: about 20 s"},
       &C::tau_dry_s},
      {{"encoder_ppr", "pulses/rev", 500.0, 1.0, 1e6,
        "encoder pulses per revolution on both motors (4x by quadrature); Table 1: 500"},
       &C::encoder_ppr},
      {{"speed_window", "periods", 10.0, 1.0, kMaxSpeedWindow,
        "encoder speed-estimate window; 10 periods give 0.31 rad/s resolution at 1 ms"},
       &C::speed_window},
      {{"torque_noise_Nm", "N*m", 0.02, 0.0, 10.0,
        "std of the drive's torque-estimate noise; 0.02 is about 0.1 % of rated torque"},
       &C::torque_noise_Nm},
      {{"substep_s", "s", 50e-6, 1e-6, 1e-2,
        "integration sub-step; 50 us converges (see the plant convergence test)"},
       &C::substep_s},
      {{"integration_tol_mps", "m/s", 1e-4, 0.0, 1e-2,
        "local error bound of the adaptive L-stable step in slip; 0 selects fixed sub-steps of "
        "substep_s (the reference scheme)"},
       &C::integration_tol_mps},
      {{"drivetrain_compliant", "-", 0.0, 0.0, 1.0,
        "drive-train compliance: 0 = rigid wheel side (Table 1's single inertia), 1 = motor "
        "and wheel as two masses on the belt/shaft below; off until shown to matter"},
       &C::drivetrain_compliant},
      {{"drivetrain_motor_share", "-", 0.5, 0.05, 0.95,
        "share of J_W on the motor rotor, the rest on the wheel (both at the motor shaft); "
        "Table 1 gives only the total, 0.5 assumed: a 4 kW motor's rotor and the 0.125 m "
        "wheel referred through (90/24)^2 = 14 are of the same order"},
       &C::drivetrain_motor_share},
      {{"drivetrain_k_Nm_per_rad", "N*m/rad", 2000.0, 1.0, 1e6,
        "belt/shaft torsional stiffness at the motor shaft; not in the paper: an 8M timing belt "
        "on the 24-tooth pulley gives ~9e3, in series with the wheel shaft and couplings 2000 "
        "assumed, which puts the first torsional mode at sqrt(k (1/J_m + 1/J_L)) / 2 pi = "
        "318 Hz with share 0.5"},
       &C::drivetrain_k_Nm_per_rad},
      {{"drivetrain_c_Nms_per_rad", "N*m*s/rad", 0.05, 0.0, 100.0,
        "belt/shaft damping at the motor shaft; 0.05 gives a damping ratio c / (2 sqrt(k J_m "
        "J_L / J_W)) = 0.025 with the defaults, typical of rubber belt drives (0.02-0.05)"},
       &C::drivetrain_c_Nms_per_rad},
  });
  return t;
}

void RigConfig::validate() const {
  table().validate(*this, "rig.");
  if (drivetrain_compliant != 0.0 && drivetrain_compliant != 1.0)
    throw ParamError("rig.drivetrain_compliant",
                     "rig.drivetrain_compliant = " + format_number(drivetrain_compliant) +
                         " must be 0 (rigid) or 1 (two-mass)");
}

RollerRig::RollerRig(const RigConfig& config, std::uint64_t seed)
    : cfg_(config),
      dry_(std::make_shared<const AdhesionCurve>()),
      wet_(std::make_shared<const AdhesionCurve>(AdhesionSpec{profiles::wet()})),
      seed_(seed) {
  cfg_.validate();
  normal_force_ = cfg_.normal_force_N;
  reset();
}

void RollerRig::reset() {
  omega_W_ = omega_R_ = 0;
  T_W_ = T_R_ = I_R_ = 0;
  ref_rpm_ = 0;
  s_ = 0;
  theta_W_ = theta_R_ = 0;
  omega_L_ = phi_ = 0;
  rng_.seed(seed_);
  unit_normal_.reset();
  last_speed_W_ = last_speed_R_ = 0;
  restart_encoder_history();
  peak_valid_ = false;
  cache_valid_ = false;
  h_next_ = 0;
}

void RollerRig::set_integration(double integration_tol_mps, double substep_s) {
  RigConfig c = cfg_;
  c.integration_tol_mps = integration_tol_mps;
  c.substep_s = substep_s;
  c.validate();
  cfg_ = c;
  cached_h_ = -1;  // the fixed scheme's sub-step constants
  h_next_ = 0;
  cache_valid_ = false;
}

void RollerRig::set_dry_curve(const AdhesionCurve& c) { set_dry_curve(std::make_shared<const AdhesionCurve>(c)); }
void RollerRig::set_wet_curve(const AdhesionCurve& c) { set_wet_curve(std::make_shared<const AdhesionCurve>(c)); }

void RollerRig::set_dry_curve(std::shared_ptr<const AdhesionCurve> c) {
  if (!c) return;
  dry_ = std::move(c);
  peak_valid_ = false;
  cache_valid_ = false;
}

void RollerRig::set_wet_curve(std::shared_ptr<const AdhesionCurve> c) {
  if (!c) return;
  wet_ = std::move(c);
  peak_valid_ = false;
  cache_valid_ = false;
}

void RollerRig::set_normal_force(double newtons) {
  // Called from a running sequence: no throw. A non-finite value is ignored, the rest is held
  // inside the schema's limits.
  if (!std::isfinite(newtons)) return;
  const ParamSpec& spec = RigConfig::table().find("normal_force_N")->spec;
  normal_force_ = std::clamp(newtons, spec.min, spec.max);
  peak_valid_ = false;
}

void RollerRig::set_rolling(double roller_rpm) {
  roller_rpm = finite_or_zero(roller_rpm);
  const double kW = cfg_.r_W / cfg_.Rg_W, kR = cfg_.r_R / cfg_.Rg_R;
  omega_R_ = roller_rpm * kRpmToRadS * cfg_.Rg_R;
  omega_W_ = omega_R_ * kR / kW;  // same surface speed: zero slip, hence zero adhesion force
  omega_L_ = omega_W_;           // two-mass model: both masses at that speed, shaft untwisted
  phi_ = 0;
  ref_rpm_ = roller_rpm;
  // With e = 0 the PI output is its integrator; preload it with the viscous torque that holds
  // this speed, so the roller neither sags nor kicks when the loop starts.
  I_R_ = std::clamp(cfg_.beta_R * omega_R_, -cfg_.T_rated_R, cfg_.T_rated_R);
  T_R_ = I_R_;
  last_speed_W_ = omega_W_;
  last_speed_R_ = omega_R_;
  restart_encoder_history();
}

double RollerRig::speed_limited(const RigInputs& in, double T_cmd) {
  // The drive's torque-mode speed limit: a proportional speed loop that takes over only at the
  // band's edges (ODrive's torque-mode velocity limit; CiA 402 max motor speed 0x6080).
  const double g = cfg_.speed_limit_gain_Nms_per_rad;
  if (!(g > 0.0)) return T_cmd;
  double T = T_cmd;
  if (std::isfinite(in.wheel_speed_max_rad_s)) T = std::min(T, g * (in.wheel_speed_max_rad_s - omega_W_));
  if (std::isfinite(in.wheel_speed_min_rad_s)) T = std::max(T, g * (in.wheel_speed_min_rad_s - omega_W_));
  if (T != T_cmd) speed_limit_active_ = true;
  return std::clamp(T, -cfg_.T_rated_W, cfg_.T_rated_W);
}

void RollerRig::update_substep_constants(double h) {
  if (h == cached_h_) return;
  cached_h_ = h;
  if (cfg_.torque_lag_s > 0) {
    const double x = h / cfg_.torque_lag_s;
    lag_decay_ = std::exp(-x);
    // Over a sub-step T(t) = T_cmd + (T0 - T_cmd) e^{-t/tau}; its mean is
    // T_cmd + (T0 - T_cmd) (tau/h)(1 - e^{-h/tau}), which is what the speed equation integrates.
    lag_mean_ = -std::expm1(-x) / x;
  } else {
    lag_decay_ = 0;
    lag_mean_ = 0;
  }
  wet_decay_ = std::exp(-h / cfg_.tau_wet_s);
  dry_decay_ = std::exp(-h / cfg_.tau_dry_s);
}

std::pair<double, double> RollerRig::blended_mu(double v_slip) const {
  // Exactly dry or exactly wet skips the other curve's exponentials (half the cost).
  if (s_ <= 0.0) return dry_->mu_and_slope(v_slip);
  if (s_ >= 1.0) return wet_->mu_and_slope(v_slip);
  const auto [md, sd] = dry_->mu_and_slope(v_slip);
  const auto [mw, sw] = wet_->mu_and_slope(v_slip);
  return {(1.0 - s_) * md + s_ * mw, (1.0 - s_) * sd + s_ * sw};
}

std::pair<double, double> RollerRig::blended_mu_cached(double v_slip, double s) const {
  if (!cache_valid_ || v_slip != cache_v_) {
    const auto [md, sd] = dry_->mu_and_slope(v_slip);
    cache_md_ = md;
    cache_sd_ = sd;
    // Wet curve only once the contact has seen water (a dry run never pays for it).
    if (s > 0.0) {
      const auto [mw, sw] = wet_->mu_and_slope(v_slip);
      cache_mw_ = mw;
      cache_sw_ = sw;
    } else {
      cache_mw_ = cache_sw_ = std::numeric_limits<double>::quiet_NaN();
    }
    cache_v_ = v_slip;
    cache_valid_ = true;
  } else if (s > 0.0 && std::isnan(cache_mw_)) {
    const auto [mw, sw] = wet_->mu_and_slope(v_slip);
    cache_mw_ = mw;
    cache_sw_ = sw;
  }
  if (s <= 0.0) return {cache_md_, cache_sd_};
  if (s >= 1.0) return {cache_mw_, cache_sw_};
  return {(1.0 - s) * cache_md_ + s * cache_mw_, (1.0 - s) * cache_sd_ + s * cache_sw_};
}

void RollerRig::step(const RigInputs& in, double dt) {
  if (!(dt > 0.0) || !std::isfinite(dt)) return;
  speed_limit_active_ = false;
  if (cfg_.compliant())
    step_compliant(in, dt);
  else if (cfg_.integration_tol_mps > 0.0)
    step_adaptive(in, dt);
  else
    step_fixed(in, dt);
}

void RollerRig::finish_roller_step(bool roller, double ref_rpm, double ref_to_motor, double omega_R_start,
                                   double u, double T_R_max, double T_R, double h) {
  if (roller) {
    ref_rpm_ = ref_rpm;
    const double e = ref_rpm * ref_to_motor - 0.5 * (omega_R_start + omega_R_);
    const bool winding_up = (u > T_R_max && e > 0.0) || (u < -T_R_max && e < 0.0);
    if (!winding_up) I_R_ = std::clamp(I_R_ + cfg_.roller_ki * e * h, -T_R_max, T_R_max);
    T_R_ = T_R;
  } else {
    ref_rpm_ = omega_R_ / ref_to_motor;
    I_R_ = 0.0;
    T_R_ = 0.0;
  }
}

void RollerRig::step_adaptive(const RigInputs& in, double dt) {
  const double kW = cfg_.r_W / cfg_.Rg_W;  // [m/rad] wheel surface speed per motor rad/s
  const double kR = cfg_.r_R / cfg_.Rg_R;
  const double F = normal_force_;
  const double T_cmd = in.wheel_enabled
                           ? std::clamp(finite_or_zero(in.wheel_torque_cmd_Nm), -cfg_.T_rated_W,
                                        cfg_.T_rated_W)
                           : 0.0;
  const double rpm_cmd = finite_or_zero(in.roller_speed_rpm);
  const double ref_to_motor = kRpmToRadS * cfg_.Rg_R;
  const double TmaxR = cfg_.T_rated_R;
  const double inv_JW = 1.0 / cfg_.J_W, inv_JR = 1.0 / cfg_.J_R;
  const double bW = cfg_.beta_W * inv_JW, bR = cfg_.beta_R * inv_JR;
  const double pW = F * kW * inv_JW, pR = F * kR * inv_JR;
  const double tol = cfg_.integration_tol_mps;
  constexpr double kGamma = 1.0 + 0.70710678118654752;  // ROS2's L-stable gamma
  constexpr double kMinStep = 1e-6;                       // [s]
  constexpr int kMaxSteps = 4000;                          // per period: bounded work

  // Wetness over the whole period, exact for a held spray state; the midpoint value is used
  // inside the period.
  if (dt != cached_dt_) {
    cached_dt_ = dt;
    wet_half_ = std::exp(-0.5 * dt / cfg_.tau_wet_s);
    dry_half_ = std::exp(-0.5 * dt / cfg_.tau_dry_s);
  }
  const double s_target = in.spray_on ? 1.0 : 0.0;
  const double half = in.spray_on ? wet_half_ : dry_half_;
  const double s_mid = s_target + (s_ - s_target) * half;
  const double s_end = s_target + (s_ - s_target) * half * half;

  double t = 0.0;
  double h = h_next_ > 0.0 ? h_next_ : dt;
  for (int steps = 0; t < dt; ++steps) {
    const double left = dt - t;
    // Bounded work per period: past kMaxSteps attempts every step is accepted, at least 1/256 of
    // what is left of the period, so the period always completes (within 4000 + 1600 steps).
    const bool out_of_budget = steps >= kMaxSteps;
    if (out_of_budget) h = std::max(h, std::max(kMinStep, left / 256.0));
    // Land exactly on the period's end without a sliver of a last step.
    if (h >= left) {
      h = left;
    } else if (h > 0.5 * left) {
      h = 0.5 * left;
    }
    // Torque lag over this step: exact for the held command.
    double Tw_mean = 0.0, Tw_end = 0.0;
    if (in.wheel_enabled) {
      const double Tc = speed_limited(in, T_cmd);
      const double dT0 = T_W_ - Tc;
      if (cfg_.torque_lag_s > 0) {
        // Most periods take one whole-period step: cache the lag factors for that length.
        if (h != lag_h_) {
          lag_h_ = h;
          lag_x_ = h / cfg_.torque_lag_s;
          lag_em1_ = std::expm1(-lag_x_);
        }
        const double x = lag_x_, em1 = lag_em1_;
        Tw_mean = Tc - dT0 * em1 / x;
        Tw_end = Tc + dT0 * (1.0 + em1);
      } else {
        Tw_mean = Tw_end = Tc;
      }
    }
    // Roller speed PI at the step start (reference ramped to the step start).
    double ref = ref_rpm_, T_R = 0.0, dTR_domega = 0.0, u = 0.0;
    const bool roller = in.roller_enabled;
    if (roller) {
      const double dref_max = cfg_.roller_accel_rpm_per_s * h;
      ref += std::clamp(rpm_cmd - ref, -dref_max, dref_max);
      u = cfg_.roller_kp * (ref * ref_to_motor - omega_R_) + I_R_;
    }
    auto roller_torque = [&](double wR) {
      if (!roller) return 0.0;
      return std::clamp(cfg_.roller_kp * (ref * ref_to_motor - wR) + I_R_, -TmaxR, TmaxR);
    };
    if (roller) {
      T_R = std::clamp(u, -TmaxR, TmaxR);
      if (u < TmaxR && u > -TmaxR) dTR_domega = -cfg_.roller_kp;
    }
    // Stage 1 at the step start.
    const double v0 = kW * omega_W_ - kR * omega_R_;
    const auto [mu0, slope0] = blended_mu_cached(v0, s_mid);
    const double f1W = Tw_mean * inv_JW - bW * omega_W_ - mu0 * pW;
    const double f1R = T_R * inv_JR - bR * omega_R_ + mu0 * pR;
    // M = I - gamma h A.
    const double gh = kGamma * h;
    double m11 = 0, m12 = 0, m21 = 0, m22 = 0, det = 0;
    auto build = [&](double slope) {
      m11 = 1.0 + gh * (bW + slope * pW * kW);
      m12 = -gh * slope * pW * kR;
      m21 = -gh * slope * pR * kW;
      m22 = 1.0 + gh * (bR - dTR_domega * inv_JR + slope * pR * kR);
      det = m11 * m22 - m12 * m21;
    };
    build(slope0);
    if (det < 0.5) {
      if (h > kMinStep && !out_of_budget) {
        // The falling flank's growth rate is comparable to 1 / (gamma h): too long a step.
        h = std::max(kMinStep, 0.25 * h);
        continue;
      }
      // Even the shortest step is too long for this flank (an extreme curve or load): as the
      // fixed scheme does, take the unstable part explicitly (slope clipped at 0, det >= 1).
      build(std::max(slope0, 0.0));
    }
    const double idet = 1.0 / det;
    const double k1W = h * idet * (m22 * f1W - m12 * f1R);
    const double k1R = h * idet * (m11 * f1R - m21 * f1W);
    // Stage 2 at x0 + k1.
    const double wW1 = omega_W_ + k1W, wR1 = omega_R_ + k1R;
    const double mu1 = blended_mu_cached(kW * wW1 - kR * wR1, s_mid).first;
    const double f2W = Tw_mean * inv_JW - bW * wW1 - mu1 * pW;
    const double f2R = roller_torque(wR1) * inv_JR - bR * wR1 + mu1 * pR;
    const double r2W = h * f2W - 2.0 * k1W, r2R = h * f2R - 2.0 * k1R;
    const double k2W = idet * (m22 * r2W - m12 * r2R);
    const double k2R = idet * (m11 * r2R - m21 * r2W);
    // Error of the embedded first-order solution, in slip and roller surface speed.
    const double eW = 0.5 * (k1W + k2W), eR = 0.5 * (k1R + k2R);
    const double err = std::max(std::abs(kW * eW - kR * eR), std::abs(kR * eR));
    const bool accept = !(err > tol) || h <= kMinStep || out_of_budget;
    const double grow = err > 0.0 ? 0.9 * std::sqrt(tol / err) : 4.0;
    const double h_new = std::max(kMinStep, h * std::clamp(std::isfinite(grow) ? grow : 0.2, 0.2, 4.0));
    if (!accept) {
      h = h_new;
      continue;
    }
    const double dW = 1.5 * k1W + 0.5 * k2W, dR = 1.5 * k1R + 0.5 * k2R;
    theta_W_ += h * (omega_W_ + 0.5 * dW);
    theta_R_ += h * (omega_R_ + 0.5 * dR);
    const double wR_start = omega_R_;
    omega_W_ += dW;
    omega_R_ += dR;
    T_W_ = in.wheel_enabled ? Tw_end : 0.0;
    finish_roller_step(roller, ref, ref_to_motor, wR_start, u, TmaxR, T_R, h);
    t += h;
    // Carry the suggestion to the next period, except the shortening forced by its end.
    h_next_ = std::min(h_new, dt);
    h = h_new;
  }
  if (!in.wheel_enabled) T_W_ = 0.0;
  s_ = s_end;
}

void RollerRig::step_compliant(const RigInputs& in, double dt) {
  // State x = (omega_W motor, omega_L wheel, phi twist, omega_R roller), equations in rig.h.
  // Adaptive: ROS2 as step_adaptive, with the motor's surface speed in the error as well.
  // Fixed: n = ceil(dt / substep_s) linearly implicit Euler steps (I - h A) dx = h f(x0).
  using Vec4 = Eigen::Vector4d;
  using Mat4 = Eigen::Matrix4d;
  const bool adaptive = cfg_.integration_tol_mps > 0.0;
  const double kW = cfg_.r_W / cfg_.Rg_W, kR = cfg_.r_R / cfg_.Rg_R;
  const double F = normal_force_;
  const double T_cmd = in.wheel_enabled
                           ? std::clamp(finite_or_zero(in.wheel_torque_cmd_Nm), -cfg_.T_rated_W,
                                        cfg_.T_rated_W)
                           : 0.0;
  const double rpm_cmd = finite_or_zero(in.roller_speed_rpm);
  const double ref_to_motor = kRpmToRadS * cfg_.Rg_R;
  const double TmaxR = cfg_.T_rated_R;
  const double Jm = cfg_.drivetrain_motor_share * cfg_.J_W;
  const double JL = (1.0 - cfg_.drivetrain_motor_share) * cfg_.J_W;
  const double ks = cfg_.drivetrain_k_Nm_per_rad, cs = cfg_.drivetrain_c_Nms_per_rad;
  const double tol = cfg_.integration_tol_mps;
  constexpr double kGammaRos2 = 1.0 + 0.70710678118654752;
  constexpr double kMinStep = 1e-6;  // [s]
  constexpr int kMaxSteps = 4000;    // per period (adaptive): bounded work
  const double gamma = adaptive ? kGammaRos2 : 1.0;
  const int n_fixed = std::max(1, static_cast<int>(std::ceil(dt / cfg_.substep_s - 1e-9)));

  // Wetness: exact over the period for a held spray state, its midpoint value inside it.
  if (dt != cached_dt_) {
    cached_dt_ = dt;
    wet_half_ = std::exp(-0.5 * dt / cfg_.tau_wet_s);
    dry_half_ = std::exp(-0.5 * dt / cfg_.tau_dry_s);
  }
  const double s_target = in.spray_on ? 1.0 : 0.0;
  const double half = in.spray_on ? wet_half_ : dry_half_;
  const double s_mid = s_target + (s_ - s_target) * half;
  const double s_end = s_target + (s_ - s_target) * half * half;

  // f(x) for a held motor torque Tw and roller torque T_R, at adhesion mu.
  auto rhs = [&](const Vec4& x, double Tw, double T_R, double mu) {
    const double shaft = ks * x[2] + cs * (x[0] - x[1]);
    return Vec4((Tw - cfg_.beta_W * x[0] - shaft) / Jm, (shaft - mu * F * kW) / JL, x[0] - x[1],
                (T_R - cfg_.beta_R * x[3] + mu * F * kR) / cfg_.J_R);
  };
  // M = I - gamma h A, A = df/dx with mu linearised (slope [s/m]) and the roller P term.
  auto iteration_matrix = [&](double slope, double dTR_domega, double h) {
    Mat4 A;
    A << -(cfg_.beta_W + cs) / Jm, cs / Jm, -ks / Jm, 0.0,                          //
        cs / JL, -(cs + slope * F * kW * kW) / JL, ks / JL, slope * F * kW * kR / JL,  //
        1.0, -1.0, 0.0, 0.0,                                                          //
        0.0, slope * F * kR * kW / cfg_.J_R, 0.0,
        (dTR_domega - cfg_.beta_R - slope * F * kR * kR) / cfg_.J_R;
    return Mat4(Mat4::Identity() - gamma * h * A);
  };

  double t = 0.0;
  double h = adaptive ? (h_next_ > 0.0 ? h_next_ : dt) : dt / n_fixed;
  for (int steps = 0; t < dt; ++steps) {
    const double left = dt - t;
    const bool out_of_budget = adaptive && steps >= kMaxSteps;
    if (out_of_budget) h = std::max(h, std::max(kMinStep, left / 256.0));
    if (h >= left || (!adaptive && steps == n_fixed - 1)) {
      h = left;
    } else if (adaptive && h > 0.5 * left) {
      h = 0.5 * left;
    }
    // Torque lag over this step: exact for the held command.
    double Tw_mean = 0.0, Tw_end = 0.0;
    if (in.wheel_enabled) {
      const double Tc = speed_limited(in, T_cmd);
      const double dT0 = T_W_ - Tc;
      if (cfg_.torque_lag_s > 0) {
        const double x = h / cfg_.torque_lag_s, em1 = std::expm1(-x);
        Tw_mean = Tc - dT0 * em1 / x;
        Tw_end = Tc + dT0 * (1.0 + em1);
      } else {
        Tw_mean = Tw_end = Tc;
      }
    }
    // Roller speed PI at the step start (reference ramped to the step start).
    double ref = ref_rpm_, T_R = 0.0, dTR_domega = 0.0, u = 0.0;
    const bool roller = in.roller_enabled;
    if (roller) {
      const double dref_max = cfg_.roller_accel_rpm_per_s * h;
      ref += std::clamp(rpm_cmd - ref, -dref_max, dref_max);
      u = cfg_.roller_kp * (ref * ref_to_motor - omega_R_) + I_R_;
      T_R = std::clamp(u, -TmaxR, TmaxR);
      if (u < TmaxR && u > -TmaxR) dTR_domega = -cfg_.roller_kp;
    }
    auto roller_torque = [&](double wR) {
      if (!roller) return 0.0;
      return std::clamp(cfg_.roller_kp * (ref * ref_to_motor - wR) + I_R_, -TmaxR, TmaxR);
    };
    const Vec4 x0(omega_W_, omega_L_, phi_, omega_R_);
    const auto [mu0, slope0] = blended_mu_cached(kW * x0[1] - kR * x0[3], s_mid);
    const Vec4 f0 = rhs(x0, Tw_mean, T_R, mu0);
    Eigen::PartialPivLU<Mat4> lu(iteration_matrix(slope0, dTR_domega, h));
    if (lu.determinant() < 0.5) {
      if (adaptive && h > kMinStep && !out_of_budget) {
        h = std::max(kMinStep, 0.25 * h);  // the falling flank grows too fast for this step
        continue;
      }
      // As the rigid schemes: take the unstable flank explicitly (slope clipped at 0; the rest
      // of A is passive, so det(M) >= 1).
      lu.compute(iteration_matrix(std::max(slope0, 0.0), dTR_domega, h));
    }
    const Vec4 k1 = lu.solve(h * f0);
    Vec4 dx = k1;
    double h_new = h;
    if (adaptive) {
      const Vec4 x1 = x0 + k1;
      const double mu1 = blended_mu_cached(kW * x1[1] - kR * x1[3], s_mid).first;
      const Vec4 k2 = lu.solve(h * rhs(x1, Tw_mean, roller_torque(x1[3]), mu1) - 2.0 * k1);
      const Vec4 e = 0.5 * (k1 + k2);
      const double err = std::max({std::abs(kW * e[1] - kR * e[3]), std::abs(kR * e[3]),
                                   std::abs(kW * e[0])});
      const bool accept = !(err > tol) || h <= kMinStep || out_of_budget;
      const double grow = err > 0.0 ? 0.9 * std::sqrt(tol / err) : 4.0;
      h_new = std::max(kMinStep, h * std::clamp(std::isfinite(grow) ? grow : 0.2, 0.2, 4.0));
      if (!accept) {
        h = h_new;
        continue;
      }
      dx = 1.5 * k1 + 0.5 * k2;
    }
    theta_W_ += h * (omega_W_ + 0.5 * dx[0]);
    theta_R_ += h * (omega_R_ + 0.5 * dx[3]);
    const double wR_start = omega_R_;
    omega_W_ += dx[0];
    omega_L_ += dx[1];
    phi_ += dx[2];
    omega_R_ += dx[3];
    T_W_ = in.wheel_enabled ? Tw_end : 0.0;
    finish_roller_step(roller, ref, ref_to_motor, wR_start, u, TmaxR, T_R, h);
    t += h;
    if (adaptive) {
      h_next_ = std::min(h_new, dt);
      h = h_new;
    }
  }
  if (!in.wheel_enabled) T_W_ = 0.0;
  s_ = s_end;
}

void RollerRig::step_fixed(const RigInputs& in, double dt) {
  // The small margin keeps dt = 1 ms, substep = 50 us at 20 sub-steps despite rounding.
  const int n = std::max(1, static_cast<int>(std::ceil(dt / cfg_.substep_s - 1e-9)));
  const double h = dt / n;
  update_substep_constants(h);

  const double kW = cfg_.r_W / cfg_.Rg_W;  // [m/rad] wheel surface speed per motor rad/s
  const double kR = cfg_.r_R / cfg_.Rg_R;
  const double F = normal_force_;
  const double T_cmd = in.wheel_enabled
                           ? std::clamp(finite_or_zero(in.wheel_torque_cmd_Nm), -cfg_.T_rated_W,
                                        cfg_.T_rated_W)
                           : 0.0;
  const double rpm_cmd = finite_or_zero(in.roller_speed_rpm);
  const double ref_to_motor = kRpmToRadS * cfg_.Rg_R;  // roller rpm -> roller motor rad/s
  const double dref_max = cfg_.roller_accel_rpm_per_s * h;
  const double s_target = in.spray_on ? 1.0 : 0.0;
  const double s_decay = in.spray_on ? wet_decay_ : dry_decay_;
  const double TmaxR = cfg_.T_rated_R;
  // Per-step constants of the speed equations, so a sub-step costs one division.
  const double inv_JW = 1.0 / cfg_.J_W, inv_JR = 1.0 / cfg_.J_R;
  const double bW = cfg_.beta_W * inv_JW, bR = cfg_.beta_R * inv_JR;  // [1/s]
  const double pW = F * kW * inv_JW, pR = F * kR * inv_JR;  // [rad/s^2] per unit mu
  const double hbW = h * bW, hbR = h * bR;
  const double hpWkW = h * pW * kW, hpWkR = h * pW * kR, hpRkW = h * pR * kW, hpRkR = h * pR * kR;

  for (int i = 0; i < n; ++i) {
    // Wheel torque loop: exact first-order lag of a held command. A disabled power stage
    // produces no torque at once.
    double Tw_mean = 0.0;
    if (in.wheel_enabled) {
      const double Tc = speed_limited(in, T_cmd);
      const double dT0 = T_W_ - Tc;
      Tw_mean = Tc + dT0 * lag_mean_;
      T_W_ = Tc + dT0 * lag_decay_;
    } else {
      T_W_ = 0.0;
    }

    // Roller drive speed PI at the sub-step start.
    double T_R = 0.0, dTR_domega = 0.0, e = 0.0, u = 0.0;
    if (in.roller_enabled) {
      ref_rpm_ += std::clamp(rpm_cmd - ref_rpm_, -dref_max, dref_max);
      e = ref_rpm_ * ref_to_motor - omega_R_;
      u = cfg_.roller_kp * e + I_R_;
      if (u > TmaxR) {
        T_R = TmaxR;
      } else if (u < -TmaxR) {
        T_R = -TmaxR;
      } else {
        T_R = u;
        dTR_domega = -cfg_.roller_kp;  // the P term is stiff for large kp: treat it implicitly
      }
    } else {
      // Drive off: the reference follows the shaft and the integrator is cleared, so switching
      // the loop on later ramps from the present speed without a kick.
      ref_rpm_ = omega_R_ / ref_to_motor;
      I_R_ = 0.0;
    }

    // Linearly implicit (Rosenbrock-Euler) step of the two shaft speeds:
    //   (I - h A) dx = h f(x0),  A = df/dx at the sub-step start (mu linearised there).
    const double v = kW * omega_W_ - kR * omega_R_;
    const auto [mu, slope] = blended_mu(v);
    const double f1 = Tw_mean * inv_JW - bW * omega_W_ - mu * pW;
    const double f2 = T_R * inv_JR - bR * omega_R_ + mu * pR;
    auto solve = [&](double m, double& dW, double& dR) {
      // h A = h [[-bW - m pW kW, m pW kR], [m pR kW, -bR + dT_R/dw_R / J_R - m pR kR]]
      const double m11 = 1.0 + hbW + m * hpWkW, m12 = -m * hpWkR;
      const double m21 = -m * hpRkW, m22 = 1.0 + hbR - h * dTR_domega * inv_JR + m * hpRkR;
      const double det = m11 * m22 - m12 * m21;
      const double k = h / det;
      dW = k * (m22 * f1 - m12 * f2);
      dR = k * (m11 * f2 - m21 * f1);
      return det;
    };
    double dW = 0.0, dR = 0.0;
    if (solve(slope, dW, dR) < 0.5) {
      // A steep falling flank (h * growth rate near 1) would make I - hA near-singular. With the
      // slope clipped at 0 the determinant is >= 1 + h (tr of the damping) >= 1, so the step is
      // always bounded; the unstable flank is then integrated explicitly, which is accurate
      // exactly when the growth rate is slow compared to 1/h.
      solve(std::max(slope, 0.0), dW, dR);
    }
    theta_W_ += h * (omega_W_ + 0.5 * dW);  // trapezoidal: the speed is linear over the sub-step
    theta_R_ += h * (omega_R_ + 0.5 * dR);
    omega_W_ += dW;
    omega_R_ += dR;

    if (in.roller_enabled) {
      // Clamping anti-windup: stop integrating while the output is saturated and the error
      // would drive it further into saturation.
      const bool winding_up = (u > TmaxR && e > 0.0) || (u < -TmaxR && e < 0.0);
      if (!winding_up) I_R_ = std::clamp(I_R_ + cfg_.roller_ki * e * h, -TmaxR, TmaxR);
    }
    T_R_ = T_R;

    s_ = s_target + (s_ - s_target) * s_decay;  // exact for a held spray state
  }
}

std::int64_t RollerRig::wheel_counts_now() const {
  return static_cast<std::int64_t>(std::floor(theta_W_ * (4.0 * cfg_.encoder_ppr / kTwoPi)));
}

std::int64_t RollerRig::roller_counts_now() const {
  return static_cast<std::int64_t>(std::floor(theta_R_ * (4.0 * cfg_.encoder_ppr / kTwoPi)));
}

void RollerRig::restart_encoder_history() {
  hist_W_[0] = wheel_counts_now();
  hist_R_[0] = roller_counts_now();
  hist_T_[0] = sample_time_;
  hist_next_ = 1;
  hist_count_ = 1;
}

RigSensors RollerRig::sample(double dt) {
  RigSensors out;
  out.wheel_counts = wheel_counts_now();
  out.roller_counts = roller_counts_now();
  if (dt > 0.0 && std::isfinite(dt)) {
    constexpr int kCap = kMaxSpeedWindow + 1;
    // Window length = the sum of the actual periods (the real-time runner passes measured,
    // uneven periods), not N times the current one.
    sample_time_ += dt;
    hist_W_[hist_next_] = out.wheel_counts;
    hist_R_[hist_next_] = out.roller_counts;
    hist_T_[hist_next_] = sample_time_;
    hist_next_ = (hist_next_ + 1) % kCap;
    hist_count_ = std::min(hist_count_ + 1, kCap);
    const int N = std::clamp(static_cast<int>(std::lround(cfg_.speed_window)), 1, kMaxSpeedWindow);
    const int m = std::min(N, hist_count_ - 1);  // periods actually available
    const int old = (hist_next_ - 1 - m + 2 * kCap) % kCap;
    const double rad_per_count = kTwoPi / (4.0 * cfg_.encoder_ppr);
    const double window = m > 0 ? sample_time_ - hist_T_[old] : dt;
    last_speed_W_ = static_cast<double>(out.wheel_counts - hist_W_[old]) * rad_per_count / window;
    last_speed_R_ = static_cast<double>(out.roller_counts - hist_R_[old]) * rad_per_count / window;
  }
  out.wheel_speed_rad_s = last_speed_W_;
  out.roller_speed_rad_s = last_speed_R_;
  out.wheel_torque_est_Nm = T_W_ + cfg_.torque_noise_Nm * unit_normal_(rng_);
  out.speed_limit_active = speed_limit_active_;
  return out;
}

RigTruth RollerRig::truth() const {
  RigTruth t;
  const double kW = cfg_.r_W / cfg_.Rg_W, kR = cfg_.r_R / cfg_.Rg_R;
  t.omega_W = omega_W_;
  t.omega_R = omega_R_;
  t.omega_wheel = cfg_.compliant() ? omega_L_ : omega_W_;
  t.v_W = kW * t.omega_wheel;
  t.v_R = kR * omega_R_;
  t.v_slip = t.v_W - t.v_R;
  t.torque_W = T_W_;
  t.torque_R = T_R_;
  t.mu = cfg_.integration_tol_mps > 0.0 || cfg_.compliant() ? blended_mu_cached(t.v_slip, s_).first
                                        : blended_mu(t.v_slip).first;
  t.wetness = s_;
  if (cfg_.compliant()) {
    t.shaft_twist = phi_;
    t.shaft_torque = cfg_.drivetrain_k_Nm_per_rad * phi_ + cfg_.drivetrain_c_Nms_per_rad * (omega_W_ - omega_L_);
  }
  if (!peak_valid_ || std::abs(s_ - peak_s_) > kPeakRefreshWetness) {
    peak_cache_ = blended_peak(*dry_, *wet_, s_);
    peak_s_ = s_;
    peak_valid_ = true;
  }
  t.mu_peak = peak_cache_.mu;
  t.v_peak = peak_cache_.v_slip;
  return t;
}

}  // namespace matbench::plant
