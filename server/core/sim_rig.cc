#include "server/core/sim_rig.h"

#include <algorithm>
#include <limits>

namespace matbench::core {

SimRig::SimRig(const plant::RigConfig& cfg, std::uint64_t seed) : rig_(cfg, seed) {
  sensors_ = rig_.sample(1e-3);
  fresh_ = true;
}

const char* fault_kind_name(FaultKind k) {
  switch (k) {
    case FaultKind::speed_freeze: return "speed_freeze";
    case FaultKind::encoder_glitch: return "encoder_glitch";
    case FaultKind::torque_estimate_nan: return "torque_estimate_nan";
    case FaultKind::torque_saturation: return "torque_saturation";
    case FaultKind::drive_fault: return "drive_fault";
    case FaultKind::feedback_delay: return "feedback_delay";
  }
  return "drive_fault";
}

bool SimRig::inject_fault(FaultKind kind, double duration_s) {
  fault_ = kind;
  fault_remaining_s_ = duration_s;
  fault_elapsed_s_ = 0;
  frozen_valid_ = false;
  return true;
}

Feedback SimRig::read() {
  Feedback fb;
  fb.fresh = fresh_;
  fb.frame = frame_;
  fb.age_s = 0;
  fresh_ = false;
  fb.wheel_enabled = in_.wheel_enabled;
  fb.roller_enabled = in_.roller_enabled;
  fb.wheel_speed_rad_s = sensors_.wheel_speed_rad_s;
  fb.roller_speed_rad_s = sensors_.roller_speed_rad_s;
  fb.wheel_torque_est_Nm = sensors_.wheel_torque_est_Nm;
  fb.speed_limited = sensors_.speed_limit_active;
  const auto tr = rig_.truth();
  fb.mu_true = tr.mu;
  fb.mu_peak = tr.mu_peak;
  fb.v_peak = tr.v_peak;
  fb.wetness = tr.wetness;
  if (fault_remaining_s_ > 0) {
    switch (fault_) {
      case FaultKind::speed_freeze:  // the same frame again and again: values and counter stuck
        if (!frozen_valid_) {
          frozen_ = fb;
          frozen_valid_ = true;
        }
        fb = frozen_;
        fb.fresh = true;  // it keeps "arriving"; only its counter shows it is the old one
        break;
      case FaultKind::encoder_glitch: fb.wheel_speed_rad_s += kGlitchRadS; break;
      case FaultKind::torque_estimate_nan: fb.wheel_torque_est_Nm = std::numeric_limits<double>::quiet_NaN(); break;
      case FaultKind::drive_fault: fb.drive_fault = true; break;
      case FaultKind::feedback_delay:
        fb.fresh = false;
        fb.age_s = fault_elapsed_s_;
        break;
      case FaultKind::torque_saturation: break;  // in write()
    }
  }
  return fb;
}

void SimRig::write(const Command& cmd) {
  in_.wheel_enabled = cmd.wheel_enable;
  in_.wheel_torque_cmd_Nm = cmd.wheel_enable ? cmd.wheel_torque_Nm : 0.0;
  if (fault_remaining_s_ > 0 && fault_ == FaultKind::torque_saturation)
    in_.wheel_torque_cmd_Nm = std::clamp(in_.wheel_torque_cmd_Nm, -kSaturationNm, kSaturationNm);
  in_.roller_enabled = cmd.roller_enable;
  in_.roller_speed_rpm = cmd.roller_speed_rpm;
  in_.spray_on = cmd.spray_on;
  in_.wheel_speed_min_rad_s = cmd.wheel_speed_min_rad_s;
  in_.wheel_speed_max_rad_s = cmd.wheel_speed_max_rad_s;
}

void SimRig::sync(double dt) {
  rig_.step(in_, dt);
  sensors_ = rig_.sample(dt);
  fresh_ = true;
  ++frame_;
  if (fault_remaining_s_ > 0) {
    fault_remaining_s_ -= dt;
    fault_elapsed_s_ += dt;
  }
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
