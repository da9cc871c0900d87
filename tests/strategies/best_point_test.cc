// Best-point memory's scan down after a rise of the curve (control/strategies/best_point.h):
// hand-traced update sequences at dt = 0.05 s, drop_rel 5 %, rise_rel 10 %, scan_rel 0.5, floor
// 0.05 m/s, settle_s 0.1 s (the memory counts as settled from its third update at one slip).
#include <gtest/gtest.h>

#include <random>
#include <utility>

#include "control/strategies/best_point.h"

namespace matbench::control {
namespace {

using A = BestPoint::Action;
constexpr double kDt = 0.05, kDrop = 0.05, kForget = 0.5, kRestartDrop = 0.3;
const BestPoint::Scan kScan{0.1, 0.5, 0.1, 0.05};

A step(BestPoint& b, double v, double mu, const BestPoint::Scan& s = kScan) {
  return b.update(v, mu, kDt, kDrop, kForget, kRestartDrop, {}, v, s);
}

// Four updates at the old peak (0.6 m/s, mu 0.14): settled from the third on.
BestPoint settled_at_old_peak() {
  BestPoint b;
  for (int i = 0; i < 4; ++i) EXPECT_EQ(step(b, 0.6, 0.14), A::none);
  return b;
}

TEST(BestPoint, ARiseOnASettledMemoryScansDownWhileTheCurveIsFlatAndReturnsFromTheFloor) {
  BestPoint b = settled_at_old_peak();
  // 0.40 > 1.1 x 0.14 (the best two updates before, settled): a rise. The scan first holds the
  // slip where the peak was, 0.6 m/s.
  EXPECT_EQ(step(b, 0.6, 0.40), A::scan);
  EXPECT_NEAR(b.target(A::scan, 0.6, 0.5), 0.6, 1e-12);
  EXPECT_TRUE(b.scanning());
  EXPECT_EQ(b.scans(), 1);
  // The slip is there: the memory restarts at this update's point, and the first step is 0.5 x 0.6.
  EXPECT_EQ(step(b, 0.6, 0.416), A::scan);
  EXPECT_NEAR(b.target(A::scan, 0.6, 0.5), 0.3, 1e-12);
  EXPECT_NEAR(b.mu_best(), 0.416, 1e-12);
  // The flat tail: 0.416 >= 0.95 x 0.416, on to 0.15.
  EXPECT_EQ(step(b, 0.3, 0.416), A::scan);
  EXPECT_NEAR(b.target(A::scan, 0.3, 0.5), 0.15, 1e-12);
  // The rising peak: better points are remembered; 0.075, then the floor 0.05 (not 0.0375).
  EXPECT_EQ(step(b, 0.15, 0.45), A::scan);
  EXPECT_NEAR(b.target(A::scan, 0.15, 0.5), 0.075, 1e-12);
  EXPECT_EQ(step(b, 0.075, 0.49), A::scan);
  EXPECT_NEAR(b.target(A::scan, 0.075, 0.5), 0.05, 1e-12);
  // At the floor 0.47 is within the band of 0.49 but the scan has nowhere lower to go: back to
  // the best point seen, (0.075, 0.49).
  EXPECT_EQ(step(b, 0.05, 0.47), A::back_to_best);
  EXPECT_FALSE(b.scanning());
  EXPECT_NEAR(b.target(A::back_to_best, 0.05, 0.5), 0.075, 1e-12);
  EXPECT_NEAR(b.mu_best(), 0.49, 1e-12);
  // The search takes over: the memory settles anew before another rise counts.
  EXPECT_EQ(step(b, 0.075, 0.60), A::none);
  EXPECT_EQ(b.scans(), 1);
}

TEST(BestPoint, AGoBackWithinReachOfTheSearchIsNotAskedForButAScansReturnIs) {
  // No scan. Best point (0.2, 10) (the first update), then mu 9 at slip 0.4 (10 % below, past
  // drop_rel 5 %) with the search's command at v_from = 0.25: the second update below is the
  // go-back, 0.05 m/s = 0.25 x the best slip from the command. reach_rel 0.2 (0.04 m/s): asked
  // for; 0.3 (0.06 m/s): not (none), and it still counts as the episode's one return.
  for (const double reach : {0.2, 0.3}) {
    BestPoint b;
    auto at = [&](double v, double mu) { return b.update(v, mu, kDt, kDrop, kForget, kRestartDrop, {}, 0.25, {}, reach); };
    EXPECT_EQ(at(0.2, 10), A::none);
    EXPECT_EQ(at(0.4, 9), A::none);  // one update below
    EXPECT_EQ(at(0.4, 9), reach < 0.25 ? A::back_to_best : A::none) << reach;
    EXPECT_TRUE(b.returned());
    EXPECT_EQ(at(0.4, 9), A::none) << "once per episode";
  }
  // The scan of the test above ends at the floor with the command at 0.05 m/s and its best point
  // at 0.075, within reach 0.4 (0.03 m/s): the return is asked for all the same.
  BestPoint b = settled_at_old_peak();
  auto at = [&](double v, double mu) { return b.update(v, mu, kDt, kDrop, kForget, kRestartDrop, {}, v, kScan, 0.4); };
  for (const auto& [v, mu] : {std::pair{0.6, 0.40}, {0.6, 0.416}, {0.3, 0.416}, {0.15, 0.45}, {0.075, 0.49}})
    EXPECT_EQ(at(v, mu), A::scan) << v;
  EXPECT_EQ(at(0.05, 0.47), A::back_to_best);
  EXPECT_NEAR(b.target(A::back_to_best, 0.05, 0.5), 0.075, 1e-12);
}

TEST(BestPoint, AScanStopsAtTheFirstWorsePointAndGoesBackToTheBest) {
  BestPoint b = settled_at_old_peak();
  EXPECT_EQ(step(b, 0.6, 0.40), A::scan);  // hold 0.6
  EXPECT_EQ(step(b, 0.6, 0.42), A::scan);  // restart at (0.6, 0.42), step to 0.3
  // The new peak is at this slip or more: 0.30 < 0.95 x 0.42 = 0.399 ends the scan at once.
  EXPECT_EQ(step(b, 0.3, 0.30), A::back_to_best);
  EXPECT_NEAR(b.target(A::back_to_best, 0.3, 0.5), 0.6, 1e-12);
  EXPECT_FALSE(b.scanning());
  EXPECT_TRUE(b.returned());  // the episode below the best is already answered
  EXPECT_EQ(step(b, 0.3, 0.30), A::none);
}

TEST(BestPoint, AScanReadsAPointOnlyOnceTheSlipHasReachedTheCommand) {
  // After the rise the wheel's slip has collapsed (0.1 m/s against the 0.6 the scan holds): it is
  // not read until it is within 20 % of 0.6 (0.48 is, 0.47 would not be).
  BestPoint b = settled_at_old_peak();
  EXPECT_EQ(step(b, 0.6, 0.40), A::scan);
  EXPECT_EQ(step(b, 0.1, 0.50), A::scan);
  EXPECT_NEAR(b.target(A::scan, 0.1, 0.5), 0.6, 1e-12);  // still holding
  EXPECT_EQ(step(b, 0.3, 0.45), A::scan);
  EXPECT_NEAR(b.target(A::scan, 0.3, 0.5), 0.6, 1e-12);
  EXPECT_EQ(step(b, 0.48, 0.42), A::scan);  // read: (0.48, 0.42), step to 0.3
  EXPECT_NEAR(b.v_best(), 0.48, 1e-12);
  EXPECT_NEAR(b.target(A::scan, 0.48, 0.5), 0.3, 1e-12);
  // A slip that never comes back: after kScanWaitS (10 updates) the point is read where it is,
  // the scan ends and the search goes on from there.
  BestPoint c = settled_at_old_peak();
  EXPECT_EQ(step(c, 0.6, 0.40), A::scan);
  for (int i = 0; i < 9; ++i) EXPECT_EQ(step(c, 0.1, 0.30), A::scan) << i;
  EXPECT_EQ(step(c, 0.1, 0.30), A::none);
  EXPECT_FALSE(c.scanning());
  EXPECT_NEAR(c.v_best(), 0.1, 1e-12);
}

TEST(BestPoint, TheInitialClimbIsNoRiseOfTheCurve) {
  // The best point's slip moves more than 20 % per update: never settled, no scan, however
  // steep the climb.
  BestPoint b;
  double v = 0.1, mu = 0.1;
  for (int i = 0; i < 12; ++i, v *= 1.25, mu *= 1.3) EXPECT_EQ(step(b, v, mu), A::none) << i;
  EXPECT_EQ(b.scans(), 0);
}

TEST(BestPoint, AGradualRiseAtOneSlipIsLeftToTheSearch) {
  // +4 % per update: never 10 % above the best of two updates before (1.04^2 = 1.08).
  BestPoint b = settled_at_old_peak();
  double mu = 0.14;
  for (int i = 0; i < 20; ++i) EXPECT_EQ(step(b, 0.6, mu *= 1.04), A::none) << i;
  EXPECT_EQ(b.scans(), 0);
}

TEST(BestPoint, ARiseRightAfterADetectedDropIsNoRise) {
  // A drop forgets the memory (forget_s 0.5 s: the eleventh update below, the sum of ten 0.05 s
  // being a hair short of 0.5): the settling starts again.
  BestPoint b = settled_at_old_peak();
  for (int i = 0; i < 11; ++i) step(b, 0.6, 0.10);
  EXPECT_EQ(b.forgets(), 1);
  EXPECT_EQ(step(b, 0.6, 0.14), A::none);  // back up by 40 %: the memory had not settled
  EXPECT_EQ(b.scans(), 0);
}

TEST(BestPoint, ScanOffGivesTheSameActionsAsWithout) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> vs(0.05, 1.0), mus(0.0, 0.6);
  BestPoint with_off, without;
  for (int i = 0; i < 2000; ++i) {
    // Runs of a few updates at one point, so that the memory settles and rises happen.
    const double v = vs(rng), mu = mus(rng);
    for (int k = 0; k < 4; ++k) {
      const A a = with_off.update(v, mu, kDt, kDrop, kForget, kRestartDrop, {}, v, BestPoint::Scan{});
      ASSERT_EQ(a, without.update(v, mu, kDt, kDrop, kForget, kRestartDrop, {}, v));
      ASSERT_EQ(with_off.target(a, v, 0.5), without.target(a, v, 0.5));
    }
  }
  EXPECT_EQ(with_off.scans(), 0);
}

}  // namespace
}  // namespace matbench::control
