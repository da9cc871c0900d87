// Learned ceiling after a runaway (control/strategies/runaway_ceiling.h): hand-traced periods at
// dt = 1 ms, hold 2 s, margin 0.1, jump 0.05 m/s, jump_rel 0.25. A runaway is the slip more than
// max(0.05, 0.25 x tracked) above the last tracked point (slip not more than 0.025 m/s above the
// command; the lower of command and slip is remembered).
#include <gtest/gtest.h>

#include <cmath>

#include "control/strategies/runaway_ceiling.h"

namespace matbench::control {
namespace {

constexpr double kDt = 0.001, kHold = 2.0, kMargin = 0.1, kJump = 0.05, kJumpRel = 0.25;

double step(RunawayCeiling& c, double v_slip, double v_cmd, double dt = kDt) {
  return c.step(v_slip, v_cmd, dt, kHold, kMargin, kJump, kJumpRel);
}

// The wheel tracks 0.06 m/s, then runs to 0.5 m/s while the command stays there.
void run_away_at(RunawayCeiling& c, double v_cmd) {
  step(c, v_cmd + 0.002, v_cmd);  // tracked
  step(c, v_cmd + 0.04, v_cmd);  // 0.04 above: neither tracked nor a runaway
  step(c, 0.5, v_cmd);           // 0.44 > max(0.05, 0.25 v_cmd) above: a runaway
}

TEST(RunawayCeiling, ASecondRunawayAtTheSameCommandCapsItAndTheHoldReleasesIt) {
  RunawayCeiling c;
  run_away_at(c, 0.06);
  EXPECT_EQ(c.runaways(), 1);
  EXPECT_TRUE(std::isinf(c.cap()));  // one runaway is a candidate only (a drop runs away once)
  run_away_at(c, 0.064);             // within 25 % of 0.06: confirmed
  EXPECT_EQ(c.runaways(), 2);
  EXPECT_NEAR(c.cap(), 0.9 * 0.06, 1e-12);  // (1 - margin) x the lower of the two commands
  // Held 2 s after the last runaway: 1.997 s after it still there, 0.01 s later released.
  EXPECT_NEAR(step(c, 0.054, 0.054, 1.999 - 2 * kDt), 0.054, 1e-12);
  EXPECT_TRUE(std::isinf(step(c, 0.054, 0.054, 0.01)));
}

TEST(RunawayCeiling, ARunawayUnderTheCeilingLowersItAgain) {
  RunawayCeiling c;
  run_away_at(c, 0.06);
  run_away_at(c, 0.06);
  ASSERT_NEAR(c.cap(), 0.054, 1e-12);
  run_away_at(c, 0.054);  // still past the peak: one more step down, no confirmation needed
  EXPECT_NEAR(c.cap(), 0.9 * 0.054, 1e-12);
}

TEST(RunawayCeiling, RunawaysAtDifferentCommandsOrAJumpOfTheCommandAreNoCeiling) {
  RunawayCeiling c;
  run_away_at(c, 0.2);   // a drop of the curve at the old peak's slip
  run_away_at(c, 0.3);   // the new curve's: 0.3 is 50 % from 0.2, a new candidate
  EXPECT_TRUE(std::isinf(c.cap()));
  // The command jumping down (a go-back, a restart lower) leaves the slip above it, but the
  // last tracked command is where the wheel still is: no runaway.
  RunawayCeiling d;
  step(d, 0.4, 0.4);
  for (int i = 0; i < 100; ++i) step(d, 0.4 - 0.002 * i, 0.2);
  EXPECT_EQ(d.runaways(), 0);
  // A slip 0.04 above a tracked 0.3 (< 0.25 x 0.3 = 0.075): the plateaus' wander, no runaway.
  step(d, 0.3, 0.3);
  step(d, 0.37, 0.3);
  EXPECT_EQ(d.runaways(), 0);
}

TEST(RunawayCeiling, TheLowerOfCommandAndSlipIsRememberedAndAReleaseForgetsIt) {
  RunawayCeiling c;
  // P&O's command leads the slip by the PI error: tracked at 0.1 m/s commanded, 0.06 measured.
  for (int i = 0; i < 2; ++i) {
    step(c, 0.06, 0.1);
    step(c, 0.5, 0.1);  // 0.4 above 0.06: a runaway
  }
  EXPECT_NEAR(c.cap(), 0.9 * 0.06, 1e-12);
  c.release();  // the strategy's memory restarted after a large drop
  EXPECT_TRUE(std::isinf(c.cap()));
  run_away_at(c, 0.06);  // and the candidate went with it: one runaway is no ceiling again
  EXPECT_TRUE(std::isinf(c.cap()));
}

// The level at the last runaway (track_level after each step) against a detected change's level.
TEST(RunawayCeiling, ADropBelowTheShareOfTheLastRunawaysLevelReleasesItAndASmallerOneDoesNot) {
  RunawayCeiling c;
  EXPECT_FALSE(c.release_below(0.0, 0.7));  // no runaway yet: nothing to release
  run_away_at(c, 0.06);
  c.track_level(10.0);  // the runaway's period: its level is kept
  run_away_at(c, 0.06);
  c.track_level(-9.5);  // braking reads |level|: the second runaway's 9.5
  c.track_level(6.0);   // later periods do not move it (no new runaway)
  ASSERT_NEAR(c.cap(), 0.054, 1e-12);
  EXPECT_FALSE(c.release_below(6.7, 0.7));  // 6.7 >= 0.7 x 9.5 = 6.65: the cap stays
  EXPECT_NEAR(c.cap(), 0.054, 1e-12);
  EXPECT_TRUE(c.release_below(-6.6, 0.7));  // |-6.6| < 6.65: released
  EXPECT_TRUE(std::isinf(c.cap()));
}

TEST(RunawayCeiling, HoldZeroIsOff) {
  RunawayCeiling c;
  for (int i = 0; i < 3; ++i) {
    c.step(0.06, 0.06, kDt, 0.0, kMargin, kJump, kJumpRel);
    c.step(0.5, 0.06, kDt, 0.0, kMargin, kJump, kJumpRel);
  }
  EXPECT_EQ(c.runaways(), 0);
  EXPECT_TRUE(std::isinf(c.cap()));
}

}  // namespace
}  // namespace matbench::control
