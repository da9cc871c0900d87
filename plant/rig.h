#pragma once
// Simulated scaled roller rig (paper section II, Table 1; domain.md sections 1-2).
//
// States (all referred to the motor shafts):
//   omega_W [rad/s]  wheel motor speed      omega_R [rad/s]  roller motor speed
//   T_W     [N*m]    wheel motor torque (output of the drive's torque loop)
//   I_R     [N*m]    roller speed-PI integrator state
//   s       [-]      wetness in [0, 1]
// Equations:
//   v_W = omega_W r_W / Rg_W,  v_R = omega_R r_R / Rg_R,  v_slip = v_W - v_R
//   J_W d(omega_W)/dt = T_W - beta_W omega_W - mu(v_slip) F_N r_W / Rg_W
//   J_R d(omega_R)/dt = T_R - beta_R omega_R + mu(v_slip) F_N r_R / Rg_R
//   tau_T dT_W/dt     = sat(T_cmd, +-T_rated_W) - T_W            (RFOC torque loop, first-order lag)
//   with the drive's torque-mode speed band [w_min, w_max] (RigInputs; none by default):
//   T_cmd <- sat(clamp(T_cmd, g (w_min - omega_W), g (w_max - omega_W)), +-T_rated_W),
//   g = speed_limit_gain_Nms_per_rad, taken at each (sub-)step start
//   T_R = sat(Kp_R e + I_R, +-T_rated_R),  dI_R/dt = Ki_R e (clamped), e = omega_R_ref - omega_R,
//         omega_R_ref slewed at roller_accel_rpm_per_s toward the commanded roller rpm
//   ds/dt = (target - s) / tau,  target = 1, tau = tau_wet while spraying; target 0, tau_dry after
//   mu(v) = (1 - s) mu_dry(v) + s mu_wet(v)
//   mu is the paper's eq. 1 (mu = F_a / F_N), v_slip its eq. 2, the wheel and roller torques eqs. 3-5.
// Drive-train compliance (drivetrain_compliant = 1; off by default): the wheel side becomes two
// masses, the motor rotor J_m = share J_W and the wheel J_L = (1 - share) J_W (both referred to
// the motor shaft), joined by the belt/shaft of stiffness k and damping c (also at the motor
// shaft), twist phi = theta_m - theta_L:
//   J_m d(omega_W)/dt = T_W - beta_W omega_W - k phi - c (omega_W - omega_L)
//   J_L d(omega_L)/dt = k phi + c (omega_W - omega_L) - mu(v_slip) F_N r_W / Rg_W
//   d(phi)/dt         = omega_W - omega_L,      v_W = omega_L r_W / Rg_W
// The encoder and the drive's torque estimate stay on the motor shaft (omega_W, T_W), so a
// controller sees the shaft's oscillation, as on the paper's belt-driven bench (section II).
// With k -> infinity this is the rigid model above. The four states integrate with the same
// schemes as below (4x4 linear solves, Eigen, fixed size: no allocation); the adaptive step
// also bounds the error of the motor's surface speed, so an excited shaft mode is resolved,
// and L-stability keeps a stiff, unexcited one (k up to 1e6 N*m/rad, ~7 kHz) stable.
// Energy: with c = beta_W = 0, no contact and the drives off,
//   E = J_m omega_W^2 / 2 + J_L omega_L^2 / 2 + k phi^2 / 2 is constant (tests/plant
//   DriveTrain*); with c > 0, dE/dt = -c (omega_W - omega_L)^2.
// Integration, two schemes (integration_tol_mps selects):
//  - adaptive (default, integration_tol_mps > 0): the two shaft speeds by ROS2, the L-stable
//    two-stage Rosenbrock method (Verwer et al. 1999, gamma = 1 + 1/sqrt 2):
//      (I - gamma h A) k1 = h f(x0),  (I - gamma h A) k2 = h f(x0 + k1) - 2 k1,
//      x1 = x0 + 3/2 k1 + 1/2 k2,
//    A the Jacobian at the step start (mu linearised with its slope, roller P term included).
//    Its embedded first-order solution x0 + k1 gives the local error estimate
//    |(k1 + k2) / 2| in slip and roller surface speed [m/s]; steps are accepted when it is
//    <= integration_tol_mps and resized by 0.9 sqrt(tol / err) (within [0.2, 4]x), from 1 us
//    up to the whole control period. While the wheel adheres the stiff contact mode (time
//    constants down to ~35 us on a Polach curve) is damped by L-stability and one or two steps
//    cover a period; on the falling flank and at re-adhesion the estimate shrinks the steps.
//    The torque lag is exact per step; the wetness is exact over the period (its midpoint value
//    is used inside it: tau_wet = 2 s moves it by < 3e-4 per period).
//  - fixed (integration_tol_mps = 0, the previous scheme, kept as the reference): n =
//    ceil(dt / substep_s) equal sub-steps, linearly implicit Euler (I - h A) dx = h f(x0).
//    At 50 us halving the step moves the slip by < 1e-5 m/s while adhering and by < 0.01 m/s
//    at re-adhesion; first order in h.
// Both: torque lag exact for a held command; PI integrator explicit per (sub-)step.
// Accuracy (tests/plant Convergence*, tests/core IntegrationAccuracy*): the adaptive scheme
// stays within 0.01 m/s in slip of the fixed scheme at 5 us on the slip scenarios, and the
// paper runs' metrics within 0.002 in mu and 0.01 m/s in slip.
//
// Drive semantics: wheel_enabled = false gives T_W = 0 at once (power stage off, the wheel
// coasts); roller_enabled = false gives T_R = 0, clears I_R and lets the reference follow the
// shaft, so re-enabling ramps from the present speed. Non-finite commands are taken as 0; a
// non-finite or non-positive dt is ignored. step() never throws, allocates or produces NaN.
//
// Sensors, sampled once per control period by sample():
//   500-ppr quadrature encoders (4 * ppr counts/rev) on both motor shafts,
//   counts = floor(theta * 4 ppr / 2 pi); speed estimate
//   (counts_k - counts_{k-N}) / (t_k - t_{k-N}) in rad/s, t summing the actual (possibly uneven)
//   periods, N = speed_window periods (fewer until N periods
//   of history exist since construction, reset() or set_rolling());
//   wheel torque estimate T_hat = T_W + N(0, torque_noise_Nm) from a seeded generator.
#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <utility>

