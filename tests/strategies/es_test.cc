// Extremum seeking: the dither, its demodulation and the integrator on a static map mu(v)
// (a perfect slip loop: the measured slip is the command), and its configuration checks.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "control/strategies/es.h"
#include "control/strategy.h"

namespace matbench::control {
namespace {

//! Runs `seconds` of 1 ms periods on the map; returns the centre v^ at the end.
double run_on(ExtremumSeeking& es, const std::function<double(double)>& mu, double seconds, double* v_cmd = nullptr) {
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.5;
  double v = es.status().v_centre;
  for (int k = 0; k < static_cast<int>(seconds * 1000); ++k) {
    in.v_slip = v;
    in.v_wheel = 1.5 + v;
    in.mu_hat = mu(v);
    const auto out = es.step(in);
    EXPECT_NEAR(out.v_wheel_ref, 1.5 + out.v_slip_ref, 1e-12);
    v = out.v_slip_ref;
  }
  if (v_cmd) *v_cmd = v;
  return es.status().v_centre;
}

// Parabola with its peak mu_p at v_p: mu = mu_p (1 - ((v - v_p) / v_p)^2).
std::function<double(double)> parabola(double mu_p, double v_p) {
  return [=](double v) { return mu_p * (1 - (v - v_p) * (v - v_p) / (v_p * v_p)); };
}

}  // namespace

TEST(ExtremumSeeking, ClimbsToThePeakOfAStaticMapAndDithersAroundIt) {
  ExtremumSeeking es(ExtremumSeeking::Config::table().defaults());
  const double v = run_on(es, parabola(0.5, 0.3), 8.0);
  EXPECT_NEAR(v, 0.3, 0.015);
  // Dither amplitude a_rel v^ = 0.1 * 0.3 = 0.03 m/s.
  EXPECT_NEAR(es.status().amplitude, 0.03, 0.002);
}

TEST(ExtremumSeeking, TheSameRelativeDynamicsServeAPeakTenTimesLowerAndAtAnotherSlip) {
  // Peak mu 0.05 at 0.6 m/s: the slope is normalised by mu and v^2, so it gets there too.
  ExtremumSeeking es(ExtremumSeeking::Config::table().defaults());
  EXPECT_NEAR(run_on(es, parabola(0.05, 0.6), 10.0), 0.6, 0.03);
}

TEST(ExtremumSeeking, FollowsTheCurveUpAndDownWithoutAReset) {
  ExtremumSeeking es(ExtremumSeeking::Config::table().defaults());
  EXPECT_NEAR(run_on(es, parabola(0.3, 0.2), 6.0), 0.2, 0.015);
  EXPECT_NEAR(run_on(es, parabola(0.6, 0.5), 6.0), 0.5, 0.03) << "adhesion up, peak at more slip";
  EXPECT_NEAR(run_on(es, parabola(0.1, 0.1), 6.0), 0.1, 0.01) << "adhesion down, peak at less slip";
}

TEST(ExtremumSeeking, TheSlopeEstimateHasTheSignOfTheCurvesSlope) {
  // On a straight line mu = 0.2 + 0.5 v the relative slope is 0.5 / mu > 0 everywhere, so v^
  // only rises (bounded by rate_max); on mu = 0.8 - 0.5 v it only falls.
  auto cfg = ExtremumSeeking::Config::table().defaults();
  ExtremumSeeking up(cfg), down(cfg);
  run_on(up, [](double v) { return 0.2 + 0.5 * v; }, 2.0);
  run_on(down, [](double v) { return 0.8 - 0.5 * v; }, 2.0);
  // (The instantaneous estimate carries the demodulation's 2w ripple; its effect is the drift.)
  EXPECT_GT(up.status().v_centre, cfg.v_start + 0.5);
  EXPECT_LT(down.status().v_centre, cfg.v_start - 0.03) << "walked down (slowly: the rate scales with v^^2)";
  EXPECT_LE(up.status().v_centre, cfg.v_start + cfg.rate_max * 2.0 + 1e-9);
}

TEST(ExtremumSeeking, HoldsTheStartCommandUntilEngagedAndSurvivesNonFiniteInput) {
  auto cfg = ExtremumSeeking::Config::table().defaults();
  ExtremumSeeking es(cfg);
  StrategyInput in;
  in.v_roller = 1.5;
  in.mu_hat = 0.3;
  const auto idle = es.step(in);
  EXPECT_DOUBLE_EQ(idle.v_slip_ref, cfg.v_start);
  EXPECT_DOUBLE_EQ(idle.v_wheel_ref, 1.5 + cfg.v_start);
  in.active = true;
  for (int k = 0; k < 1000; ++k) {
    in.mu_hat = k % 3 ? NAN : 0.3;
    in.v_slip = k % 5 ? INFINITY : 0.2;
    in.dt = k % 7 ? 1e-3 : NAN;
    const auto out = es.step(in);
    ASSERT_TRUE(std::isfinite(out.v_slip_ref)) << k;
    ASSERT_TRUE(std::isfinite(out.v_wheel_ref)) << k;
    EXPECT_GE(es.status().v_centre, cfg.v_min);
    EXPECT_LE(es.status().v_centre, cfg.v_max);
  }
}

TEST(ExtremumSeeking, RejectsInconsistentLimitsNamingTheField) {
  auto cfg = ExtremumSeeking::Config::table().defaults();
  cfg.a_min = 0.2;
  cfg.a_max = 0.1;
  try {
    ExtremumSeeking es(cfg);
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "a_min");
    EXPECT_NE(std::string(e.what()).find("a_max = 0.1"), std::string::npos) << e.what();
  }
  try {
    make_strategy("es", {{"freq_hz", 100.0}});
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "freq_hz");
    EXPECT_NE(std::string(e.what()).find("above the maximum 50"), std::string::npos) << e.what();
  }
  EXPECT_EQ(make_strategy("es", {})->id(), "es");
}

}  // namespace matbench::control
