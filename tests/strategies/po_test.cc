// Perturb & Observe: the search logic flips from a_1 to a_0 on a torque drop larger than the
// threshold and back on the next drop after the minimum dwell; the reference integrates
// a_W +- da within its bounds around the wheel speed.
#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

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
  c.lag_max = 0.3;
  c.lead_idle = 0.05;
  c.tau_accel_s = 0;  // a_W passes through
  c.delta_a_rel = 0;  // constant da (the relative step has its own tests)
  c.drop_rel = 0;     // no best-point memory (it has its own test)
  return c;
}

PerturbObserve::Config paper() {
  auto c = PerturbObserve::Config::table().defaults();
  for (const auto& [name, v] : PerturbObserve::Config::paper_preset()) PerturbObserve::Config::table().set(c, name, v);
  return c;
}

StrategyInput in(double torque, bool active = true) {
  StrategyInput s;
  s.active = active;
  s.v_wheel = 2.0;
  s.v_roller = 1.6;
  s.v_slip = s.v_wheel - s.v_roller;  // 0.4 m/s: well above the stall detection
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

TEST(PerturbObserve, SwitchesToA0OnATorqueDropAboveTheThresholdAndBackOnTheNextDrop) {
  PerturbObserve po(cfg());
  po.step(in(5.0, false));
  for (int k = 0; k < 200; ++k) po.step(in(5.0));  // longer than the 0.1 s dwell
  po.step(in(4.95));  // drop 0.05 < 0.1: still a_1
  EXPECT_TRUE(po.status().accelerating);
  const double before = po.step(in(4.95)).v_wheel_ref;
  const auto out = po.step(in(4.85));  // T_max - T_now = 0.15 > 0.1: a_0
  EXPECT_FALSE(po.status().accelerating);
  EXPECT_NEAR(out.v_wheel_ref, before - 0.5e-3, 1e-9);  // a_0 = a_W - da
  // Within the dwell (one perturbation period) a further drop does not reverse again.
  for (int k = 0; k < 50; ++k) po.step(in(4.5));
  EXPECT_FALSE(po.status().accelerating);
  // T_max restarted at 4.85 on the reversal; the torque rising under a_0 keeps a_0 ...
  for (int k = 0; k < 100; ++k) po.step(in(4.5 + 0.01 * k));
  EXPECT_FALSE(po.status().accelerating);
  // ... and a drop of more than 0.1 below the new maximum (5.49) after the dwell flips to a_1.
  po.step(in(5.45));
  EXPECT_FALSE(po.status().accelerating);
  po.step(in(5.35));
  EXPECT_TRUE(po.status().accelerating);
}

TEST(PerturbObserve, ARisingTorqueKeepsThePerturbationGoing) {
  PerturbObserve po(cfg());
  po.step(in(5.0, false));
  for (int k = 0; k < 1000; ++k) {
    po.step(in(5.0 + 0.001 * k));
    ASSERT_TRUE(po.status().accelerating) << k;
  }
}

TEST(PerturbObserve, ReferenceMayLagTheWheelByAtMostLagMax) {
  PerturbObserve po(cfg());
  po.step(in(5.0, false));
  for (int k = 0; k < 200; ++k) po.step(in(5.0));
  po.step(in(4.0));  // a_0 from now on
  StrategyOutput out;
  for (int k = 0; k < 3000; ++k) out = po.step(in(4.0));  // 1.5 m/s of a_0 unbounded
  EXPECT_FALSE(po.status().accelerating);
  EXPECT_NEAR(out.v_wheel_ref, 2.0 - 0.3, 1e-12);
}

TEST(PerturbObserve, CurrentAccelerationFollowsTheWheelButHoldsThroughSlipTransients) {
  auto c = cfg();
  c.tau_accel_s = 0;  // no low-pass: a_W is the last accepted wheel acceleration
  c.accel_max = 1.0;
  c.lead_max = 2.0;
  PerturbObserve po(c);
  po.step(in(5.0, false));
  auto s = in(5.0);
  s.a_wheel = 0.8;  // a vehicle acceleration: followed, a_1 = 0.8 + 0.5 m/s^2
  double v0 = po.step(s).v_wheel_ref;
  double v1 = po.step(s).v_wheel_ref;
  EXPECT_NEAR(v1 - v0, (0.8 + 0.5) * 1e-3, 1e-12);
  s.a_wheel = 8.0;  // a wheel running away (> accel_max): a_W holds 0.8, not 8 nor the clamp 1
  v0 = po.step(s).v_wheel_ref;
  v1 = po.step(s).v_wheel_ref;
  EXPECT_NEAR(v1 - v0, (0.8 + 0.5) * 1e-3, 1e-12);
}

TEST(PerturbObserve, ReferenceStaysWithinLeadMaxOfTheWheel) {
  PerturbObserve po(cfg());
  po.step(in(5.0, false));
  StrategyOutput out;
  for (int k = 0; k < 2000; ++k) out = po.step(in(5.0));  // 1 s of a_1: +0.5 m/s unbounded
  EXPECT_NEAR(out.v_wheel_ref, 2.0 + 0.1, 1e-12);
}

}  // namespace
TEST(PerturbObserve, AStalledA0ReversesToA1AndClimbsAtDeltaAWhateverTheAccelerationReads) {
  // Under a_0 the slip has reached 0.01 m/s (< stall_slip_mps 0.03) and the torque is flat: no
  // torque drop would ever reverse it. After the 0.1 s dwell the stall detection flips to a_1;
  // with a_W = -0.8 m/s^2 the command still climbs at +da = 0.5 m/s^2, and a torque "drop" of
  // noise (0.2 N*m) does not flip it back while stalled.
  PerturbObserve po(cfg());
  po.step(in(5.0));
  for (int k = 0; k < 110; ++k) po.step(in(k < 100 ? 5.0 + 0.01 * k : 4.0));  // rise, then a drop: a_0
  ASSERT_FALSE(po.status().accelerating);
  StrategyInput s = in(0.2);
  s.v_wheel = 1.61;
  s.v_slip = 0.01;
  s.a_wheel = -0.8;
  int k = 0;
  while (!po.status().accelerating && k < 200) {
    po.step(s);
    ++k;
  }
  EXPECT_TRUE(po.status().accelerating);
  EXPECT_LE(k, 101) << "within one perturbation period";
  const double before = po.step(s).v_wheel_ref;
  s.torque_est = 0.0;  // a 0.2 N*m drop: noise of a stalled wheel
  double ref = before;
  for (int i = 0; i < 150; ++i) ref = po.step(s).v_wheel_ref;
  EXPECT_TRUE(po.status().accelerating);
  EXPECT_NEAR(ref, std::min(before + 150 * 0.5e-3, s.v_wheel + 0.1), 1e-9) << "+da, bounded by lead_max";
}

