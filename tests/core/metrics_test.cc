#include <gtest/gtest.h>

#include <cmath>

#include "server/core/metrics.h"

using namespace matbench::core;

namespace {
Sample at(double t, double mu_hat, double torque, double slip) {
  Sample s;
  s.t = t;
  s.mu_hat = mu_hat;
  s.mu_true = mu_hat;
  s.mu_peak = 0.6;
  s.v_peak = 0.25;
  s.torque_est = torque;
  s.v_slip = slip;
  return s;
}
}  // namespace

TEST(Metrics, SteadyWindowMeansRippleAndSlipFollowTheirDefinitions) {
  // Phase 0..20 s at 1 kHz; steady window = last 5 s (15..20). Torque alternates 9 / 11 there,
  // so mean 10, pp = 2/10 = 0.2, std = 1/10 = 0.1. mu_hat 0.5 -> utilisation 0.5/0.6.
  MetricsRecorder r({{"dry", 0, 20}});
  r.reserve(20000);
  for (int k = 0; k < 20000; ++k) {
    const double t = k * 1e-3;
    r.push(at(t, 0.5, k % 2 ? 11.0 : 9.0, t < 15 ? 1.5 : 0.3));
  }
  const auto m = r.compute(NAN).at(0);
  EXPECT_NEAR(m.mu_hat, 0.5, 1e-12);
  EXPECT_NEAR(m.utilisation, 0.5 / 0.6, 1e-12);
  EXPECT_NEAR(m.ripple_pp, 0.2, 1e-9);
  EXPECT_NEAR(m.ripple_std, 0.1, 1e-6);
  EXPECT_NEAR(m.slip_mean, 0.3, 1e-9);
  EXPECT_NEAR(m.slip_max, 0.3, 1e-12);
  EXPECT_NEAR(m.slip_error, 0.05, 1e-9);
}

TEST(Metrics, SearchTimeIsFromActivationUntilMuHatStaysWithinTwoPercentForOneSecond) {
  // mu_hat ramps 0.3 -> 0.6 from t = 2 s (activation) to t = 5 s, then holds 0.6. The 100-ms
  // moving mean of a 0.1/s ramp lags it by 0.05 s: mean(t) = 0.3 + 0.1 (t - 2.05), which enters
  // the band 0.6 - 2 % = 0.588 at t = 4.93 s and stays: search time 2.93 s.
  MetricsRecorder r({{"dry", 0, 30}});
  r.reserve(30000);
  for (int k = 0; k < 30000; ++k) {
    const double t = k * 1e-3;
    const double mu = t < 2 ? 0.3 : t < 5 ? 0.3 + 0.1 * (t - 2) : 0.6;
    r.push(at(t, mu, 10, 0.25));
  }
  const auto m = r.compute(2.0).at(0);
  EXPECT_NEAR(m.search_time_s, 4.93 - 2.0, 0.01);
}

TEST(Metrics, SearchTimeIsMissingWhenMuHatNeverSettles) {
  MetricsRecorder r({{"wet", 0, 10}});
  r.reserve(10000);
  for (int k = 0; k < 10000; ++k) {
    const double t = k * 1e-3;
    r.push(at(t, 0.5 + 0.1 * std::sin(2 * M_PI * t), 10, 0.3));  // +-20 % swing, 1 Hz
  }
  EXPECT_TRUE(std::isnan(r.compute(NAN).at(0).search_time_s));
  EXPECT_TRUE(to_json(r.compute(NAN).at(0))["search_time_s"].is_null());
}

TEST(Metrics, AShortenedRunReportsWhatWasRecordedAndNoEndForPhasesThatNeverBegan) {
  // Phases dry 0..20 s and wet 20..40 s, but the run faulted at 10 s: dry covers 0..10 s with
  // its steady window the last 5 s (min(5 s, half of 10 s)); wet never began.
  MetricsRecorder r({{"dry", 0, 20}, {"wet", 20, 40}});
  r.reserve(10001);
  for (int k = 0; k <= 10000; ++k) r.push(at(k * 1e-3, 0.4, 10, k < 5000 ? 0.1 : 0.2));
  const auto m = r.compute(NAN);
  EXPECT_NEAR(m[0].t_end, 10.0, 1e-9);
  EXPECT_NEAR(m[0].slip_mean, 0.2, 1e-12);
  EXPECT_NEAR(m[0].mu_hat, 0.4, 1e-12);
  EXPECT_TRUE(std::isnan(m[1].t_end));
  EXPECT_TRUE(std::isnan(m[1].mu_hat));
}

