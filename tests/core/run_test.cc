// The run's state machine and safety paths, against a scripted fake rig.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "server/core/run.h"

using namespace matbench;
using namespace matbench::core;
using nlohmann::json;

namespace {

//! A rig whose feedback the test scripts: the roller at the commanded speed, the wheel rolling
//! without slip, the torque estimate equal to the last command.
class FakeRig final : public Rig {
 public:
  std::string kind() const override { return "fake"; }
  Feedback read() override {
    Feedback fb;
    fb.fresh = fresh;
    fb.wheel_enabled = cmd.wheel_enable;
    fb.roller_enabled = cmd.roller_enable;
    const double v_r = roller_dead ? 0.0 : cmd.roller_speed_rpm * 2 * M_PI / 60 * 0.25;
    fb.roller_speed_rad_s = v_r * (192.0 / 26.0) / 0.25;
    fb.wheel_speed_rad_s = (v_r + extra_slip) * 3.75 / 0.125;
    fb.wheel_torque_est_Nm = nan_torque ? NAN : cmd.wheel_torque_Nm;
    fb.drive_fault = fault;
    fb.mu_true = fb.mu_peak = fb.v_peak = fb.wetness = NAN;
    return fb;
  }
  void write(const Command& c) override { cmd = c; }
  void sync(double) override {}
  void safe_stop() override { safe_stops++; }
  bool set_adhesion(bool, std::shared_ptr<const plant::AdhesionCurve>) override { return false; }
  bool set_normal_force(double) override { return false; }
  bool supports_scenarios() const override { return false; }

  Command cmd;
  bool fresh = true, nan_torque = false, fault = false, roller_dead = false;
  double extra_slip = 0;
  int safe_stops = 0;
};

RunConfig short_config() {
  json seq = {{"name", "short"},
              {"duration_s", 3.0},
              {"normal_force_N", 450},
              {"roller_speed_rpm", 60},
              {"adhesion",
               {{"dry", {{"model", "double_exponential"}, {"a", 0.264}, {"b", 16.901}, {"c", 0.6511}}},
                {"wet", {{"model", "double_exponential"}, {"a", 1.083}, {"b", 5.951}, {"c", 0.4465}}}}},
              {"steps",
               {{{"at_s", 0.5}, {"action", "torque_ramp"}, {"target_Nm", 4}, {"rate_Nm_per_s", 10},
                 {"phase", "load"}}}}};
  RunConfig c;
  c.sequence = parse_sequence(seq);
  return c;
}

std::vector<RunState> states_of(core::Run& run, int steps, FakeRig&) {
  std::vector<RunState> seen;
  for (int k = 0; k < steps && !run.finished(); ++k) {
    run.step(1e-3);
    if (seen.empty() || seen.back() != run.state()) seen.push_back(run.state());
  }
  return seen;
}

}  // namespace

TEST(Run, GoesFromArmingThroughRunningAndStoppingToCompleted) {
  FakeRig rig;
  core::Run run(short_config(), rig);
  EXPECT_EQ(run.state(), RunState::idle);
  const auto seen = states_of(run, 10000, rig);
  const std::vector<RunState> expected = {RunState::arming, RunState::running, RunState::stopping,
                                          RunState::completed};
  EXPECT_EQ(seen, expected);
  EXPECT_FALSE(rig.cmd.wheel_enable);
  EXPECT_EQ(rig.cmd.wheel_torque_Nm, 0.0);
  EXPECT_EQ(run.alarm(), Alarm::none);
}

TEST(Run, ALateFrameDuringArmingHoldsTheSettleTimeInsteadOfRestartingIt) {
  // The roller is at speed from the first period (FakeRig); one report in 100 is late (not fresh,
  // 1 ms: well under the 5 ms stale limit). Settling needs 0.5 s of fresh at-speed feedback, so
  // running starts after 0.5 s + the late periods (5) + the arming period: at t <= 0.507 s.
  // Before, every late frame restarted the 0.5 s and the run never left arming.
  FakeRig rig;
  core::Run run(short_config(), rig);
  int k = 0;
  while (run.state() != RunState::running && k < 2000) {
    rig.fresh = (++k % 100) != 0;
    run.step(1e-3);
  }
  ASSERT_EQ(run.state(), RunState::running) << alarm_name(run.alarm());
  EXPECT_LE(k, 507);  // periods of arming
  EXPECT_GE(k, 500);
}