TEST(PerturbObserve, StepIsRelativeToTheSlipWithinItsFloorAndCeiling) {
  // da = delta_a_rel |v_slip| = 2 * 0.15 = 0.3 m/s^2 inside [0.2, 0.5]: v*_W climbs 0.3e-3 m/s
  // per 1 ms period; at 0.05 m/s of slip the floor 0.2 applies, at 0.4 m/s the ceiling 0.5.
  for (const auto& [slip, da] : {std::pair{0.15, 0.3}, std::pair{0.05, 0.2}, std::pair{0.4, 0.5}}) {
    auto c = cfg();
    c.delta_a_rel = 2.0;
    c.delta_a_min = 0.2;
    c.delta_a = 0.5;
    c.stall_slip_mps = 0.0;
    c.lead_max = 1.0;
    PerturbObserve po(c);
    StrategyInput s = in(5.0, false);
    s.v_wheel = 1.6 + slip;
    s.v_slip = slip;
    const double start = po.step(s).v_wheel_ref;
    s.active = true;
    StrategyOutput out;
    for (int k = 0; k < 20; ++k) {
      s.torque_est = 5.0 + 0.001 * k;  // rising: a_1 throughout
      out = po.step(s);
    }
    EXPECT_NEAR(out.v_wheel_ref, start + 20 * da * 1e-3, 1e-9) << "slip " << slip;
  }
}

