// Extremum seeking: the dither, its demodulation and the integrator on a static map mu(v)
// (a perfect slip loop: the measured slip is the command), and its configuration checks.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <utility>
#include <vector>

#include "control/strategies/es.h"
#include "control/strategy.h"
#include "tests/strategies/inputs.h"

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

TEST(ExtremumSeeking, ARiseToAPeakBehindAFlatTailIsFoundByTheScanAndMissedWithout) {
  // Settled at the old peak (0.45 m/s, mu 0.3); the curve then rises to a table with its peak mu
  // 0.49 at 0.058 m/s and a tail flat at 0.416 from 0.29 m/s on (battery-1-34's shape). At 0.45
  // the dither (+-0.045) sees no slope: the gradient walk stays on the tail. The scan (0.416 >
  // 1.1 x 0.3) halves the centre while the period means stay within drop_rel of the best, and
  // returns to the best period mean it read (0.12 m/s measured: at 0.06 the a_min dither of
  // +-0.012 spans the sharp peak and that period's mean reads lower), off the tail, on the
  // peak's falling side, where the gradient walk takes the centre on to the peak (0.10 m/s 1.5 s
  // later). Without the restart of the demodulators and the hold after that jump, the step read
  // as a positive slope and the walk climbed back to 0.29 m/s.
  const auto table = [](double v) {
    if (v <= 0.058) return 0.49 * v / 0.058;
    if (v <= 0.29) return 0.49 + (0.416 - 0.49) * (v - 0.058) / (0.29 - 0.058);
    return 0.416;
  };
  for (const double rise : {0.0, 0.1}) {
    auto c = ExtremumSeeking::Config::table().defaults();
    c.scan_rise = rise;
    ExtremumSeeking es(c);
    EXPECT_NEAR(run_on(es, parabola(0.3, 0.45), 8.0), 0.45, 0.03);
    const double after_scan = run_on(es, table, 3.0);
    const double v = run_on(es, table, 7.0);
    if (rise > 0) {
      EXPECT_EQ(es.status().best.scans(), 1);
      EXPECT_FALSE(es.status().best.scanning());
      EXPECT_LT(after_scan, 0.15) << "the scan left the tail";
      EXPECT_GE(v, 0.05) << "scan on";
      EXPECT_LE(v, 0.08) << "scan on";
    } else {
      EXPECT_EQ(es.status().best.scans(), 0);
      EXPECT_GT(v, 0.28) << "scan off: on the flat tail";
    }
  }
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

namespace matbench::control {
namespace {

// Without dither (a_rel = a_min = a_max = 0) and on a constant torque the slope is zero, so the
// centre rests at v_start = 0.15 m/s and the command is the centre: the ceiling's action (and,
// with restart_drop < 1, the memory's restart) is all that moves it. One period of each input at
// 1 ms.
struct CeilingRig {
  ExtremumSeeking es;
  explicit CeilingRig(double demod, double hold_s = 5.0, double release_rel = 0.7)
      : es(config(demod, hold_s, release_rel)) {}
  explicit CeilingRig(ExtremumSeeking e) : es(std::move(e)) {}
  static ExtremumSeeking::Config config(double demod, double hold_s, double release_rel) {
    auto c = ExtremumSeeking::Config::table().defaults();
    c.a_rel = c.a_min = c.a_max = 0;
    c.demod = demod;
    c.ceiling_hold_s = hold_s;
    c.ceiling_release_rel = release_rel;
    c.restart_drop = 1;  // the ceiling alone (the restart after a large drop has its own test)
    return c;
  }
  double step(double v_slip, double mu) {
    StrategyInput in = test::active_input(v_slip, mu);
    in.torque_est = kTorquePerMu * mu;  // constant while mu is: no slope
    return es.step(in).v_slip_ref;
  }
  //! `seconds` of the wheel tracking the command; returns the last command.
  double track(double seconds, double mu = 0.5) {
    double v = es.status().v_centre;
    for (int k = 0; k < static_cast<int>(seconds * 1000); ++k) v = step(v, mu);
    return v;
  }
  //! One period of the wheel at 0.5 m/s: 0.35 above the tracked 0.15 > max(0.05, 0.5 x 0.15).
  double run_away(double mu = 0.5) { return step(0.5, mu); }
};

}  // namespace

TEST(ExtremumSeeking, TwoRunawaysAtTheCentreCapItAtNinetyPercentWithoutWindUp) {
  for (double demod : {1.0, 0.0}) {
    CeilingRig r(demod);
    EXPECT_DOUBLE_EQ(r.track(1.0), 0.15);
    EXPECT_DOUBLE_EQ(r.run_away(), 0.15) << "a first runaway is a candidate only";
    EXPECT_DOUBLE_EQ(r.track(0.5), 0.15);
    // The second at the same command confirms it: cap (1 - 0.1) x min(0.15, 0.15) = 0.135.
    EXPECT_NEAR(r.run_away(), 0.135, 1e-12) << "demod " << demod;
    EXPECT_NEAR(r.es.status().v_centre, 0.135, 1e-12) << "the centre itself is clamped";
    EXPECT_NEAR(r.track(4.0), 0.135, 1e-12);
    // Released 5 s after the last runaway; the centre stays where the cap put it (no slope).
    r.track(1.1);
    EXPECT_NEAR(r.run_away(), 0.135, 1e-12) << "after the release a runaway is a candidate again";
  }
}

TEST(ExtremumSeeking, ADropOfTheMuLevelReleasesTheCeilingsCandidate) {
  // demod 0: with no dither its slope is exactly zero, where the lock-in reads one from the
  // torque step against the runaway's slip and moves the centre.
  CeilingRig r(0.0);
  r.track(1.0, 0.5);
  r.run_away(0.5);  // candidate at 0.15, mu level 0.5
  // The curve drops to mu 0.2: the 0.15 s low-pass level passes 0.7 x 0.5 = 0.35 after
  // 0.15 ln(0.3 / 0.15) ~ 0.1 s, which forgets the candidate ...
  r.track(0.5, 0.2);
  // ... so the wheel running away again at the same command is a first runaway, not a ceiling.
  EXPECT_DOUBLE_EQ(r.run_away(0.2), 0.15);
  EXPECT_DOUBLE_EQ(r.track(0.1, 0.2), 0.15);
  EXPECT_NEAR(r.run_away(0.2), 0.135, 1e-12) << "a second one at the new level confirms it";
  // ceiling_release_rel 0: a drop releases nothing, so the same second runaway confirms the
  // candidate of the old level at once.
  CeilingRig keep(0.0, 5.0, 0.0);
  keep.track(1.0, 0.5);
  keep.run_away(0.5);
  keep.track(0.5, 0.2);
  EXPECT_NEAR(keep.run_away(0.2), 0.135, 1e-12) << "release_rel 0: the old candidate confirms";
  // 0.25 x 0.5 = 0.125 < the level 0.2 at the drop's end: not released either.
  CeilingRig low(0.0, 5.0, 0.25);
  low.track(1.0, 0.5);
  low.run_away(0.5);
  low.track(0.5, 0.2);
  EXPECT_NEAR(low.run_away(0.2), 0.135, 1e-12) << "a drop to 0.4 of the level is above 0.25 of it";
}

TEST(ExtremumSeeking, ALargeDropOfTheLevelRestartsTheCentreLowerOnceAndASmallOneDoesNot) {
  // No dither, constant torque per level: the slope is zero, so only the memory moves the
  // centre. The memory reads once per dither period (0.25 s) the period's mean |mu^| and slip.
  // 1 s at mu 0.5 (slip 0.15 = the centre): best point (0.15, 0.5). Then mu 0.25 (50 % below,
  // past restart_drop 40 %): at the first period below (forget_s = 0.25 s = one period) the
  // memory restarts there and the centre moves to restart_rel 0.7 x the period-mean slip 0.15 =
  // 0.105 m/s, once: from then on the memory holds (0.15, 0.25) and (0.105, 0.25), and the
  // level is not below them. A 30 % drop restarts the memory but not the centre.
  for (const double drop : {0.5, 0.3}) {
    auto c = CeilingRig::config(0.0, 5.0, 0.7);
    c.restart_drop = 0.4;
    c.restart_rel = 0.7;
    c.forget_s = 0.25;
    CeilingRig r{ExtremumSeeking(c)};
    EXPECT_DOUBLE_EQ(r.track(1.0, 0.5), 0.15);
    const double after = r.track(0.6, 0.5 * (1 - drop));
    const double later = r.track(1.0, 0.5 * (1 - drop));
    if (drop > 0.4) {
      EXPECT_NEAR(after, 0.7 * 0.15, 1e-9) << "restarted at restart_rel of the slip";
      EXPECT_NEAR(later, 0.7 * 0.15, 1e-9) << "once";
      EXPECT_EQ(r.es.status().best.forgets(), 1);
    } else {
      EXPECT_DOUBLE_EQ(after, 0.15) << "a 30 % drop: the memory restarts, the centre stays";
      EXPECT_DOUBLE_EQ(later, 0.15);
      EXPECT_EQ(r.es.status().best.forgets(), 1);
    }
  }
  // restart_drop 1 (off): the 50 % drop leaves the centre where it is.
  auto off = CeilingRig::config(0.0, 5.0, 0.7);
  off.restart_drop = 1;
  CeilingRig r{ExtremumSeeking(off)};
  r.track(1.0, 0.5);
  EXPECT_DOUBLE_EQ(r.track(1.6, 0.25), 0.15);
}

TEST(ExtremumSeeking, TheRestartReleasesTheLearnedCeiling) {
  // ceiling_release_rel 0, so only the restart can release a confirmed cap before its 5 s hold.
  // Two runaways at the centre 0.15 cap it at 0.9 x 0.15 = 0.135 (as above). Then mu 0.5 -> 0.25:
  // the restart moves the centre to 0.7 x the period-mean slip 0.135 = 0.0945 m/s and releases
  // the cap, so the next runaway is a first one (a candidate: the command stays 0.0945).
  // With restart_drop 1 the cap holds and the centre with it.
  for (const bool restart : {true, false}) {
    auto c = CeilingRig::config(0.0, 5.0, 0.0);
    c.restart_drop = restart ? 0.4 : 1.0;
    CeilingRig r{ExtremumSeeking(c)};
    r.track(1.0);
    r.run_away();
    r.track(0.5);
    EXPECT_NEAR(r.run_away(), 0.135, 1e-12) << "capped";
    r.track(1.0, 0.5);
    const double after = r.track(0.6, 0.25);
    if (restart) {
      EXPECT_NEAR(after, 0.7 * 0.135, 1e-9);
      EXPECT_NEAR(r.run_away(0.25), 0.7 * 0.135, 1e-9) << "released: a first runaway is a candidate";
      EXPECT_NEAR(r.track(0.1, 0.25), 0.7 * 0.135, 1e-9);
      EXPECT_NEAR(r.run_away(0.25), 0.9 * 0.7 * 0.135, 1e-9) << "a second one caps anew";
    } else {
      EXPECT_NEAR(after, 0.135, 1e-12) << "no restart: still capped";
    }
  }
}

TEST(ExtremumSeeking, TheIntegratorHoldsHalfADitherPeriodAfterARestart) {
  // Default dither on a parabola: settled at its peak 0.3 m/s (mu 0.5), then a drop to a wide
  // peak of 0.25 at 0.15 m/s, mu = 0.25 (1 - ((v - 0.15) / 0.3)^2): 0.1875 at 0.3, 62.5 % below
  // the best. The restart sets the centre once to 0.7 x the period-mean slip; for
  // kRestartHoldPeriods = 0.5 dither periods (125 ms at 4 Hz) the centre stays exactly
  // there, then the walk moves it towards 0.15.
  ExtremumSeeking es(ExtremumSeeking::Config::table().defaults());
  EXPECT_NEAR(run_on(es, parabola(0.5, 0.3), 8.0), 0.3, 0.015);
  const auto low = [](double v) { return 0.25 * (1 - (v - 0.15) * (v - 0.15) / 0.09); };
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.5;
  double v = es.status().v_centre;
  std::vector<double> centre, slip;
  for (int k = 0; k < 1000; ++k) {
    slip.push_back(v);
    in.v_slip = v;
    in.v_wheel = 1.5 + v;
    in.torque_est = kTorquePerMu * low(v);
    in.mu_hat = low(v);
    v = es.step(in).v_slip_ref;
    centre.push_back(es.status().v_centre);
  }
  int jump = -1;
  for (int k = 1; k < static_cast<int>(centre.size()); ++k)
    if (centre[k] < centre[k - 1] - 0.05) {
      jump = k;
      break;
    }
  // The memory reads at the end of each 250-step dither period since engagement (8 s = 32
  // periods), so the first reading on the new curve, already below, is at step 249: forget_s is
  // one period, and the centre moves to 0.7 x that period's mean slip (the walk had already
  // taken the centre down from 0.3 during the period).
  ASSERT_EQ(jump, 249) << "no restart at the first period below";
  EXPECT_EQ(es.status().best.forgets(), 1);
  double mean = 0;
  for (int k = 0; k < 250; ++k) mean += slip[k] / 250;
  EXPECT_NEAR(centre[jump], 0.7 * mean, 1e-9);
  for (int k = jump; k < jump + 124; ++k) ASSERT_EQ(centre[k], centre[jump]) << "held at step " << k - jump;
  EXPECT_NE(centre[jump + 200], centre[jump]) << "the walk resumes after the hold";
  EXPECT_LT(centre.back(), centre[jump]) << "towards the new peak at 0.15 m/s";
}

TEST(ExtremumSeeking, CeilingHoldZeroIsOff) {
  CeilingRig r(1.0, 0.0);
  r.track(1.0);
  for (int i = 0; i < 3; ++i) {
    EXPECT_DOUBLE_EQ(r.run_away(), 0.15);
    r.track(0.2);
  }
}

}  // namespace matbench::control