#include "control/params.h"
#include "plant/adhesion.h"

namespace matbench::plant {

//! Longest encoder speed-estimate window [periods]: the rig's count history is a fixed array of
//! this size (sample() never allocates), and RigConfig's schema caps speed_window at it.
inline constexpr int kMaxSpeedWindow = 200;

struct RigConfig {
  // Table 1, wheel side
  double r_W = 0.125;            //!< [m] wheel radius
  double Rg_W = 3.75;            //!< [-] wheel gear ratio motor/wheel (90/24)
  double J_W = 0.002;            //!< [kg*m^2] wheel-side inertia at the motor shaft
  double beta_W = 0.001;         //!< [N*m*s/rad] wheel-side viscous friction at the motor shaft
  double T_rated_W = 28.1;       //!< [N*m] wheel motor rated torque (drive limit)
  double torque_lag_s = 0.0015;  //!< [s] wheel drive torque-loop time constant (RFOC)
  double speed_limit_gain_Nms_per_rad = 1.0;  //!< [N*m*s/rad] wheel drive's torque-mode speed limit gain (0 = none)
  // Table 1, roller side
  double r_R = 0.25;             //!< [m] roller radius
  double Rg_R = 192.0 / 26.0;    //!< [-] roller gear ratio motor/roller
  double J_R = 0.007;            //!< [kg*m^2] roller-side inertia at the motor shaft
  double beta_R = 0.002;         //!< [N*m*s/rad] roller-side viscous friction at the motor shaft
  double T_rated_R = 28.5;       //!< [N*m] roller motor rated torque
  double roller_kp = 2.0;        //!< [N*m*s/rad] roller drive speed-PI proportional gain
  double roller_ki = 60.0;       //!< [N*m/rad] roller drive speed-PI integral gain
  double roller_accel_rpm_per_s = 120.0;  //!< [rpm/s] roller drive speed-reference ramp (roller side)
  // contact
  double normal_force_N = 843.0;  //!< [N] spring load (sequences override it per test)
  double tau_wet_s = 2.0;         //!< [s] wetting time constant while spraying
  double tau_dry_s = 20.0;        //!< [s] drying time constant after spraying
  // sensors
  double encoder_ppr = 500;         //!< [pulses/rev] both encoders; quadrature gives 4x counts
  double speed_window = 10;         //!< [periods] encoder speed-estimate window
  double torque_noise_Nm = 0.02;    //!< [N*m] std of the drive's torque estimate noise
  // integration
  double substep_s = 50e-6;         //!< [s] sub-step of the fixed scheme (<= control period)
  double integration_tol_mps = 1e-4;  //!< [m/s] adaptive step's local error bound; 0 = fixed
  // drive-train compliance (assumptions, not in the paper: see the schema's descriptions)
  double drivetrain_compliant = 0;        //!< [-] 0 = rigid wheel side (default), 1 = two-mass
  double drivetrain_motor_share = 0.5;    //!< [-] share of J_W on the motor rotor
  double drivetrain_k_Nm_per_rad = 2000;  //!< [N*m/rad] belt/shaft stiffness at the motor shaft
  double drivetrain_c_Nms_per_rad = 0.05; //!< [N*m*s/rad] belt/shaft damping at the motor shaft