TEST(Run, TheTorqueReferenceFollowsTheSequenceRamp) {
  FakeRig rig;
  core::Run run(short_config(), rig);
  while (run.state() != RunState::running) run.step(1e-3);
  // ramp starts at 0.5 s at 10 N*m/s: at t = 0.8 s the reference is 3 N*m (+- one period)
  while (run.t() < 0.8 - 1e-9) run.step(1e-3);
  const Sample& s = run.step(1e-3);
  EXPECT_NEAR(s.torque_ref, 3.0, 0.011);
  EXPECT_EQ(s.phase, 0);
}

TEST(Run, AbortRampsTheTorqueToZeroThenDisablesTheWheelDrive) {
  FakeRig rig;
  RunConfig cfg = short_config();
  core::Run run(cfg, rig);
  while (run.t() < 1.0) run.step(1e-3);  // reference 4 N*m reached at 0.9 s
  ASSERT_NEAR(rig.cmd.wheel_torque_Nm, 4.0, 1e-9);
  run.request_abort();
  run.step(1e-3);
  EXPECT_EQ(run.state(), RunState::stopping);
  EXPECT_TRUE(rig.cmd.wheel_enable);
  EXPECT_LT(rig.cmd.wheel_torque_Nm, 4.0);
  int k = 0;
  while (!run.finished() && k++ < 1000) run.step(1e-3);
  EXPECT_EQ(run.state(), RunState::aborted);
  EXPECT_EQ(run.alarm(), Alarm::abort_requested);
  EXPECT_FALSE(rig.cmd.wheel_enable);
  EXPECT_EQ(rig.cmd.wheel_torque_Nm, 0.0);
  // 4 N*m at the 20 N*m/s stop ramp takes 0.2 s
  EXPECT_NEAR(k * 1e-3, 0.2, 0.005);
}

TEST(Run, ARequestedFaultRampsTheTorqueDownLikeAnAbortThenEndsFaulted) {
  FakeRig rig;
  core::Run run(short_config(), rig);
  while (run.t() < 1.0) run.step(1e-3);
  ASSERT_NEAR(rig.cmd.wheel_torque_Nm, 4.0, 1e-9);
  run.request_fault(Alarm::recording_failed);
  run.step(1e-3);
  EXPECT_EQ(run.state(), RunState::stopping);
  int k = 0;
  while (!run.finished() && k++ < 1000) run.step(1e-3);
  EXPECT_EQ(run.state(), RunState::faulted);
  EXPECT_EQ(run.alarm(), Alarm::recording_failed);
  EXPECT_STREQ(alarm_name(run.alarm()), "recording_failed");
  EXPECT_FALSE(rig.cmd.wheel_enable);
  EXPECT_NEAR(k * 1e-3, 0.2, 0.005);  // 4 N*m at 20 N*m/s
}

TEST(Run, AfterTheEndTheClockGoesOnWithTheDriveDisabledForThePostStopTail) {
  FakeRig rig;
  core::Run run(short_config(), rig);
  while (run.t() < 1.0) run.step(1e-3);
  run.request_estop();
  run.step(1e-3);
  ASSERT_EQ(run.state(), RunState::aborted);
  const double t0 = run.t();
  for (int k = 0; k < 500; ++k) {
    const Sample& s = run.step(1e-3);
    EXPECT_EQ(s.torque_cmd, 0.0);
    EXPECT_EQ(s.state, static_cast<double>(RunState::aborted));
  }
  EXPECT_NEAR(run.t() - t0, 0.5, 1e-9);
  EXPECT_FALSE(rig.cmd.wheel_enable);
}

TEST(Run, RunSimulatedRecordsTheTailOfARunThatDidNotComplete) {
  RunConfig faulting;
  faulting.sequence = builtin_sequence("paper-sim");
  // 3 m/s of slip at 60 rpm: the drive's speed band holds the wheel at 2 m/s, above the slip
  // watchdog's 1.5 m/s, which ends the run after 2 s.
  faulting.params.push_back({"v_slip_ref", 3.0});
  faulting.safety.tail_record_s = 0.25;
  std::size_t n_final = 0;
  const RunResult r = run_simulated(faulting, [&](const Sample& s) {
    if (s.state == static_cast<double>(RunState::faulted)) ++n_final;
  });
  EXPECT_EQ(r.state, RunState::faulted);
  EXPECT_EQ(r.alarm, Alarm::slip_watchdog);
  EXPECT_EQ(n_final, 1u + 250u);  // the faulting sample and 0.25 s of tail
}

