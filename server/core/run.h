#pragma once
// One test run: the control loop of one period, wired in a fixed order,
//   read feedback -> sequence -> slip control/strategy -> safety -> write command -> publish,
// and the sequence state machine
//   idle -> arming -> running (named phases) -> stopping -> completed
//                 \-> aborted (operator abort: torque ramped to zero, wheel drive disabled)
//                 \-> faulted (safety violation: torque zero at once, wheel drive disabled)
// The same Run is driven by `matbench run` (as fast as the CPU allows) and by the console
// server's real-time runner; it never sleeps, blocks, logs or throws inside step().
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "control/slip_controller.h"
#include "control/strategy.h"
#include "plant/rig.h"
#include "server/core/metrics.h"
#include "server/core/rig_interface.h"
#include "server/core/sample.h"
#include "server/core/sequence.h"

namespace matbench::core {

enum class RunState : int { idle = 0, arming = 1, running = 2, stopping = 3, completed = 4,
                            aborted = 5, faulted = 6 };
const char* run_state_name(RunState s);
inline bool is_final(RunState s) {
  return s == RunState::completed || s == RunState::aborted || s == RunState::faulted;
}

//! Safety supervisor limits (validated, with schema).
struct SafetyConfig {
  double max_wheel_speed_rad_s = 130;  //!< [rad/s] wheel motor overspeed (~2x rated 604.8 rpm)
  double max_slip_mps = 3.0;           //!< [m/s] slip-velocity limit
  double max_torque_Nm = 28.1;         //!< [N*m] |torque command| limit (wheel motor rated)
  double max_feedback_age_s = 0.005;   //!< [s] older feedback is stale -> fault
  double stop_ramp_Nm_per_s = 20;      //!< [N*m/s] torque ramp-down on abort/stop
  double arming_timeout_s = 15;        //!< [s] roller must reach speed within this
  double tail_record_s = 0.5;          //!< [s] recorded after an e-stop/abort/fault (torque decay)
  double max_speed_step_rad_s = 50;    //!< [rad/s] larger jumps of a speed reading in one period
                                       //!< are an encoder fault (1000 = off; 30 in fault campaigns)
  double torque_tracking_Nm = 1.0;     //!< [N*m] drive torque off its command by more than this
  double torque_tracking_frac = 0.2;   //!< [-] ... plus this fraction of the command
  double torque_tracking_s = 0.05;      //!< [s] ... for this long: the drive does not follow
                                       //!< (1 s = off by default; 0.02 in fault campaigns)
  double slip_watchdog_mps = 1.5;      //!< [m/s] WSP safety timer: |slip| above this ...
  double slip_watchdog_s = 2.0;        //!< [s] ... for longer than this cuts the torque: fault
  double drive_slip_band_mps = 2.0;    //!< [m/s] wheel drive's speed band: roller speed +- this (0 = none)
  double drive_speed_limit_rad_s = 120;  //!< [rad/s] ... and never beyond this wheel motor speed
  //! While slip control is engaged, the band's edge in the slip's direction comes in to
  //! (1 + drive_runaway_rel) |v*_slip| + |T''| / g + drive_runaway_mps of slip (g the drive's
  //! speed-limit gain at the wheel surface, RigConfig::speed_limit_gain_Nms_per_rad): the torque
  //! command is never limited while the slip is within drive_runaway_rel |v*_slip| +
  //! drive_runaway_mps of its reference, and a runaway past a sharp peak is caught by the
  //! drive's own speed loop there rather than at the roller + drive_slip_band_mps (README "Safety").
  double drive_runaway_mps = 0.05;     //!< [m/s] ... margin of that edge (0 = the runaway edge is off)
  double drive_runaway_rel = 1.0;      //!< [-] ... share of |v*_slip| beyond the reference
  static const ParamTable<SafetyConfig>& table();
};

//! Everything a run needs, validated before anything moves.
struct RunConfig {
  std::string strategy = "constant";
  std::string preset = "default";    //!< strategy preset applied under params ("default", "paper")
  control::ParamValues params;       //!< preset values, then strategy and slip-block overrides (`--set`)
  Sequence sequence;
  plant::RigConfig rig;              //!< simulated rig (overrides from `--rig` / REST `rig`)
  SafetyConfig safety;
  double period_s = 1e-3;            //!< [s] nominal control period
  std::uint64_t seed = 1;
  control::StrategyExtras extras;    //!< e.g. an FLC rule base from JSON
};

//! Builds a RunConfig from a REST body / CLI pieces:
//! {"strategy":"constant", "params":{"v_slip_ref":1.0}, "sequence":"paper-dry-wet" | {...},
//!  "rig":{"J_W":0.002,...}, "seed":1, "flc_rules":{...optional, the FLC rule base JSON of
//!  control/strategies/flc_json.h...}, "v_slip_ref_table":{...optional, constant slip against
//!  train speed, control/strategies/constant_json.h...}} (other keys ignored here,
//! e.g. "pace"). Validates everything (strategy id, parameter names and ranges, sequence, rig);
//! throws ParamError whose field() names the offending field ("params.v_slip_ref",
//! "sequence.steps[1].rate_Nm_per_s", "rig.J_W", "strategy", "seed").
RunConfig run_config_from_json(const nlohmann::json& j);
//! REST/CLI `flc_rules` -> rule base (ParamError fields under "flc_rules.").
std::shared_ptr<const control::FlcRuleBase> parse_flc_rules_field(const nlohmann::json& j);
//! REST/CLI `v_slip_ref_table` {"train_speed_mps": [..], "v_slip_ref_mps": [..]} -> table
//! (ParamError fields under "v_slip_ref_table.").
std::shared_ptr<const control::SlipSpeedTable> parse_v_slip_ref_table_field(const nlohmann::json& j);
//! {"name": number, ...} -> values, unchecked names (throws ParamError "params.<name>" for a
//! non-number).
control::ParamValues parse_param_values(const nlohmann::json& j);
//! The effective configuration (all parameter values, full sequence, rig overrides) as JSON.
nlohmann::json to_json(const RunConfig& c);
//! Applies {"name": value} rig overrides onto cfg (throws ParamError "rig.<name>").
void apply_rig_overrides(plant::RigConfig& cfg, const nlohmann::json& j);

//! Why a run left the running state abnormally.
enum class Alarm : int { none = 0, abort_requested, estop, stale_feedback, non_finite,
                         overspeed, overslip, overtorque, drive_fault, arming_timeout,
                         recording_failed, torque_tracking, encoder_implausible,
                         slip_watchdog };
const char* alarm_name(Alarm a);

//! What happened in one step, for the runner to turn into events.
struct StepEvents {
  bool state_changed = false;
  bool phase_changed = false;
  Alarm alarm = Alarm::none;
};

class Run {
 public:
  //! Validates cfg (throws ParamError naming the field) and builds strategy, slip block and
  //! sequence runner. The rig is borrowed and must outlive the Run. `validate_only` skips the
  //! metrics storage (sized for the whole sequence): for a probe that never steps.
  Run(const RunConfig& cfg, Rig& rig, bool validate_only = false);
  ~Run();