  //! Schema (units, defaults, limits) of every field above; REST `rig` overrides use it.
  static const ParamTable<RigConfig>& table();
  //! Throws ParamError naming the field when a value is out of range (or drivetrain_compliant
  //! is neither 0 nor 1).
  void validate() const;
  bool compliant() const { return drivetrain_compliant != 0.0; }
};

//! Actuator inputs held over one control period.
struct RigInputs {
  bool wheel_enabled = false;      //!< wheel drive power stage on; off = zero torque, coasting
  double wheel_torque_cmd_Nm = 0;  //!< [N*m] torque command to the wheel drive (motor side)
  bool roller_enabled = false;     //!< roller drive speed loop on; off = zero torque
  double roller_speed_rpm = 0;     //!< [rpm] roller (not motor) speed command
  bool spray_on = false;           //!< water spray
  //! [rad/s] the wheel drive's speed band in torque mode (motor side): outside it the drive's own
  //! speed loop takes over (ODrive's torque-mode velocity limit; CiA 402 0x6080). Infinite = none.
  double wheel_speed_min_rad_s = -std::numeric_limits<double>::infinity();
  double wheel_speed_max_rad_s = std::numeric_limits<double>::infinity();
};

//! What the drives report, once per control period.
struct RigSensors {
  double wheel_speed_rad_s = 0;   //!< [rad/s] wheel motor speed estimate from encoder counts
  double roller_speed_rad_s = 0;  //!< [rad/s] roller motor speed estimate from encoder counts
  double wheel_torque_est_Nm = 0; //!< [N*m] drive's estimate of the wheel motor torque
  std::int64_t wheel_counts = 0;  //!< raw encoder counts (quadrature)
  std::int64_t roller_counts = 0;
  //! The wheel drive's speed band limited its torque in the last period (CiA 402 statusword
  //! bit 11, internal limit active): its torque then differs from the command by design.
  bool speed_limit_active = false;
};

//! The simulation's ground truth (never given to a controller).
struct RigTruth {
  double omega_W = 0, omega_R = 0;  //!< [rad/s] true motor speeds
  double v_W = 0, v_R = 0, v_slip = 0;  //!< [m/s]
  double torque_W = 0;             //!< [N*m] wheel motor torque actually produced
  double torque_R = 0;             //!< [N*m] roller motor torque
  double mu = 0;                   //!< [-] adhesion coefficient in force
  double mu_peak = 0;              //!< [-] peak of the curve in force (blend at this wetness)
  double v_peak = 0;               //!< [m/s] slip velocity of that peak
  double wetness = 0;              //!< [-]
  double omega_wheel = 0;          //!< [rad/s] wheel speed referred to the motor shaft (= omega_W when rigid)
  double shaft_twist = 0;          //!< [rad] belt/shaft twist at the motor shaft (0 when rigid)
  double shaft_torque = 0;         //!< [N*m] k twist + c (omega_W - omega_wheel) (0 when rigid)
};

//! The rig: a pure model. No I/O, no clock; step() does not allocate.
class RollerRig {
 public:
  explicit RollerRig(const RigConfig& config = {}, std::uint64_t seed = 1);

