// Steepest Gradient: eq. 8 on a valid slope (slope eq. 11), the guard path when the slip did not
// move, the slip-relative clamp and probe, and the paper preset's base v_slip(k-1).
#include <gtest/gtest.h>

#include <cmath>

#include "control/strategies/sg.h"
#include "tests/strategies/inputs.h"

namespace matbench::control {
namespace {

SteepestGradient::Config unfiltered() {
  auto c = SteepestGradient::Config::table().defaults();
  c.tau_slip_s = 0;  // pass-through filters: the differences are the raw ones
  c.tau_mu_s = 0;
  c.update_s = 0.01;
  c.gain_grow = 1;  // no momentum (it has its own test)
  c.alpha_rel = 0;  // the constant alpha (the relative one has its own test)
  return c;
}

SteepestGradient::Config paper_unfiltered() {
  auto c = unfiltered();
  for (const auto& [name, v] : SteepestGradient::Config::paper_preset()) SteepestGradient::Config::table().set(c, name, v);
  return c;
}

StrategyInput active(double v_slip, double mu) { return test::active_input(v_slip, mu); }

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

TEST(SteepestGradient, ClampsALargeSlopeToStepMaxAndAFractionOfTheSlip) {
  auto c = unfiltered();
  c.alpha = 1.0;
  c.step_max = 0.05;
  c.step_rel = 0.3;
  SteepestGradient sg(c);
  run_interval(sg, active(0.10, 0.40));
  // K = 10 -> a 10 m/s step, clamped to min(0.05, 0.3 * 0.11 = 0.033).
  auto out = run_interval(sg, active(0.11, 0.50));
  EXPECT_NEAR(out.v_slip_ref, 0.11 + 0.033, 1e-9);
  c.step_rel = 0;  // step_max alone
  SteepestGradient sg2(c);
  run_interval(sg2, active(0.10, 0.40));
  out = run_interval(sg2, active(0.11, 0.50));
  EXPECT_NEAR(out.v_slip_ref, 0.11 + 0.05, 1e-9);
}

TEST(SteepestGradient, PaperPresetAddsTheUnclampedStepToThePreviousUpdatesSlip) {
  // Eq. 8 literally: v* = v_slip(k-1) + alpha K. dmu = 0.01, dv = 0.02: K = 0.5; alpha = 0.02:
  // v* = 0.20 + 0.01 = 0.21 m/s (the default adds it to this update's 0.22: 0.23).
  SteepestGradient sg(paper_unfiltered());
  run_interval(sg, active(0.20, 0.50));
  auto out = run_interval(sg, active(0.22, 0.51));
  EXPECT_FALSE(sg.status().guarded);
  EXPECT_NEAR(sg.status().slope, 0.5, 1e-9);
  EXPECT_NEAR(out.v_slip_ref, 0.21, 1e-9);
  // No clamp: alpha = 1, K = 10 -> 0.11 + 10 m/s, only the command limit v_max = 1.5 holds it.
  auto c = paper_unfiltered();
  c.alpha = 1.0;
  SteepestGradient big(c);
  run_interval(big, active(0.10, 0.40));
  out = run_interval(big, active(0.11, 0.50));
  EXPECT_NEAR(out.v_slip_ref, 1.5, 1e-12);
}

TEST(SteepestGradient, PaperPresetHoldsWhereTheSlipDidNotMove) {
  // No guard, no probe: dv = 0 exactly skips the update (no NaN) and the command stays at the
  // base v_slip(k-1) = 0.30, where the default probes.
  SteepestGradient sg(paper_unfiltered());
  run_interval(sg, active(0.30, 0.50));
  const auto out = run_interval(sg, active(0.30, 0.52));
  EXPECT_TRUE(sg.status().guarded);
  EXPECT_NEAR(out.v_slip_ref, 0.30, 1e-12);
}

TEST(SteepestGradient, MomentumGrowsTheStepWhileItsSignRepeatsAndResetsOnAFlip) {
  auto c = unfiltered();
  c.gain_grow = 1.5;
  c.gain_max = 2.0;
  SteepestGradient sg(c);
  run_interval(sg, active(0.20, 0.50));  // dv = 0: probe up by max(0.01, 0.02 * 0.2) = 0.01
  // K = 0.5, alpha K = 0.01, same sign as the initial direction: gain 1.5 -> 0.22 + 0.015.
  auto out = run_interval(sg, active(0.22, 0.51));
  EXPECT_NEAR(sg.status().gain, 1.5, 1e-12);
  EXPECT_NEAR(out.v_slip_ref, 0.235, 1e-9);
  // Again up: gain min(2.25, gain_max 2) = 2 -> 0.24 + 0.02.
  out = run_interval(sg, active(0.24, 0.52));
  EXPECT_NEAR(sg.status().gain, 2.0, 1e-12);
  EXPECT_NEAR(out.v_slip_ref, 0.26, 1e-9);
  // K = -0.5: the sign flips (peak crossed), gain back to 1 -> 0.26 - 0.01.
  out = run_interval(sg, active(0.26, 0.51));
  EXPECT_NEAR(sg.status().gain, 1.0, 1e-12);
  EXPECT_NEAR(out.v_slip_ref, 0.25, 1e-9);
}

TEST(SteepestGradient, BestPointMemoryReturnsToTheBestSlipAndRestartsAfterALargeDrop) {
  auto c = unfiltered();  // update every 10 ms
  c.drop_rel = 0.05;
  c.forget_s = 0.035;   // the fourth update below the best forgets it
  c.restart_drop = 0.3;
  c.restart_rel = 0.5;
  SteepestGradient sg(c);
  run_interval(sg, active(0.20, 0.50));  // best (0.20, 0.50); probe up to 0.21
  auto out = run_interval(sg, active(0.22, 0.51));  // K = 0.5: 0.22 + 0.01; best (0.22, 0.51)
  EXPECT_NEAR(out.v_slip_ref, 0.23, 1e-9);
  EXPECT_NEAR(sg.status().best.mu_best(), 0.51, 1e-12);
  // Peak crossed: mu^ 0.45 < 0.95 * 0.51 = 0.4845, but one update below is not enough: eq. 8,
  // K = -0.06 / 0.08 = -0.75: 0.30 - 0.015.
  out = run_interval(sg, active(0.30, 0.45));
  EXPECT_NEAR(out.v_slip_ref, 0.285, 1e-9);
  EXPECT_FALSE(sg.status().best.returned());
  // Second update below: back to the best slip 0.22 (eq. 8 would hold 0.28: K = 0).
  out = run_interval(sg, active(0.28, 0.45));
  EXPECT_NEAR(out.v_slip_ref, 0.22, 1e-9);
  EXPECT_TRUE(sg.status().best.returned());
  // Third: no second return; eq. 8: K = 0.02 / -0.06 -> 0.22 - 0.02 / 3.
  out = run_interval(sg, active(0.22, 0.47));
  EXPECT_NEAR(out.v_slip_ref, 0.22 - 0.02 / 3, 1e-9);
  // Fourth: 0.04 s >= forget_s: the curve dropped, but by 8 % < restart_drop: no restart, the
  // memory holds the present point (K = 0: the command stays at 0.215).
  out = run_interval(sg, active(0.215, 0.47));
  EXPECT_NEAR(out.v_slip_ref, 0.215, 1e-9);
  EXPECT_EQ(sg.status().best.forgets(), 1);
  EXPECT_NEAR(sg.status().best.mu_best(), 0.47, 1e-12);
  EXPECT_NEAR(sg.status().best.v_best(), 0.215, 1e-12);
  // A large drop, 0.30 < 0.7 * 0.47 = 0.329: a return to 0.215 at the second update, and at the
  // fourth the restart at restart_rel x 0.215 = 0.1075.
  run_interval(sg, active(0.215, 0.30));
  EXPECT_NEAR(run_interval(sg, active(0.215, 0.30)).v_slip_ref, 0.215, 1e-9);
  run_interval(sg, active(0.215, 0.30));
  out = run_interval(sg, active(0.215, 0.30));
  EXPECT_EQ(sg.status().best.forgets(), 2);
  EXPECT_NEAR(out.v_slip_ref, 0.1075, 1e-9);
}

TEST(SteepestGradient, ARiseOfTheCurveScansDownFromTheSettledPeakAndGoesBackToTheBest) {
  auto c = unfiltered();  // update every 10 ms
  c.drop_rel = 0.05;
  c.scan_rise = 0.1;
  c.scan_rel = 0.5;
  c.scan_settle_s = 0.02;  // settled from the third update at one slip
  SteepestGradient sg(c);
  for (int i = 0; i < 4; ++i) run_interval(sg, active(0.6, 0.14));
  EXPECT_EQ(sg.status().best.scans(), 0);
  // 0.40 > 1.1 x 0.14: the command holds 0.6, where the peak was, until the slip is there ...
  EXPECT_NEAR(run_interval(sg, active(0.6, 0.40)).v_slip_ref, 0.6, 1e-9);
  EXPECT_EQ(sg.status().best.scans(), 1);
  // ... which it is: the new curve's first point, and the first step down to 0.3.
  EXPECT_NEAR(run_interval(sg, active(0.6, 0.416)).v_slip_ref, 0.3, 1e-9);
  // Flat: on to 0.15; worse there (0.30 < 0.95 x 0.416): back to the best, (0.3, 0.416).
  EXPECT_NEAR(run_interval(sg, active(0.3, 0.416)).v_slip_ref, 0.15, 1e-9);
  EXPECT_NEAR(run_interval(sg, active(0.15, 0.30)).v_slip_ref, 0.3, 1e-9);
  EXPECT_FALSE(sg.status().best.scanning());
}

TEST(BestPoint, OffAtZeroDropAndRemembersTheMagnitudeOfABrakingMu) {
  BestPoint b;
  EXPECT_EQ(b.update(0.2, 0.5, 0.05, 0.0, 0.5, 0.3), BestPoint::Action::none);
  EXPECT_EQ(b.mu_best(), 0.0);  // off: nothing remembered
  EXPECT_EQ(b.update(0.2, -0.4, 0.05, 0.05, 0.5, 0.3), BestPoint::Action::none);
  EXPECT_NEAR(b.mu_best(), 0.4, 1e-12);
  // The band is 0.95 * 0.4 = 0.38: 0.39 is inside it, 0.37 below; the return needs two updates below.
  EXPECT_EQ(b.update(0.3, -0.39, 0.05, 0.05, 0.5, 0.3), BestPoint::Action::none);
  EXPECT_EQ(b.update(0.3, -0.37, 0.05, 0.05, 0.5, 0.3), BestPoint::Action::none);  // first below
  EXPECT_EQ(b.update(0.3, -0.37, 0.05, 0.05, 0.5, 0.3), BestPoint::Action::back_to_best);
  EXPECT_NEAR(b.v_best(), 0.2, 1e-12);
  // Back within the band: the episode ends; the next one may return again.
  EXPECT_EQ(b.update(0.2, -0.395, 0.05, 0.05, 0.5, 0.3), BestPoint::Action::none);
  EXPECT_FALSE(b.returned());
}

TEST(BestPoint, VerificationUndoesAGoBackThatFindsLessThanTheSlipTheSearchLeft) {
  // Best (0.2, 0.40); band 0.95 * 0.40 = 0.38. The search holds 0.26 when, two updates below
  // (0.37), the memory sends it back to 0.2. One update later 0.35 < 0.37 - 0.01 = 0.36: the
  // curve dropped and rises towards more slip, so the command returns to 0.26 and the memory
  // restarts there with 0.37.
  const BestPoint::Verify v{0.01, false};
  BestPoint b;
  EXPECT_EQ(b.update(0.2, 0.40, 0.05, 0.05, 0.5, 0.3, v, 0.2), BestPoint::Action::none);
  EXPECT_EQ(b.update(0.25, 0.37, 0.05, 0.05, 0.5, 0.3, v, 0.25), BestPoint::Action::none);
  EXPECT_EQ(b.update(0.25, 0.37, 0.05, 0.05, 0.5, 0.3, v, 0.26), BestPoint::Action::back_to_best);
  EXPECT_NEAR(b.target(BestPoint::Action::back_to_best, 0.25, 0.5), 0.2, 1e-12);
  EXPECT_EQ(b.update(0.2, 0.35, 0.05, 0.05, 0.5, 0.3, v, 0.2), BestPoint::Action::undo);
  EXPECT_NEAR(b.target(BestPoint::Action::undo, 0.2, 0.5), 0.26, 1e-12);
  EXPECT_NEAR(b.v_best(), 0.26, 1e-12);
  EXPECT_NEAR(b.mu_best(), 0.37, 1e-12);
  EXPECT_EQ(b.undos(), 1);
  EXPECT_FALSE(b.returned());

  // Within the tolerance (0.365 >= 0.36) the go-back stands, as it does without verification.
  for (const BestPoint::Verify w : {v, BestPoint::Verify{}}) {
    BestPoint c;
    c.update(0.2, 0.40, 0.05, 0.05, 0.5, 0.3, w, 0.2);
    c.update(0.25, 0.37, 0.05, 0.05, 0.5, 0.3, w, 0.25);
    ASSERT_EQ(c.update(0.25, 0.37, 0.05, 0.05, 0.5, 0.3, w, 0.26), BestPoint::Action::back_to_best);
    EXPECT_EQ(c.update(0.2, w.tol < 0 ? 0.30 : 0.365, 0.05, 0.05, 0.5, 0.3, w, 0.2), BestPoint::Action::none);
    EXPECT_EQ(c.undos(), 0);
    EXPECT_NEAR(c.v_best(), 0.2, 1e-12);
  }
}

TEST(BestPoint, RestartsAreVerifiedOnlyWhenAskedTo) {
  // Best (0.3, 0.40); 0.2 is below 0.7 * 0.40 = 0.28, so after forget_s = 0.1 s (two 0.05 s
  // updates) the memory restarts at (0.3, 0.2) and asks for a restart. One update later 0.15 at
  // the restart target is more than 0.01 below 0.2: undone only with restarts = true.
  for (const bool restarts : {false, true}) {
    const BestPoint::Verify v{0.01, restarts};
    BestPoint b;
    b.update(0.3, 0.40, 0.05, 0.05, 0.1, 0.3, v, 0.3);
    b.update(0.3, 0.20, 0.05, 0.05, 0.1, 0.3, v, 0.3);  // first below
    ASSERT_EQ(b.update(0.3, 0.20, 0.05, 0.05, 0.1, 0.3, v, 0.31), BestPoint::Action::restart);
    const BestPoint::Action next = b.update(0.15, 0.15, 0.05, 0.05, 0.1, 0.3, v, 0.15);
    EXPECT_EQ(next, restarts ? BestPoint::Action::undo : BestPoint::Action::none);
    if (restarts) {
      EXPECT_NEAR(b.target(next, 0.15, 0.5), 0.31, 1e-12);
    }
  }
}

TEST(SteepestGradient, WithoutTheMemoryTheCrossingTakesTheEq8Step) {
  auto c = unfiltered();
  c.drop_rel = 0;  // as the paper preset
  SteepestGradient sg(c);
  run_interval(sg, active(0.20, 0.50));
  run_interval(sg, active(0.22, 0.51));
  EXPECT_NEAR(run_interval(sg, active(0.30, 0.45)).v_slip_ref, 0.285, 1e-9);
  EXPECT_EQ(paper_unfiltered().drop_rel, 0.0);
}

TEST(SteepestGradient, RelativeAlphaRaisesTheGainBySlipSquaredOverMu) {
  // alpha = max(0.02, alpha_rel s^2 / mu^ = 0.5 * 0.2^2 / 0.4 = 0.05); K = 0.5 -> step 0.025 m/s.
  auto c = unfiltered();
  c.alpha_rel = 0.5;
  c.step_rel = 0;
  c.step_max = 0;
  SteepestGradient sg(c);
  EXPECT_NEAR(sg.slope_step(0.5, 0.2, 0.4), 0.025, 1e-12);
  EXPECT_NEAR(sg.slope_step(-0.5, 0.2, 0.4), -0.025, 1e-12);
  // At 0.05 m/s: 0.5 * 0.0025 / 0.4 = 0.003 < alpha 0.02, so alpha holds: step 0.01 m/s.
  EXPECT_NEAR(sg.slope_step(0.5, 0.05, 0.4), 0.01, 1e-12);
}

TEST(SteepestGradient, ZeroSlipChangeTakesTheGuardPathWithoutNaN) {
  auto c = unfiltered();
  c.probe_mps = 0.01;
  c.probe_rel = 0.05;
  SteepestGradient sg(c);
  run_interval(sg, active(0.30, 0.50));
  // dv = 0 exactly, dmu != 0: the slope 0.02/0 is not evaluated; probe up (initial direction)
  // by max(0.01, 0.05 * 0.30) = 0.015 m/s.
  const auto out = run_interval(sg, active(0.30, 0.52));
  EXPECT_TRUE(sg.status().guarded);
  EXPECT_TRUE(std::isfinite(out.v_slip_ref));
  EXPECT_TRUE(std::isfinite(out.v_wheel_ref));
  EXPECT_NEAR(out.v_slip_ref, 0.315, 1e-9);
}

TEST(SteepestGradient, GuardPathProbesInTheDirectionOfTheLastValidStep) {
  auto c = unfiltered();
  c.probe_mps = 0.01;
  c.probe_rel = 0.05;
  SteepestGradient sg(c);
  run_interval(sg, active(0.40, 0.55));
  run_interval(sg, active(0.45, 0.54));  // K = -0.2: step down
  EXPECT_EQ(sg.status().direction, -1);
  const auto out = run_interval(sg, active(0.45, 0.54));  // dv = 0: guard, probe down
  EXPECT_TRUE(sg.status().guarded);
  EXPECT_NEAR(out.v_slip_ref, 0.45 - 0.05 * 0.45, 1e-9);  // max(0.01, probe_rel 0.05 * 0.45)
}

// A stiff curve: the torque, not the curve, holds the slip at 0.30 m/s while mu^ rises 0.005 per
// update; every update is guarded (dv = 0). probe 0.01 m/s (probe_rel 0), track_band 0.1.
TEST(SteepestGradient, AGuardedProbeTheSlipHasNotFollowedBuildsOnTheLastCommandWhileMuRises) {
  for (const double lead : {0.0, 0.002}) {
    auto c = unfiltered();
    c.probe_mps = 0.01;
    c.probe_rel = 0;
    c.probe_lead = lead;
    SteepestGradient sg(c);
    run_interval(sg, active(0.30, 0.50));  // first update: the command is the start slip
    double mu = 0.50, cmd = 0;
    for (int k = 1; k <= 14; ++k) {
      mu += 0.005;
      cmd = run_interval(sg, active(0.30, mu)).v_slip_ref;
      ASSERT_TRUE(sg.status().guarded);
      // off: 0.30 + 0.01 each time; on: the last command + 0.01, from 0.31 (the start slip
      // 0.15 is below the slip: not behind it), up to the slip + track_band + probe = 0.41
      const double expected = lead > 0 ? std::min(0.30 + 0.01 * k, 0.41) : 0.31;
      EXPECT_NEAR(cmd, expected, 1e-9) << "probe_lead " << lead << " update " << k;
    }
    // mu^ stops rising (the peak): the base is the measured slip again, within track_band of
    // the last command: on, clamp(0.30, 0.41 - 0.1, 0.41 + 0.1) + 0.01 = 0.32; off, 0.31.
    cmd = run_interval(sg, active(0.30, mu)).v_slip_ref;
    EXPECT_NEAR(cmd, lead > 0 ? 0.32 : 0.31, 1e-9) << "probe_lead " << lead;
  }
}

TEST(SteepestGradient, CommandStaysInsideItsLimits) {
  auto c = unfiltered();
  c.alpha = 10.0;
  c.step_max = 1.0;
  c.step_rel = 0;  // the command limit, not the step clamp, is under test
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