TEST(Run, TheDrivesSpeedBandIsTheRollerSpeedPlusMinusTheBandWithinTheSpeedLimit) {
  // FakeRig reports the roller at its command: 60 rpm = 1.5708 m/s; the wheel side turns
  // Rg_W / r_W = 30 rad/s per m/s. Band 2 m/s: max (1.5708 + 2) * 30 = 107.12 rad/s, min
  // (1.5708 - 2) * 30 = -12.88 rad/s. A 0.5 m/s band on a 4 m/s roller would reach 135 rad/s:
  // clamped at drive_speed_limit_rad_s (120).
  FakeRig rig;
  core::Run run(short_config(), rig);
  while (run.t() < 1.0) run.step(1e-3);
  ASSERT_EQ(run.state(), RunState::running);
  EXPECT_NEAR(rig.cmd.wheel_speed_max_rad_s, (2 * M_PI * 0.25 + 2.0) * 30.0, 0.2);
  EXPECT_NEAR(rig.cmd.wheel_speed_min_rad_s, (2 * M_PI * 0.25 - 2.0) * 30.0, 0.2);

  RunConfig fast = short_config();
  fast.sequence.roller_speed_rpm = 4.0 / (2 * M_PI * 0.25) * 60;  // 4 m/s
  fast.safety.drive_slip_band_mps = 0.5;
  FakeRig rig2;
  core::Run run2(fast, rig2);
  while (run2.t() < 1.0) run2.step(1e-3);
  EXPECT_NEAR(rig2.cmd.wheel_speed_max_rad_s, 120.0, 1e-9);
  EXPECT_NEAR(rig2.cmd.wheel_speed_min_rad_s, 3.5 * 30.0, 0.2);

  RunConfig off = short_config();
  off.safety.drive_slip_band_mps = 0;  // no band: the drive's own limits only
  FakeRig rig3;
  core::Run run3(off, rig3);
  while (run3.t() < 1.0) run3.step(1e-3);
  EXPECT_TRUE(std::isinf(rig3.cmd.wheel_speed_max_rad_s));
  EXPECT_TRUE(std::isinf(rig3.cmd.wheel_speed_min_rad_s));
}

TEST(Run, EmergencyStopCutsTorqueAtOnce) {
  FakeRig rig;
  core::Run run(short_config(), rig);
  while (run.t() < 1.0) run.step(1e-3);
  run.request_estop();
  run.step(1e-3);
  EXPECT_EQ(run.state(), RunState::aborted);
  EXPECT_EQ(run.alarm(), Alarm::estop);
  EXPECT_FALSE(rig.cmd.wheel_enable);
  EXPECT_EQ(rig.cmd.wheel_torque_Nm, 0.0);
  EXPECT_GE(rig.safe_stops, 1);
}

//! Runs to t = 1 s (the torque is on from 0.9 s), applies `fault` to the rig, steps until the
//! run ends (at most 100 periods) and checks the trip: faulted with `alarm`, wheel drive
//! disabled, torque exactly zero. Returns the periods the trip took.
int periods_to_trip(RunConfig cfg, const std::function<void(FakeRig&)>& fault, Alarm alarm) {
  FakeRig rig;
  core::Run run(cfg, rig);
  while (run.t() < 1.0) run.step(1e-3);
  EXPECT_NEAR(rig.cmd.wheel_torque_Nm, 4.0, 1e-9);
  fault(rig);
  int k = 0;
  while (!run.finished() && k < 100) {
    run.step(1e-3);
    ++k;
  }
  EXPECT_EQ(run.state(), RunState::faulted);
  EXPECT_EQ(run.alarm(), alarm) << alarm_name(run.alarm());
  EXPECT_FALSE(rig.cmd.wheel_enable);
  EXPECT_TRUE(std::isfinite(rig.cmd.wheel_torque_Nm)) << "no NaN reaches the drive";
  EXPECT_EQ(rig.cmd.wheel_torque_Nm, 0.0);
  return k;
}

TEST(Run, StaleFeedbackFaultsTheRunWithTorqueZero) {
  const int k = periods_to_trip(short_config(), [](FakeRig& r) { r.fresh = false; }, Alarm::stale_feedback);
  EXPECT_LE(k, 7) << "5 ms max_feedback_age_s at 1 ms periods";
}

