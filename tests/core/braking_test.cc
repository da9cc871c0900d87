// Braking (issue 8): the slip block mirrors traction about the roller speed, so a negative
// torque reference brakes against the roller with a negative slip, through every strategy.
#include <gtest/gtest.h>

#include <cmath>

#include "control/slip_controller.h"
#include "control/strategies/constant.h"
#include "server/core/run.h"

using namespace matbench;
using namespace matbench::control;

namespace {
double wheel_omega(double v) { return v * 3.75 / 0.125; }
double roller_omega(double v) { return v * (192.0 / 26.0) / 0.25; }

//! Records what the block hands its strategy (the traction frame).
class Spy final : public Strategy {
 public:
  StrategyOutput step(const StrategyInput& in) override {
    last = in;
    ++steps;
    return {ref, in.v_roller + ref};
  }
  void reset() override { ++resets; }
  std::string_view id() const override { return "spy"; }
  StrategyInput last;
  double ref = 1.0;
  int steps = 0, resets = 0;
};
}  // namespace

TEST(Braking, TheStrategySeesASkidAsTractionAndItsSlipReferenceIsMirrored) {
  auto spy_owned = std::make_unique<Spy>();
  Spy* spy = spy_owned.get();
  SlipController sc({}, std::move(spy_owned));
  SlipControlInput in;
  in.torque_ref = -5.0;
  in.wheel_speed_rad_s = wheel_omega(1.57 - 0.5);  // skid: slip -0.5 m/s
  in.roller_speed_rad_s = roller_omega(1.57);
  in.torque_est = -4.0;
  const auto out = sc.step(in);
  EXPECT_EQ(out.direction, -1);
  EXPECT_TRUE(out.active) << "|slip| 0.5 > 0.10 m/s detection";
  EXPECT_NEAR(spy->last.v_slip, 0.5, 1e-9);
  EXPECT_NEAR(spy->last.v_wheel, 1.57 + 0.5, 1e-9);
  EXPECT_NEAR(spy->last.torque_ref, 5.0, 1e-12);
  EXPECT_NEAR(spy->last.torque_est, 4.0, 1e-12);
  EXPECT_GT(spy->last.mu_hat, 0) << "mu^ of a braking wheel is negative; mirrored, positive";
  EXPECT_NEAR(out.mu_hat, -spy->last.mu_hat, 1e-12);
  // The strategy asks for 1.0 m/s of slip: -1.0 m/s, v*_W = v_R - 1.0.
  EXPECT_NEAR(out.v_slip_ref, -1.0, 1e-12);
  EXPECT_NEAR(out.v_wheel_ref, 0.57, 1e-9);
  // PI: e = 0.57 - 1.07 = -0.5 m/s, P = 8 * -0.5 = -4, I = 200 * -0.5 * 1 ms = -0.1 (inside the
  // clamp [-5 + 4, 0 + 4]), output -4.1 inside [T*, 0] = [-5, 0]; Min selector (braking side)
  // max(-5, -4.1) = -4.1.
  EXPECT_NEAR(out.torque_pi, -4.1, 1e-9);
  EXPECT_NEAR(out.torque_cmd, -4.1, 1e-9);
}

TEST(Braking, TheWheelSpeedReferenceNeverAsksTheWheelToTurnBackwards) {
  ConstantSlip::Config c;
  c.v_slip_ref = 1.0;
  SlipController sc({}, std::make_unique<ConstantSlip>(c));
  SlipControlInput in;
  in.torque_ref = -3.0;
  in.roller_speed_rad_s = roller_omega(0.6);  // 1.0 m/s of skid would reverse the wheel
  in.wheel_speed_rad_s = wheel_omega(0.3);
  const auto out = sc.step(in);
  EXPECT_NEAR(out.v_slip_ref, -1.0, 1e-12);
  EXPECT_EQ(out.v_wheel_ref, 0.0) << "locked, not reversed";
  EXPECT_LE(out.torque_cmd, 0.0);
}

