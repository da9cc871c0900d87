#pragma once
// The rig as the control loop sees it: feedback in, commands out, once per period. The
// simulated rig (sim_rig.h) implements it now; CAN drive links implement it later. The loop
// never knows which.
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>

#include "plant/adhesion.h"

namespace matbench::core {

//! Injected faults of the simulated rig (fault campaigns, sequence action `fault`).
enum class FaultKind : int {
  speed_freeze,         //!< the drive's feedback frame stops updating (same values, same counter)
  encoder_glitch,       //!< the wheel speed reading jumps by kGlitchRadS
  torque_estimate_nan,  //!< the drive's torque estimate is NaN
  torque_saturation,    //!< the wheel drive delivers at most kSaturationNm whatever is commanded
  drive_fault,          //!< the wheel drive reports a fault
  feedback_delay,       //!< reports stop arriving (they are late by the whole duration)
};
const char* fault_kind_name(FaultKind k);
inline constexpr double kGlitchRadS = 60;      //!< [rad/s] encoder_glitch jump of the wheel reading
inline constexpr double kSaturationNm = 2.0;   //!< [N*m] torque_saturation limit

//! Feedback of one period. `fresh` false means the drives did not report this period.
struct Feedback {
  bool fresh = false;              //!< a new report arrived since the last read
  std::uint32_t frame = 0;         //!< the drive's report counter; a repeated one is not fresh
  double age_s = 0;                //!< [s] age of the newest report
  bool wheel_enabled = false;      //!< wheel drive in operation-enabled
  bool roller_enabled = false;     //!< roller drive running
  bool drive_fault = false;        //!< either drive reports a fault
  double wheel_speed_rad_s = 0;    //!< [rad/s] wheel motor speed
  double roller_speed_rad_s = 0;   //!< [rad/s] roller motor speed
  double wheel_torque_est_Nm = 0;  //!< [N*m] wheel drive torque estimate
  bool speed_limited = false;      //!< the wheel drive's speed band limits its torque (Command::
                                   //!< wheel_speed_min/max_rad_s; CiA 402 statusword bit 11)
  // Ground truth, simulated rig only (NaN on hardware).
  double mu_true, mu_peak, v_peak, wetness;
};

//! Command of one period.
struct Command {
  bool wheel_enable = false;
  double wheel_torque_Nm = 0;   //!< [N*m] motor-side torque command
  bool roller_enable = false;
  double roller_speed_rpm = 0;  //!< [rpm] roller speed command (roller side)
  bool spray_on = false;
  //! [rad/s] the wheel drive's speed band in torque mode (motor side): outside it the drive's
  //! own speed loop limits the torque. Infinite = none. SafetyConfig::drive_slip_band_mps.
  double wheel_speed_min_rad_s = -std::numeric_limits<double>::infinity();
  double wheel_speed_max_rad_s = std::numeric_limits<double>::infinity();
};

class Rig {
 public:
  virtual ~Rig() = default;
  //! "sim" or "can".
  virtual std::string kind() const = 0;
  //! Latest feedback (non-blocking).
  virtual Feedback read() = 0;
  //! Send a command (non-blocking).
  virtual void write(const Command& cmd) = 0;
  //! Let dt [s] of rig time pass. The simulated rig integrates its physics; a hardware link
  //! sends SYNC. Non-blocking.
  virtual void sync(double dt) = 0;
  //! Safe state now: torque zero, wheel drive disabled. Must always succeed locally.
  virtual void safe_stop() = 0;
  //! Scenario hooks of the simulated rig (false = not supported by this rig).
  //! The curve is built beforehand (the Run builds every curve of its sequence when it is
  //! constructed), so this neither allocates nor throws inside the period.
  virtual bool set_adhesion(bool wet_curve, std::shared_ptr<const plant::AdhesionCurve> curve) = 0;
  virtual bool set_normal_force(double newtons) = 0;
  virtual bool supports_scenarios() const = 0;
  //! Fault campaigns (simulated rig): the fault holds for duration_s [s] of rig time.
  virtual bool inject_fault(FaultKind /*kind*/, double /*duration_s*/) { return false; }
  //! Why the rig reported drive_fault, naming the node and reason ("wheel (node 1): EMCY
  //! 0x2310 ..."); "" when it has nothing to add. Called outside the period.
  virtual std::string fault_detail() const { return {}; }
};

}  // namespace matbench::core