  //! One control period of measured length dt [s]. Returns the published sample.
  const Sample& step(double dt, StepEvents* events = nullptr);
  bool finished() const { return is_final(state_); }

  //! Operator abort (any thread may set it; taken at the next step).
  void request_abort();
  //! Emergency stop: torque zero, wheel drive disabled at the next step, no ramp.
  void request_estop();
  //! A fault found outside the loop's own checks (e.g. the recording failed): the torque is
  //! ramped down like an abort, then the run ends `faulted` with `why` as its alarm.
  void request_fault(Alarm why);

  RunState state() const { return state_; }
  Alarm alarm() const { return alarm_; }
  //! Phase name in force or "" (none).
  const std::string& phase() const;
  double t() const { return t_; }
  const Sample& last() const { return last_; }
  const RunConfig& config() const { return cfg_; }
  double slip_activation_time() const;  //!< [s] first slip-control activation or NaN
  //! Metrics per phase (computed from the samples accumulated so far).
  std::vector<PhaseMetrics> metrics() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  RunConfig cfg_;
  RunState state_ = RunState::idle;
  Alarm alarm_ = Alarm::none;
  double t_ = 0;
  Sample last_;
};

//! Runs to completion as fast as the CPU allows on a fresh simulated rig; calls `on_sample`
//! (may be empty) for every sample. Returns the metrics.
struct RunResult {
  RunState state;
  Alarm alarm;
  std::vector<PhaseMetrics> phases;
  std::size_t samples = 0;
};
RunResult run_simulated(const RunConfig& cfg,
                        const std::function<void(const Sample&)>& on_sample = {});

}  // namespace matbench::core
