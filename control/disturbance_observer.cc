#include "control/disturbance_observer.h"

#include <stdexcept>

namespace matbench::control {

const ParamTable<DisturbanceObserverConfig>& DisturbanceObserverConfig::table() {
  using C = DisturbanceObserverConfig;
  static const ParamTable<C> t({
      {{"dob_J_m", "kg*m^2", 0.002, 1e-5, 1.0, "nominal wheel-side inertia at the motor (Table 1)"},
       &C::J_m},
      {{"dob_beta_m", "N*m*s/rad", 0.001, 0.0, 1.0, "nominal wheel-side viscous friction"},
       &C::beta_m},
      {{"dob_tau_s", "s", 0.02, 1e-4, 1.0,
        "low-pass of the observer's derivative (eq. 14): 20 ms rejects encoder quantisation"},
       &C::tau_s},
  });
  return t;
}

DisturbanceObserver::DisturbanceObserver(const DisturbanceObserverConfig& cfg)
    : cfg_(cfg), omega_f_(cfg.tau_s) {
  DisturbanceObserverConfig::table().validate(cfg_);
  if (!(cfg_.r_W > 0) || !(cfg_.Rg_W > 0) || !(cfg_.normal_force_N > 0)) {
    throw std::invalid_argument("disturbance observer: r_W, Rg_W and normal_force_N must be > 0");
  }
}

void DisturbanceObserver::reset() { omega_f_.reset(); }

DisturbanceObserverOutput DisturbanceObserver::step(double omega_m, double torque_est, double dt) {
  const double wf = omega_f_.step(omega_m, dt);
  DisturbanceObserverOutput out;
  out.accel_rad_s2 = (omega_m - wf) / cfg_.tau_s;
  out.load_torque_Nm = torque_est - cfg_.beta_m * omega_m - cfg_.J_m * out.accel_rad_s2;
  out.mu_hat = out.load_torque_Nm * cfg_.Rg_W / (cfg_.normal_force_N * cfg_.r_W);
  return out;
}

}  // namespace matbench::control
