// Steepest Gradient: eq. 11 on a valid slope, and the guard path when the slip did not move.
#include <gtest/gtest.h>

#include <cmath>

#include "control/strategies/sg.h"

namespace matbench::control {
namespace {

SteepestGradient::Config unfiltered() {
  auto c = SteepestGradient::Config::table().defaults();
  c.tau_slip_s = 0;  // pass-through filters: the differences are the raw ones
  c.tau_mu_s = 0;
  c.update_s = 0.01;
  return c;
}

StrategyInput active(double v_slip, double mu) {
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.5;
  in.v_slip = v_slip;
  in.v_wheel = 1.5 + v_slip;
  in.mu_hat = mu;
  return in;
}

// Runs one update interval (10 periods of 1 ms) at constant inputs.
StrategyOutput run_interval(SteepestGradient& sg, const StrategyInput& in) {
  StrategyOutput out;
  for (int k = 0; k < 10; ++k) out = sg.step(in);
  return out;
}

TEST(SteepestGradient, StepsByAlphaTimesTheSlopeFromTheMeasuredSlip) {
  auto c = unfiltered();
  c.alpha = 0.02;
  c.step_max = 0.05;
  SteepestGradient sg(c);
  run_interval(sg, active(0.20, 0.50));
  // dmu = 0.01, dv = 0.02: K = 0.5 /(m/s); v* = 0.22 + 0.02 * 0.5 = 0.23 m/s.
  const auto out = run_interval(sg, active(0.22, 0.51));
  EXPECT_FALSE(sg.status().guarded);
  EXPECT_NEAR(sg.status().slope, 0.5, 1e-9);
  EXPECT_NEAR(out.v_slip_ref, 0.23, 1e-9);
  EXPECT_NEAR(out.v_wheel_ref, 1.5 + 0.23, 1e-9);
}

TEST(SteepestGradient, ClampsALargeSlopeToStepMax) {
  auto c = unfiltered();
  c.alpha = 1.0;
  c.step_max = 0.05;
  SteepestGradient sg(c);
  run_interval(sg, active(0.10, 0.40));
  const auto out = run_interval(sg, active(0.11, 0.50));  // K = 10 -> 10 m/s step, clamped
  EXPECT_NEAR(out.v_slip_ref, 0.11 + 0.05, 1e-9);
}

TEST(SteepestGradient, ZeroSlipChangeTakesTheGuardPathWithoutNaN) {
  auto c = unfiltered();
  c.probe_mps = 0.01;
  SteepestGradient sg(c);
  run_interval(sg, active(0.30, 0.50));
  // dv = 0 exactly, dmu != 0: the slope 0.02/0 is not evaluated; probe +0.01 (initial direction).
  const auto out = run_interval(sg, active(0.30, 0.52));
  EXPECT_TRUE(sg.status().guarded);
  EXPECT_TRUE(std::isfinite(out.v_slip_ref));
  EXPECT_TRUE(std::isfinite(out.v_wheel_ref));
  EXPECT_NEAR(out.v_slip_ref, 0.31, 1e-9);
}

TEST(SteepestGradient, GuardPathProbesInTheDirectionOfTheLastValidStep) {
  auto c = unfiltered();
  c.probe_mps = 0.01;
  SteepestGradient sg(c);
  run_interval(sg, active(0.40, 0.55));
  run_interval(sg, active(0.45, 0.54));  // K = -0.2: step down
  EXPECT_EQ(sg.status().direction, -1);
  const auto out = run_interval(sg, active(0.45, 0.54));  // dv = 0: guard, probe down
  EXPECT_TRUE(sg.status().guarded);
  EXPECT_NEAR(out.v_slip_ref, 0.44, 1e-9);
}

TEST(SteepestGradient, CommandStaysInsideItsLimits) {
  auto c = unfiltered();
  c.alpha = 10.0;
  c.step_max = 1.0;
  c.v_max = 0.6;
  SteepestGradient sg(c);
  run_interval(sg, active(0.50, 0.1));
  const auto out = run_interval(sg, active(0.55, 0.6));  // K = 10 -> far beyond v_max
  EXPECT_NEAR(out.v_slip_ref, 0.6, 1e-12);
}

TEST(SteepestGradient, InactiveOutputsTheStartSlipOverTheRoller) {
  SteepestGradient sg(SteepestGradient::Config::table().defaults());
  StrategyInput in;
  in.v_roller = 1.571;
  const auto out = sg.step(in);
  EXPECT_NEAR(out.v_slip_ref, 0.15, 1e-12);
  EXPECT_NEAR(out.v_wheel_ref, 1.571 + 0.15, 1e-12);
}

}  // namespace
}  // namespace matbench::control