TEST(Braking, ARampThroughZeroResetsTheStrategyAndReArmsSlipDetection) {
  auto spy_owned = std::make_unique<Spy>();
  Spy* spy = spy_owned.get();
  SlipController sc({}, std::move(spy_owned));
  SlipControlInput in;
  in.roller_speed_rad_s = roller_omega(1.57);
  in.wheel_speed_rad_s = wheel_omega(1.57 + 0.3);
  in.torque_ref = 2.0;
  EXPECT_TRUE(sc.step(in).active);
  EXPECT_EQ(spy->resets, 0);
  in.torque_ref = 0.0;  // zero holds the direction
  EXPECT_EQ(sc.step(in).direction, 1);
  EXPECT_EQ(spy->resets, 0);
  in.torque_ref = -0.02;  // the first braking period: reset, detection re-armed on the skid
  in.wheel_speed_rad_s = wheel_omega(1.57 - 0.02);
  const auto out = sc.step(in);
  EXPECT_EQ(out.direction, -1);
  EXPECT_EQ(spy->resets, 1);
  EXPECT_FALSE(out.active) << "0.02 m/s of skid is below the 0.10 m/s detection";
  EXPECT_DOUBLE_EQ(out.torque_cmd, -0.02) << "not engaged: the operator's torque passes";
}

TEST(Braking, TheWspSequencesAreBuiltInWithTheirPhases) {
  using core::builtin_sequence;
  const auto low = builtin_sequence("wsp-low").phases();
  ASSERT_EQ(low.size(), 3u);
  EXPECT_EQ(low[0].name, "drive");
  EXPECT_EQ(low[1].name, "brake");
  const auto vlow = builtin_sequence("wsp-very-low").phases();
  ASSERT_EQ(vlow.size(), 2u);
  EXPECT_EQ(vlow[0].name, "brake");
  const auto ch = builtin_sequence("wsp-change").phases();
  ASSERT_EQ(ch.size(), 5u);
  EXPECT_EQ(ch[1].name, "very_low");
  EXPECT_EQ(ch[2].name, "dry");
  // Peak mu of the curves (hand-computed from the double exponential's closed form).
  const auto s = builtin_sequence("wsp-very-low");
  EXPECT_NEAR(plant::AdhesionCurve(s.dry).peak().mu, 0.04, 1e-6);
  EXPECT_NEAR(plant::AdhesionCurve(s.dry).peak().v_slip, 0.5, 1e-4);
  EXPECT_NEAR(plant::AdhesionCurve(builtin_sequence("wsp-low").dry).peak().mu, 0.08, 1e-6);
}

TEST(Braking, OnWspLowEveryMatStrategyDrivesThenBrakesThroughZeroWithinFivePercentOfEachPeak) {
  // wsp-low: traction 1-5 s, then the torque ramps through zero to -2.5 N*m (mu 0.167 demanded,
  // peak 0.08). Measured at the defaults: drive 94.9-99.4 %, brake 96.6-99.9 % (docs/results.md).
  for (const auto& info : control::strategies()) {
    if (info.id == "constant") continue;
    core::RunConfig cfg;
    cfg.strategy = info.id;
    cfg.sequence = core::builtin_sequence("wsp-low");
    double slip_min = 0;
    const core::RunResult r = core::run_simulated(cfg, [&](const core::Sample& s) {
      if (s.t > 10 && s.t < 17) slip_min = std::min(slip_min, s.v_slip);
    });
    ASSERT_EQ(r.state, core::RunState::completed) << info.id << " " << core::alarm_name(r.alarm);
    const auto& drive = r.phases.at(0);
    const auto& brake = r.phases.at(1);
    EXPECT_GT(drive.mu_true, 0) << info.id;
    EXPECT_LT(brake.mu_true, 0) << info.id << ": braking pulls the other way";
    EXPECT_GE(drive.utilisation, 0.93) << info.id;
    EXPECT_GE(brake.utilisation, 0.95) << info.id;
    EXPECT_LT(brake.slip_mean, 0) << info.id;
    EXPECT_NEAR(brake.slip_peak, -0.4, 1e-3) << info.id << ": the negative-side peak";
    EXPECT_GT(slip_min, -1.5) << info.id << ": no skid towards a locked wheel (v_R = 1.57 m/s)";
  }
}