TEST(Run, NonFiniteFeedbackFaultsTheRunAndNoNanReachesTheDrive) {
  EXPECT_EQ(periods_to_trip(short_config(), [](FakeRig& r) { r.nan_torque = true; }, Alarm::non_finite), 1);
}

TEST(Run, ExcessiveSlipFaultsTheRun) {
  RunConfig cfg = short_config();
  cfg.safety.max_wheel_speed_rad_s = 400;  // so the slip trip, not overspeed, fires
  // above the 3 m/s trip
  EXPECT_EQ(periods_to_trip(cfg, [](FakeRig& r) { r.extra_slip = 3.5; }, Alarm::overslip), 1);
}

TEST(Run, WheelOverspeedFaultsTheRun) {
  RunConfig cfg = short_config();
  cfg.safety.max_slip_mps = 10;  // so the overspeed trip, not the slip trip, fires
  // v_W = 4.57 m/s -> 137 rad/s at the motor, above 130
  EXPECT_EQ(periods_to_trip(cfg, [](FakeRig& r) { r.extra_slip = 3.0; }, Alarm::overspeed), 1);
}

TEST(Run, ADriveFaultFaultsTheRunWithTorqueZero) {
  EXPECT_EQ(periods_to_trip(short_config(), [](FakeRig& r) { r.fault = true; }, Alarm::drive_fault), 1);
}

TEST(Run, ArmingTimesOutWhenTheRollerNeverReachesSpeed) {
  FakeRig rig;
  rig.roller_dead = true;
  RunConfig cfg = short_config();
  cfg.safety.arming_timeout_s = 1.0;
  core::Run run(cfg, rig);
  int k = 0;
  while (!run.finished() && k++ < 5000) run.step(1e-3);
  EXPECT_EQ(run.state(), RunState::faulted);
  EXPECT_EQ(run.alarm(), Alarm::arming_timeout);
  EXPECT_NEAR(k * 1e-3, 1.0, 0.01);
}

TEST(Run, RejectsSetAdhesionOnARigWithoutScenarios) {
  FakeRig rig;
  RunConfig cfg;
  cfg.sequence = builtin_sequence("paper-sim");
  try {
    core::Run run(cfg, rig);
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "sequence.steps[1].action");
  }
}

TEST(RunConfig, ParsesARestBodyAndNamesTheFieldOfEveryBadValue) {
  const auto field = [](const json& j) {
    try {
      run_config_from_json(j);
    } catch (const ParamError& e) {
      return e.field();
    }
    return std::string("accepted");
  };
  EXPECT_EQ(field({{"strategy", "constant"}, {"params", {{"v_slip_ref", 0.8}}}, {"seed", 3}}), "accepted");
  EXPECT_EQ(field({{"strategy", "warp"}}), "strategy");
  EXPECT_EQ(field({{"strategy", "constant"}, {"params", {{"v_slip_ref", 9.0}}}}), "params.v_slip_ref");
  EXPECT_EQ(field({{"strategy", "constant"}, {"params", {{"bogus", 1.0}}}}), "params.bogus");
  EXPECT_EQ(field({{"strategy", "constant"}, {"params", {{"kp", -1.0}}}}), "params.kp");
  EXPECT_EQ(field({{"strategy", "constant"}, {"sequence", "nope"}}), "sequence");
  EXPECT_EQ(field({{"strategy", "constant"}, {"rig", {{"J_W", -1.0}}}}), "rig.J_W");
  EXPECT_EQ(field({{"strategy", "constant"}, {"rig", {{"warp", 1.0}}}}), "rig.warp");
  EXPECT_EQ(field({{"strategy", "constant"}, {"rig", {{"normal_force_N", 843.0}}}}), "rig.normal_force_N")
      << "the sequence sets the load";
  EXPECT_EQ(field({{"strategy", "constant"}, {"rig", {{"encoder_ppr", 2.5}}}}), "rig.encoder_ppr");
  EXPECT_EQ(field({{"strategy", "constant"}, {"rig", {{"substep_s", 0.002}}}}), "rig.substep_s");
  EXPECT_EQ(field({{"strategy", "constant"}, {"rig", {{"substep_s", 2.5e-5}, {"encoder_ppr", 1000}}}}), "accepted");
  EXPECT_EQ(field({{"strategy", "constant"}, {"seed", -2}}), "seed");
  json seq = to_json(builtin_sequence("paper-dry-wet"));
  seq["duration_s"] = 0;
  EXPECT_EQ(field({{"strategy", "constant"}, {"sequence", seq}}), "sequence.duration_s");
}