  //! Back to rest (both shafts stopped, dry, torque zero), keeping curves, config and normal
  //! force; the noise generator restarts from the ctor seed, so a reset run repeats exactly.
  void reset();
  //! Advance the physics by dt [s] (any dt > 0; split into sub-steps of at most substep_s).
  void step(const RigInputs& in, double dt);
  //! Read the sensors as the drives would at the end of a control period of length dt [s].
  //! Call once per control period after step().
  RigSensors sample(double dt);
  //! Ground truth now. mu_peak / v_peak are cached and refreshed when the wetness has moved by
  //! more than 1e-3 or a curve or the force changed (blended_peak scans the curve).
  RigTruth truth() const;

  //! Replace the dry or wet curve instantly (a sequence's set_adhesion).
  void set_dry_curve(const AdhesionCurve& c);
  void set_wet_curve(const AdhesionCurve& c);
  //! The same with a curve built beforehand: no allocation, so a control loop may call it.
  void set_dry_curve(std::shared_ptr<const AdhesionCurve> c);
  void set_wet_curve(std::shared_ptr<const AdhesionCurve> c);
  //! Change the spring load [N] (per test). Never throws: a non-finite value is ignored and the
  //! rest is clamped to the schema's [0, 20000] N (0 lifts the wheel off the roller).
  void set_normal_force(double newtons);
  //! Start the rig already rolling: roller at `roller_rpm`, wheel at the same surface speed
  //! (zero slip), roller reference at roller_rpm and its PI integrator preloaded with the
  //! viscous torque beta_R omega_R that holds it. The wheel torque state is left as it is.
  void set_rolling(double roller_rpm);

  //! Switch the integration scheme of this rig (integration_tol_mps, substep_s as in RigConfig;
  //! throws ParamError naming the field when out of range). Not for the control loop: tests and
  //! benchmarks use it to step a copy of a rig's state with another scheme.
  void set_integration(double integration_tol_mps, double substep_s);

  const RigConfig& config() const { return cfg_; }

 private:
  RigConfig cfg_;
  // ... implementation state (speeds, torque, integrator, wetness, encoder phase, rng,
  //     window ring buffer of counts, cached blended peak)

  //! (1 - s) mu_dry + s mu_wet and its slope d mu / d v_slip [s/m] at the current wetness.
  std::pair<double, double> blended_mu(double v_slip) const;
  //! Recomputes the per-sub-step exponential factors when the sub-step length changes.
  void update_substep_constants(double h);
  //! The torque command after the drive's speed band (RigInputs::wheel_speed_min/max_rad_s).
  //! Sets speed_limit_active_ when the band changes the command.
  double speed_limited(const RigInputs& in, double T_cmd);
  void step_fixed(const RigInputs& in, double dt);
  void step_adaptive(const RigInputs& in, double dt);
  //! The two-mass wheel side (drivetrain_compliant = 1), either scheme.
  void step_compliant(const RigInputs& in, double dt);
  //! End of an accepted sub-step of length h, shared by both wheel-side models: the roller's
  //! speed-PI integrator on the step's mean error (trapezoidal, clamping anti-windup) and the
  //! torques/reference it leaves, given the roller speed at the step's start.
  void finish_roller_step(bool roller, double ref_rpm, double ref_to_motor, double omega_R_start, double u,
                          double T_R_max, double T_R, double h);
  //! blended_mu through a one-entry cache of both curves at one slip (truth() at the end of a
  //! period and the next step's first stage evaluate the same point).
  std::pair<double, double> blended_mu_cached(double v_slip, double s) const;
  //! Empties the encoder history and records the current counts as its first entry.
  void restart_encoder_history();
  std::int64_t wheel_counts_now() const;
  std::int64_t roller_counts_now() const;