TEST(Metrics, ACoastingPhaseHasNoUtilisationOrRipple) {
  MetricsRecorder r({{"coast", 0, 10}});
  r.reserve(10000);
  for (int k = 0; k < 10000; ++k) r.push(at(k * 1e-3, -0.003, k % 2 ? 0.02 : -0.02, 0.0));
  const auto m = r.compute(NAN).at(0);
  EXPECT_TRUE(std::isnan(m.utilisation));
  EXPECT_TRUE(std::isnan(m.ripple_pp));
  EXPECT_NEAR(m.mu_hat, -0.003, 1e-12);  // the estimate itself is still reported
}

TEST(Metrics, TrackingIsTheIntegralOfMuTrueOverTheIntegralOfThePeakTransientsIncluded) {
  // 0..10 s, peak 0.6; mu_true 0.3 for the first 2 s, then 0.6:
  // (0.3 * 2 + 0.6 * 8) / (0.6 * 10) = 5.4 / 6 = 0.9. Utilisation (last 5 s) is 1.
  MetricsRecorder r({{"dry", 0, 10}});
  r.reserve(10000);
  for (int k = 0; k < 10000; ++k) {
    const double t = k * 1e-3;
    r.push(at(t, t < 2 ? 0.3 : 0.6, 10, 0.25));
  }
  const auto m = r.compute(0.0).at(0);
  EXPECT_NEAR(m.tracking, 0.9, 1e-3);
  EXPECT_NEAR(m.utilisation, 1.0, 1e-12);
  EXPECT_TRUE(std::isnan(m.recovery_s)) << "no instant change, no recovery time";
  EXPECT_TRUE(to_json(m)["recovery_s"].is_null());
  EXPECT_NEAR(to_json(m)["tracking"].get<double>(), 0.9, 1e-3);
}

namespace {
// Phase a 0..5 s on a 0.6 peak, then an instant change to a 0.3 peak for phase b 5..10 s (the
// sample at 5 s still carries the old curve, as in a run). mu_true after the change: 0.2 until
// `recover_at`, then `final_mu`.
MetricsRecorder change_run(double recover_at, double final_mu, double sign = 1) {
  MetricsRecorder r({{"a", 0, 5}, {"b", 5, 10}});
  r.reserve(10000);
  for (int k = 0; k < 10000; ++k) {
    const double t = k * 1e-3;
    Sample s = at(t, 0.6, 10 * sign, 0.25 * sign);
    if (k > 5000) {
      s.mu_peak = 0.3;
      s.mu_true = t < recover_at ? 0.2 : final_mu;
    }
    s.mu_true *= sign;
    s.mu_hat = s.mu_true;
    r.push(s);
  }
  return r;
}
}  // namespace

TEST(Metrics, RecoveryIsTheTimeUntilTheMovingMeanOfMuTrueStaysWithinTwoPercentOfTheNewPeak) {
  // After 6 s mu_true = 0.3: the 100-ms mean 0.2 + 0.1 f (f = share of samples at 0.3) enters
  // 0.3 - 2 % = 0.294 at f = 0.94, i.e. 94 ms later: recovered at 6.094 s, 1.094 s after the change.
  const auto m = change_run(6.0, 0.3).compute(0.0);
  EXPECT_TRUE(std::isnan(m[0].recovery_s));
  EXPECT_NEAR(m[1].recovery_s, 1.094, 0.003);
  EXPECT_NEAR(m[1].tracking, (0.2 * 1.0 + 0.3 * 4.0) / (0.3 * 5.0), 2e-3);
}

TEST(Metrics, RecoveryIsMissingWhenMuTrueEndsOutsideTheBand) {
  // Ends at 0.29 = 96.7 % of the new peak: never within 2 %.
  const auto m = change_run(6.0, 0.29).compute(0.0);
  EXPECT_TRUE(std::isnan(m[1].recovery_s));
  EXPECT_NEAR(m[1].utilisation, 0.29 / 0.3, 1e-9);
}

TEST(Metrics, BrakingReadsLikeTractionPeakSlipOnTheNegativeSide) {
  // The same run mirrored (torque, slip and mu negative): utilisation, tracking and recovery
  // are those of traction; slip_peak is -0.25 m/s, so a slip of -0.25 has no slip error.
  const auto m = change_run(6.0, 0.3, -1).compute(0.0);
  EXPECT_NEAR(m[1].utilisation, 1.0, 1e-9);
  EXPECT_NEAR(m[1].recovery_s, 1.094, 0.003);
  EXPECT_NEAR(m[0].slip_peak, -0.25, 1e-12);
  EXPECT_NEAR(m[0].slip_error, 0.0, 1e-12);
  EXPECT_GT(m[1].tracking, 0.85);
}
