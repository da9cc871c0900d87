#pragma once
// The slip-velocity control block of the paper's Fig. "slip_control_all":
//
//   T*_eW (operator) ------------------------------------------+
//                                                               v
//   v*_W (strategy) -> [PI on v*_W - v_W, dynamic limiter] -> T*'_eW -> [Min] -> T''_eW
//                                                ^ limits [min(0,T*), max(0,T*)]
//   slip detection: engaged when v_slip > detect_mps; released when T* ~ 0 and v_slip is back
//   below release_mps. While not engaged T''_eW = T*_eW and the PI integrator tracks T*_eW so
//   that it cannot wind up (the dynamic limiter); when engaged, T''_eW = min(T*_eW, T*'_eW).
//
// Braking (T* < 0, a skid: v_slip < 0) is traction mirrored about the roller speed. The block
// works in the direction sigma = sign(T*) (held while T* = 0) and hands the strategy its signals
// in the traction frame: v_slip' = sigma v_slip, v_W' = v_R + sigma (v_W - v_R), a_W' = a_R +
// sigma (a_W - a_R), torques and mu^ times sigma; it maps the strategy's v*_W' back the same way.
// So every strategy, written for traction, works for both signs without knowing it. When sigma
// flips (a ramp through zero from traction to braking or back), the strategy is reset and slip
// detection re-armed: its search state belongs to the other side of the curve. While braking,
// v*_W is kept >= 0 (the wheel at best locks; a reversing wheel does not brake).
//
// The wheel speed reference is v*_W = v_R + v*_slip for the slip-reference strategies, or the
// integrated acceleration command of P&O; either way the strategy returns it. The block also
// runs the disturbance observer (eq. 14) and mu^ (eq. 12) that strategies and metrics use.
#include <memory>

#include "control/disturbance_observer.h"
#include "control/filters.h"
#include "control/params.h"
#include "control/strategy.h"

namespace matbench::control {

struct SlipControlConfig {
  double kp = 8.0;            //!< [N*m/(m/s)] PI proportional gain on wheel surface speed error
  double ki = 200.0;          //!< [N*m/m] PI integral gain
  double detect_mps = 0.10;   //!< [m/s] slip above this engages the slip controller
  double release_mps = 0.05;  //!< [m/s] engaged controller releases below this once T* ~ 0
  //! [-] slip-acceleration feedback against a runaway: while the slip is above its reference
  //! and accelerating away, the PI output gives up accel_fb times the part of J_m a_slip / k_W
  //! (the measured torque accelerating the wheel against the roller) beyond accel_band_rel |T*|;
  //! on the wheel's inertia this is the loop gain of a delayed loop, hence < 1
  double accel_fb = 0.8;  // 0: off (the paper presets); README "Slip-control block"
  double accel_band_rel = 0.02;  //!< [-] dead band of that feedback, a share of |T*|
  double accel_tau_s = 0.005;  //!< [s] low-pass of the slip whose difference is a_slip
  double torque_limit_Nm = 28.1;  //!< [N*m] wheel motor rated torque: |T''| never exceeds it
  double r_W = 0.125;         //!< [m] wheel radius (controller's nominal copy)
  double Rg_W = 3.75;         //!< [-] wheel gear ratio (controller's nominal copy)
  double r_R = 0.25;          //!< [m] roller radius
  double Rg_R = 192.0 / 26.0; //!< [-] roller gear ratio
  DisturbanceObserverConfig dob;

  //! The block's own tunables (kp, ki, detect_mps, release_mps) plus the observer's.
  static const ParamTable<SlipControlConfig>& table();
  //! Every parameter `set` accepts: the block's and the observer's, for schema listings.
  static std::vector<ParamSpec> all_specs();
  //! Applies one named value if it belongs to this block (or the observer); returns false if
  //! the name is not one of its parameters. Throws ParamError when out of range.
  bool set(std::string_view name, double value);
  //! True when `name` is one of the block's or the observer's parameters (what `set` takes).
  static bool has(std::string_view name);
  void validate() const;
};

struct SlipControlInput {
  double dt = 1e-3;             //!< [s] measured period
  double torque_ref = 0;        //!< [N*m] operator torque reference T*_eW
  double wheel_speed_rad_s = 0; //!< [rad/s] measured wheel motor speed
  double roller_speed_rad_s = 0;//!< [rad/s] measured roller motor speed
  double torque_est = 0;        //!< [N*m] drive torque estimate
};

struct SlipControlOutput {
  double torque_cmd = 0;    //!< [N*m] T''_eW to the wheel drive
  double torque_pi = 0;     //!< [N*m] T*'_eW, the PI output
  double v_wheel = 0, v_roller = 0, v_slip = 0;  //!< [m/s] measured
  double v_slip_ref = 0;    //!< [m/s] v*_slip
  double v_wheel_ref = 0;   //!< [m/s] v*_W
  double mu_hat = 0;        //!< [-]
  bool active = false;      //!< engaged
  int direction = 1;        //!< sigma: +1 traction, -1 braking (sign of T*, held at T* = 0)
};

class SlipController {
 public:
  //! Takes ownership of the strategy. Validates cfg.
  SlipController(const SlipControlConfig& cfg, std::unique_ptr<Strategy> strategy);
  void reset();
  SlipControlOutput step(const SlipControlInput& in);
  const SlipControlConfig& config() const { return cfg_; }
  Strategy& strategy() { return *strategy_; }

 private:
  SlipControlConfig cfg_;
  std::unique_ptr<Strategy> strategy_;
  DisturbanceObserver dob_;
  double integ_ = 0;      // PI integrator [N*m]
  bool active_ = false;
  double last_cmd_ = 0;
  int sigma_ = 1;         // working direction: +1 traction, -1 braking
  LowPass roller_f_;      // roller speed low-pass for its acceleration a_R
  LowPass slip_f_;        // slip low-pass for the slip acceleration a_slip
};

}  // namespace matbench::control
