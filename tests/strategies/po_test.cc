// Perturb & Observe: the search logic flips from a_1 to a_0 on a torque drop larger than the
// threshold and back after one perturbation period; the reference integrates a_W +- da.
#include <gtest/gtest.h>

#include "control/strategies/po.h"

namespace matbench::control {
namespace {

PerturbObserve::Config cfg() {
  auto c = PerturbObserve::Config::table().defaults();
  c.delta_a = 0.5;
  c.period_s = 0.1;
  c.threshold_Nm = 0.1;
  c.tau_torque_s = 0;  // compare the raw estimate
  c.lead_max = 0.1;
  c.lead_idle = 0.05;
  return c;
}

StrategyInput in(double torque, bool active = true) {
  StrategyInput s;
  s.active = active;
  s.v_wheel = 2.0;
  s.v_roller = 1.6;
  s.a_wheel = 0;
  s.torque_est = torque;
  return s;
}

TEST(PerturbObserve, InactiveLeadsTheWheelByLeadIdle) {
  PerturbObserve po(cfg());
  const auto out = po.step(in(5.0, false));
  EXPECT_NEAR(out.v_wheel_ref, 2.05, 1e-12);
  EXPECT_NEAR(out.v_slip_ref, 0.45, 1e-12);
}

TEST(PerturbObserve, AcceleratesWhileTheTorqueDoesNotDrop) {
  PerturbObserve po(cfg());
  po.step(in(5.0, false));
  // a_W = 0, a_1 = +0.5 m/s^2: v*_W grows 0.5e-3 m/s per period from 2.05.
  StrategyOutput out;
  for (int k = 0; k < 40; ++k) out = po.step(in(5.0 + 0.001 * k));
  EXPECT_TRUE(po.status().accelerating);
  EXPECT_NEAR(out.v_wheel_ref, 2.05 + 40 * 0.5e-3, 1e-9);
}

TEST(PerturbObserve, SwitchesToA0OnATorqueDropAboveTheThresholdAndBackAfterOnePeriod) {
  PerturbObserve po(cfg());
  po.step(in(5.0, false));
  for (int k = 0; k < 20; ++k) po.step(in(5.0));
  po.step(in(4.95));  // drop 0.05 < 0.1: still a_1
  EXPECT_TRUE(po.status().accelerating);
  const double before = po.step(in(4.95)).v_wheel_ref;
  const auto out = po.step(in(4.85));  // T_max - T_now = 0.15 > 0.1: a_0
  EXPECT_FALSE(po.status().accelerating);
  EXPECT_NEAR(out.v_wheel_ref, before - 0.5e-3, 1e-9);  // a_0 = a_W - da
  // a_0 is held for one perturbation period (100 periods), even if the torque recovers.
  for (int k = 0; k < 99; ++k) po.step(in(5.0));
  EXPECT_FALSE(po.status().accelerating);
  po.step(in(5.0));
  EXPECT_TRUE(po.status().accelerating);
}

TEST(PerturbObserve, ASlowTorqueDeclineWithinOnePeriodBelowTheThresholdKeepsA1) {
  PerturbObserve po(cfg());
  po.step(in(5.0, false));
  // -0.05 N*m per 100 ms: T_max is re-armed each period, so the drop never exceeds 0.1.
  for (int k = 0; k < 1000; ++k) {
    po.step(in(5.0 - 0.0005 * k));
    ASSERT_TRUE(po.status().accelerating) << k;
  }
}

TEST(PerturbObserve, ReferenceStaysWithinLeadMaxOfTheWheel) {
  PerturbObserve po(cfg());
  po.step(in(5.0, false));
  StrategyOutput out;
  for (int k = 0; k < 2000; ++k) out = po.step(in(5.0));  // 1 s of a_1: +0.5 m/s unbounded
  EXPECT_NEAR(out.v_wheel_ref, 2.0 + 0.1, 1e-12);
}

}  // namespace
}  // namespace matbench::control