  std::shared_ptr<const AdhesionCurve> dry_;  // never null
  std::shared_ptr<const AdhesionCurve> wet_;  // never null
  double normal_force_ = 0;  // [N]
  // State.
  double omega_W_ = 0;  // [rad/s] wheel motor speed
  double omega_R_ = 0;  // [rad/s] roller motor speed
  double T_W_ = 0;      // [N*m] wheel motor torque (torque-loop output)
  double T_R_ = 0;      // [N*m] roller motor torque of the last sub-step
  double I_R_ = 0;      // [N*m] roller speed-PI integrator
  double ref_rpm_ = 0;  // [rpm] slewed roller (not motor) speed reference
  double s_ = 0;        // [-] wetness
  double theta_W_ = 0;  // [rad] wheel motor shaft angle (encoder phase)
  double theta_R_ = 0;  // [rad] roller motor shaft angle
  double omega_L_ = 0;  // [rad/s] wheel (load) speed at the motor shaft; two-mass model only
  double phi_ = 0;      // [rad] belt/shaft twist; two-mass model only
  // Sub-step constants, cached per sub-step length h.
  double cached_h_ = -1;
  double lag_decay_ = 0;  // exp(-h / tau_T)
  double lag_mean_ = 0;   // (tau_T / h) (1 - exp(-h / tau_T)): mean weight of the lag transient
  double wet_decay_ = 1;  // exp(-h / tau_wet)
  double dry_decay_ = 1;  // exp(-h / tau_dry)
  // Adaptive scheme: the last accepted step's suggested size [s] and the period-level wetness
  // factors, cached per period length.
  double h_next_ = 0;
  double cached_dt_ = -1;
  double wet_half_ = 1, dry_half_ = 1;  // exp(-dt / (2 tau))
  double lag_h_ = -1, lag_x_ = 0, lag_em1_ = 0;  // torque lag: h, h / tau_T, expm1(-h / tau_T)
  bool speed_limit_active_ = false;  // the drive's speed band changed the command this period
  // blended_mu_cached's entry: both curves' (mu, slope) at cache_v_.
  mutable bool cache_valid_ = false;
  mutable double cache_v_ = 0, cache_md_ = 0, cache_sd_ = 0, cache_mw_ = 0, cache_sw_ = 0;
  // Sensors.
  std::uint64_t seed_ = 1;
  std::mt19937_64 rng_;
  std::normal_distribution<double> unit_normal_{0.0, 1.0};
  std::array<std::int64_t, kMaxSpeedWindow + 1> hist_W_{};  // ring buffers of past counts
  std::array<std::int64_t, kMaxSpeedWindow + 1> hist_R_{};
  std::array<double, kMaxSpeedWindow + 1> hist_T_{};  // sample times [s] of those counts
  double sample_time_ = 0;                             // [s] sum of the periods given to sample()
  int hist_next_ = 0;   // slot the next sample goes to
  int hist_count_ = 0;  // valid entries
  double last_speed_W_ = 0, last_speed_R_ = 0;  // [rad/s] estimates, kept over a bad dt
  // truth()'s blended peak, recomputed only when wetness moved (blended_peak scans the curve).
  mutable bool peak_valid_ = false;
  mutable double peak_s_ = 0;
  mutable Peak peak_cache_;
};

}  // namespace matbench::plant
