#include "server/core/sim_rig.h"

namespace matbench::core {

SimRig::SimRig(const plant::RigConfig& cfg, std::uint64_t seed) : rig_(cfg, seed) {
  sensors_ = rig_.sample(1e-3);
  fresh_ = true;
}

Feedback SimRig::read() {
  Feedback fb;
  fb.fresh = fresh_;
  fb.age_s = 0;
  fresh_ = false;
  fb.wheel_enabled = in_.wheel_enabled;
  fb.roller_enabled = in_.roller_enabled;
  fb.wheel_speed_rad_s = sensors_.wheel_speed_rad_s;
  fb.roller_speed_rad_s = sensors_.roller_speed_rad_s;
  fb.wheel_torque_est_Nm = sensors_.wheel_torque_est_Nm;
  const auto tr = rig_.truth();
  fb.mu_true = tr.mu;
  fb.mu_peak = tr.mu_peak;
  fb.v_peak = tr.v_peak;
  fb.wetness = tr.wetness;
  return fb;
}

void SimRig::write(const Command& cmd) {
  in_.wheel_enabled = cmd.wheel_enable;
  in_.wheel_torque_cmd_Nm = cmd.wheel_enable ? cmd.wheel_torque_Nm : 0.0;
  in_.roller_enabled = cmd.roller_enable;
  in_.roller_speed_rpm = cmd.roller_speed_rpm;
  in_.spray_on = cmd.spray_on;
}

void SimRig::sync(double dt) {
  rig_.step(in_, dt);
  sensors_ = rig_.sample(dt);
  fresh_ = true;
}

void SimRig::safe_stop() {
  in_.wheel_enabled = false;
  in_.wheel_torque_cmd_Nm = 0;
}

bool SimRig::set_adhesion(bool wet_curve, std::shared_ptr<const plant::AdhesionCurve> curve) {
  if (wet_curve)
    rig_.set_wet_curve(std::move(curve));
  else
    rig_.set_dry_curve(std::move(curve));
  return true;
}

bool SimRig::set_normal_force(double newtons) {
  rig_.set_normal_force(newtons);
  return true;
}

}  // namespace matbench::core