TEST(PerturbObserve, PaperPresetIntegratesWithoutBoundsAndTakesTheAccelerationAsItComes) {
  // Paper preset: constant da = 0.5, a_W = in.a_wheel (no low-pass, clamp 10), no lead bound.
  // 1 s of a_1 with a_W = 0.8 m/s^2 moves v*_W by (0.8 + 0.5) * 1 = 1.3 m/s, where the
  // default bound would stop it 0.2 m/s above the wheel.
  PerturbObserve po(paper());
  StrategyInput s = in(5.0, false);
  s.a_wheel = 0.8;
  const double start = po.step(s).v_wheel_ref;
  s.active = true;
  StrategyOutput out;
  for (int k = 0; k < 1000; ++k) {
    s.torque_est = 5.0 + 0.001 * k;
    out = po.step(s);
  }
  EXPECT_TRUE(po.status().accelerating);
  EXPECT_NEAR(out.v_wheel_ref, start + 1000 * 1.3e-3, 1e-9);
  PerturbObserve def(PerturbObserve::Config::table().defaults());
  def.step(in(5.0, false));
  for (int k = 0; k < 1000; ++k) out = def.step(in(5.0 + 0.001 * k));
  EXPECT_NEAR(out.v_wheel_ref, 2.0 + 0.2, 1e-12) << "default: bounded by lead_max";
}

// The memory tests' set-up: drop_rel 5 %, forget_s 0.3 s, restart_drop 30 % at restart_rel 0.5,
// no scan after a rise, a_W = 0, and a threshold the search never reaches (drops <= 6 N*m), so only the memory moves
// v*_W against the search's steady a_1.
PerturbObserve::Config memory_cfg(double back_min_rel) {
  auto c = cfg();
  c.drop_rel = 0.05;
  c.forget_s = 0.3;
  c.restart_drop = 0.3;
  c.restart_rel = 0.5;
  c.back_min_rel = back_min_rel;
  c.scan_rise = 0;  // no scan after a rise (it has its battery test)
  c.accel_max = 0;
  c.threshold_Nm = 10;
  return c;
}

// Slip `slip` [m/s] over the roller at 1.6 m/s with torque estimate `torque` [N*m].
StrategyInput at_slip(double slip, double torque) {
  StrategyInput s = in(torque);
  s.v_wheel = 1.6 + slip;
  s.v_slip = slip;
  return s;
}

TEST(PerturbObserve, BestPointMemoryGoesBackToTheBestSlipThenRestartsLowerAfterALargeDrop) {
  // Period 0.1 s, the memory read once per period. 0.5 s at slip 0.2 m/s and 10 N*m: the best
  // point is (|v_slip| over one period = 0.2, 10). Then slip 0.4 at 9 N*m (10 % below, past
  // drop_rel 5 %): the second update below sends v*_W to v_R + 0.2 = 1.8 m/s (inside the bound
  // [v_W - 0.3, v_W + 0.1] = [1.7, 2.1]) once. At forget_s = 0.3 s below, the drop of 10 % is
  // under restart_drop 30 %: the memory restarts there without moving v*_W. Then 4 N*m (56 %
  // below the new best of 9): back to 0.4 at the 2nd update (v*_W = 2.0), restart at the 3rd at
  // restart_rel 0.5 x 0.4: v*_W = 1.6 + 0.2 = 1.8 under a_1.
  PerturbObserve po(memory_cfg(0));  // every go-back is made (the skip has its own test)
  for (int k = 0; k < 500; ++k) po.step(at_slip(0.2, 10.0));
  EXPECT_NEAR(po.status().best.mu_best(), 10.0, 1e-9);
  EXPECT_NEAR(po.status().best.v_best(), 0.2, 1e-3);
  std::vector<double> refs;
  for (int k = 0; k < 300; ++k) refs.push_back(po.step(at_slip(0.4, 9.0)).v_wheel_ref);
  // Updates at 0.1 and 0.2 s after the change: the return is at the second (index 199 +- 1).
  // (a_1 moves v*_W by 0.5e-3 m/s per period: a drop of more than 0.02 is the memory.)
  auto drops = [](const std::vector<double>& r) {
    std::vector<int> at;
    for (int k = 1; k < static_cast<int>(r.size()); ++k)
      if (r[k] < r[k - 1] - 0.02) at.push_back(k);
    return at;
  };
  const auto d1 = drops(refs);
  ASSERT_EQ(d1.size(), 1u);  // once
  const int jump = d1[0];
  ASSERT_GE(jump, 198);
  ASSERT_LE(jump, 200);
  EXPECT_NEAR(refs[jump], 1.6 + 0.2, 2e-3);
  EXPECT_EQ(po.status().best.forgets(), 1);  // at 0.3 s: the memory restarted at (0.4, 9)
  EXPECT_NEAR(po.status().best.mu_best(), 9.0, 1e-9);
  std::vector<double> refs2;
  for (int k = 0; k < 300; ++k) refs2.push_back(po.step(at_slip(0.4, 4.0)).v_wheel_ref);
  EXPECT_EQ(po.status().best.forgets(), 2);
  EXPECT_TRUE(po.status().accelerating);
  // Back to the best (0.39 m/s, where the memory restarted: v*_W = 1.99, a rise, not a
  // drop), then the restart at the 3rd update below sets v*_W = 1.6 + 0.5 x 0.4 = 1.8.
  const auto d2 = drops(refs2);
  ASSERT_EQ(d2.size(), 1u);
  EXPECT_NEAR(d2[0], 299, 1.5);
  EXPECT_NEAR(refs2[d2[0]], 1.8, 2e-3);
}

