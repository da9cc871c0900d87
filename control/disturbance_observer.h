#pragma once
// Load-torque disturbance observer of the wheel motor (paper eq. 14, the filtered form of the
// torque balance eq. 13, T^_l = T^_e - beta_m omega - J_m d omega/dt) and the adhesion estimate
// (eq. 12):
//   T^_l(s) = T^_e(s) - omega(s) [beta_m + J_m s / (tau s + 1)]   (eq. 14)
//   mu^     = T^_l Rg_W / (F_N r_W)                               (eq. 12)
// The filtered derivative J_m s/(tau s + 1) omega is realised as J_m (omega - omega_f)/tau with
// omega_f = omega/(tau s + 1), so no pure derivative is taken. The observer uses its own copy of
// the nominal rig parameters (never the plant's true ones).
#include "control/filters.h"
#include "control/params.h"

namespace matbench::control {

struct DisturbanceObserverConfig {
  double J_m = 0.002;        //!< [kg*m^2] nominal wheel-side inertia at the motor shaft
  double beta_m = 0.001;     //!< [N*m*s/rad] nominal viscous friction at the motor shaft
  double tau_s = 0.02;       //!< [s] time constant of the derivative's low-pass
  double r_W = 0.125;        //!< [m] wheel radius
  double Rg_W = 3.75;        //!< [-] wheel gear ratio
  double normal_force_N = 843;  //!< [N] spring load of the test
  static const ParamTable<DisturbanceObserverConfig>& table();
};

struct DisturbanceObserverOutput {
  double load_torque_Nm = 0;   //!< [N*m] T^_l at the motor shaft
  double mu_hat = 0;           //!< [-]
  double accel_rad_s2 = 0;     //!< [rad/s^2] filtered motor acceleration (omega - omega_f)/tau
};

class DisturbanceObserver {
 public:
  explicit DisturbanceObserver(const DisturbanceObserverConfig& cfg = {});
  void reset();
  //! omega_m [rad/s] measured motor speed, torque_est [N*m] drive torque estimate.
  DisturbanceObserverOutput step(double omega_m, double torque_est, double dt);
  const DisturbanceObserverConfig& config() const { return cfg_; }

 private:
  DisturbanceObserverConfig cfg_;
  LowPass omega_f_;
};

}  // namespace matbench::control
