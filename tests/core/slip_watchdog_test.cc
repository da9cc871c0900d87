// The slip watchdog of the run's safety supervisor (WSP safety timer, issue 8): |slip| above
// safety.slip_watchdog_mps for longer than safety.slip_watchdog_s cuts the torque and faults the
// run with `slip_watchdog`; shorter excursions, or slip below the limit, do not.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>

#include "server/core/run.h"

using namespace matbench;
using namespace matbench::core;
using nlohmann::json;

namespace {

//! The roller at the commanded speed, the wheel at v_R + slip(t) (scripted), torque estimate =
//! last command.
class SlipRig final : public Rig {
 public:
  std::string kind() const override { return "fake"; }
  Feedback read() override {
    Feedback fb;
    fb.fresh = true;
    fb.wheel_enabled = cmd.wheel_enable;
    fb.roller_enabled = cmd.roller_enable;
    const double v_r = cmd.roller_speed_rpm * 2 * M_PI / 60 * 0.25;
    fb.roller_speed_rad_s = v_r * (192.0 / 26.0) / 0.25;
    // The scripted slip is reached at a rate the wheel can accelerate (0.9 m/s per 1 ms read,
    // 27 rad/s at the motor): a jump of the reading beyond that is an encoder fault to the
    // supervisor (safety.max_speed_step_rad_s).
    const double want = slip ? slip(t) : 0.0;
    shown += std::clamp(want - shown, -0.9, 0.9);
    fb.wheel_speed_rad_s = (v_r + shown) * 3.75 / 0.125;
    fb.wheel_torque_est_Nm = cmd.wheel_torque_Nm;
    fb.mu_true = fb.mu_peak = fb.v_peak = fb.wetness = NAN;
    return fb;
  }
  void write(const Command& c) override { cmd = c; }
  void sync(double) override {}
  void safe_stop() override {}
  bool set_adhesion(bool, std::shared_ptr<const plant::AdhesionCurve>) override { return false; }
  bool set_normal_force(double) override { return false; }
  bool supports_scenarios() const override { return false; }

  Command cmd;
  double t = 0;                       //!< [s] sequence time, set by the test
  std::function<double(double)> slip; //!< [m/s] slip at sequence time t
  double shown = 0;                   //!< [m/s] slip the wheel reading shows (rate-limited)
};

RunConfig config(double target_Nm = 4) {
  json seq = {{"name", "watchdog"},
              {"duration_s", 8.0},
              {"normal_force_N", 450},
              {"roller_speed_rpm", 60},
              {"adhesion",
               {{"dry", {{"model", "double_exponential"}, {"a", 0.264}, {"b", 16.901}, {"c", 0.6511}}},
                {"wet", {{"model", "double_exponential"}, {"a", 1.083}, {"b", 5.951}, {"c", 0.4465}}}}},
              {"steps",
               {{{"at_s", 0.5}, {"action", "torque_ramp"}, {"target_Nm", target_Nm}, {"rate_Nm_per_s", 10},
                 {"phase", "load"}}}}};
  RunConfig c;
  c.sequence = parse_sequence(seq);
  return c;
}

struct Outcome {
  RunState state;
  Alarm alarm;
  double t_end;          //!< [s] sequence time when the run ended
  double torque_at_end;  //!< [N*m] command written in the last period
  bool enabled_at_end;
};

Outcome run(const RunConfig& cfg, std::function<double(double)> slip) {
  SlipRig rig;
  rig.slip = std::move(slip);
  core::Run r(cfg, rig);
  for (int k = 0; k < 20000 && !r.finished(); ++k) {
    rig.t = r.t();
    r.step(1e-3);
  }
  return {r.state(), r.alarm(), r.t(), rig.cmd.wheel_torque_Nm, rig.cmd.wheel_enable};
}

}  // namespace

TEST(SlipWatchdog, TheLimitAndTimeAreNamedDefaultsInTheSafetySchema) {
  const auto& t = SafetyConfig::table();
  ASSERT_NE(t.find("slip_watchdog_mps"), nullptr);
  ASSERT_NE(t.find("slip_watchdog_s"), nullptr);
  EXPECT_EQ(t.find("slip_watchdog_mps")->spec.default_value, 1.5);
  EXPECT_EQ(t.find("slip_watchdog_s")->spec.default_value, 2.0);
  EXPECT_EQ(t.defaults().slip_watchdog_s, SafetyConfig{}.slip_watchdog_s);
  RunConfig cfg = config();
  cfg.safety.slip_watchdog_s = 0;
  SlipRig rig;
  try {
    core::Run r(cfg, rig);
    FAIL() << "a zero watchdog time must be rejected";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "safety.slip_watchdog_s");
    EXPECT_NE(std::string(e.what()).find("below the minimum 0.01"), std::string::npos) << e.what();
  }
}

TEST(SlipWatchdog, FiresWhenSlipStaysAboveTheLimitForLongerThanTheTime) {
  // 2 m/s from 1 s: above the 1.5 m/s limit, below the 3 m/s slip trip. The watchdog fires in
  // the first period that has seen more than 2 s of it: at 3.0 s (+ one period).
  const Outcome o = run(config(), [](double t) { return t >= 1.0 ? 2.0 : 0.0; });
  EXPECT_EQ(o.state, RunState::faulted);
  EXPECT_EQ(o.alarm, Alarm::slip_watchdog) << alarm_name(o.alarm);
  EXPECT_STREQ(alarm_name(o.alarm), "slip_watchdog");
  EXPECT_NEAR(o.t_end, 3.0, 0.003);
  EXPECT_EQ(o.torque_at_end, 0.0);
  EXPECT_FALSE(o.enabled_at_end);
}

TEST(SlipWatchdog, FiresOnASkidToo) {
  // Braking: -2 m/s (the wheel slower than the roller) from 1 s.
  const Outcome o = run(config(-4), [](double t) { return t >= 1.0 ? -2.0 : 0.0; });
  EXPECT_EQ(o.alarm, Alarm::slip_watchdog) << alarm_name(o.alarm);
  EXPECT_NEAR(o.t_end, 3.0, 0.003);
}

TEST(SlipWatchdog, FollowsItsConfiguredLimitAndTime) {
  RunConfig cfg = config();
  cfg.safety.slip_watchdog_mps = 0.5;
  cfg.safety.slip_watchdog_s = 0.25;
  const Outcome o = run(cfg, [](double t) { return t >= 1.0 ? 0.6 : 0.0; });
  EXPECT_EQ(o.alarm, Alarm::slip_watchdog) << alarm_name(o.alarm);
  EXPECT_NEAR(o.t_end, 1.25, 0.003);
}

TEST(SlipWatchdog, DoesNotFireOnExcursionsShorterThanTheTime) {
  // 2 m/s for 1.9 s, then 0.1 s back at zero slip, over and over: every excursion is shorter
  // than 2 s, so the run completes.
  const Outcome o = run(config(), [](double t) { return std::fmod(t, 2.0) < 1.9 ? 2.0 : 0.0; });
  EXPECT_EQ(o.state, RunState::completed) << alarm_name(o.alarm);
  EXPECT_EQ(o.alarm, Alarm::none);
}

TEST(SlipWatchdog, DoesNotFireOnSlipHeldJustBelowTheLimit) {
  const Outcome o = run(config(), [](double t) { return t >= 1.0 ? 1.45 : 0.0; });
  EXPECT_EQ(o.state, RunState::completed) << alarm_name(o.alarm);
}