TEST(PerturbObserve, AGoBackWithinBackMinRelOfTheCommandIsLeftToTheSearch) {
  // As above: v*_W starts at its lower bound v_W - lag_max = 1.5 m/s and climbs at a_1 = 0.5 m/s^2
  // (0.5e-3 m/s per 1 ms step after the first, which sets the bound): 1.5 + 499 x 0.5e-3 = 1.7495
  // after the 0.5 s at slip 0.2 (best point 0.2 m/s, 10 N*m), 1.849 at the step before the second
  // update below after the drop to 9 N*m (199 steps later). The command is then 1.849 - 1.6 =
  // 0.249 m/s, 0.049 m/s = 0.245 x the best point's slip from it: a go-back is made at
  // back_min_rel 0.2 (0.04 m/s) and left to the search at 0.3 (0.06 m/s).
  auto run = [](double back_min_rel) {
    PerturbObserve po(memory_cfg(back_min_rel));
    for (int k = 0; k < 500; ++k) po.step(at_slip(0.2, 10.0));
    std::vector<double> refs;
    for (int k = 0; k < 250; ++k) refs.push_back(po.step(at_slip(0.4, 9.0)).v_wheel_ref);
    return refs;
  };
  const auto made = run(0.2);
  const auto left = run(0.3);
  EXPECT_NEAR(made[198], 1.849, 1e-9);
  EXPECT_NEAR(left[198], 1.849, 1e-9);
  int jump = -1;
  for (int k = 1; k < static_cast<int>(made.size()); ++k)
    if (made[k] < made[k - 1] - 0.02) jump = k;
  ASSERT_GE(jump, 198);
  ASSERT_LE(jump, 200);
  EXPECT_NEAR(made[jump], 1.6 + 0.2, 2e-3);  // back to the best point's slip
  for (int k = 1; k < static_cast<int>(left.size()); ++k)
    ASSERT_NEAR(left[k] - left[k - 1], 0.5e-3, 1e-9) << "step " << k << ": the search's a_1 only";
  EXPECT_NEAR(left.back(), 1.7495 + 250 * 0.5e-3, 1e-9);
}

TEST(PerturbObserve, ThePaperPresetHasNoMemory) {
  PerturbObserve po(paper());
  for (int k = 0; k < 500; ++k) po.step(in(10.0));
  for (int k = 0; k < 500; ++k) po.step(in(5.0));
  EXPECT_EQ(po.status().best.forgets(), 0);
  EXPECT_EQ(po.status().best.mu_best(), 0.0);
}

}  // namespace matbench::control
