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
