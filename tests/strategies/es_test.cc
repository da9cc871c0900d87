// Extremum seeking: the dither, its demodulation and the integrator on a static map mu(v)
// (a perfect slip loop: the measured slip is the command), and its configuration checks.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "control/strategies/es.h"
#include "control/strategy.h"

namespace matbench::control {
namespace {

// mu -> load torque at the motor, T_l = mu F_N r_W / Rg_W (843 N, 0.125 m, 3.75).
constexpr double kTorquePerMu = 843 * 0.125 / 3.75;
// Wheel-side inertia at the motor per wheel surface acceleration: J_m Rg_W / r_W = 0.002 * 30.
constexpr double kInertiaNmPerMps2 = 0.002 * 3.75 / 0.125;

//! Runs `seconds` of 1 ms periods on the map; returns the centre v^ at the end. With `inertia`
//! the torque estimate carries the wheel's J a and mu^ the observer's 20 ms leak J (a - a_f).
double run_on(ExtremumSeeking& es, const std::function<double(double)>& mu, double seconds, double* v_cmd = nullptr,
              bool inertia = false) {
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.5;
  double v = es.status().v_centre, v_prev = v, a_f = 0;
  for (int k = 0; k < static_cast<int>(seconds * 1000); ++k) {
    const double a = inertia ? (v - v_prev) / 1e-3 : 0.0;
    a_f += (1 - std::exp(-1e-3 / 0.02)) * (a - a_f);
    in.v_slip = v;
    in.v_wheel = 1.5 + v;
    in.torque_est = kTorquePerMu * mu(v) + kInertiaNmPerMps2 * a;
    in.mu_hat = (in.torque_est - kInertiaNmPerMps2 * a_f) / kTorquePerMu;
    v_prev = v;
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

TEST(ExtremumSeeking, TheLockInIgnoresTheWheelInertiaThatBiasesTheObserversMuHat) {
  // A flat, low curve at low normal force: peak mu 0.05 at 0.6 m/s. The observer's 20 ms filter
  // leaves J (a - a_f) in mu^, 153 degrees from the slip at 4 Hz (63 degrees of the filter's
  // high-pass plus the derivative's 90): mostly anti-phase, a negative slope bias. The lock-in
  // projects T^_e on the measured slip, to which J a is in quadrature.
  auto cfg = ExtremumSeeking::Config::table().defaults();
  ExtremumSeeking lock_in(cfg);
  EXPECT_NEAR(run_on(lock_in, parabola(0.05, 0.6), 12.0, nullptr, true), 0.6, 0.03);
  cfg.demod = 0;
  ExtremumSeeking on_mu(cfg);
  const double v_mu = run_on(on_mu, parabola(0.05, 0.6), 12.0, nullptr, true);
  EXPECT_LT(v_mu, 0.6 - 0.03) << "mu^ against the command settles short of the peak";
}

TEST(ExtremumSeeking, HoldsWhileTheWheelNeitherReachesNorFollowsTheCommand) {
  // Torque-limited below the peak (a ramp): the slip stays at 0.05 m/s, not 0.15 + dither, and the
  // torque rises 20 N*m/s. Without a slip response there is no slope, so v^ stays at v_start.
  auto cfg = ExtremumSeeking::Config::table().defaults();
  ExtremumSeeking es(cfg);
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.5;
  in.v_slip = 0.05;
  in.v_wheel = 1.55;
  for (int k = 0; k < 1000; ++k) {
    in.torque_est = 5 + 20 * k * 1e-3;
    in.mu_hat = in.torque_est / kTorquePerMu;
    es.step(in);
  }
  EXPECT_DOUBLE_EQ(es.status().v_centre, cfg.v_start);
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
