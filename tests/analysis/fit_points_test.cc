// The observer-matched identification points (fit_points): on a synthetic dithered record whose
// torque balance is exact, the raw (v_slip, mu_hat) pairs carry the observer's dither error and
// the matched pairs lie on the curve.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <sstream>

#include "control/disturbance_observer.h"
#include "server/analysis/run_identify.h"

namespace matbench::analysis {
namespace {

using nlohmann::json;

// Rigid wheel, v_slip = v0 + A sin(2 pi f t) on the wet curve, roller at 1.571 m/s; the drive's
// torque T_e = k mu + beta w + J dw/dt (no noise, no quantisation); the speed estimate is the
// exact 10-period mean of w; mu_hat from the run's own observer (tau 20 ms).
constexpr double kDt = 1e-3, kV0 = 0.35, kA = 0.03, kF = 5.0, kVr = 1.571;
constexpr double kGear = 3.75 / 0.125;  // [rad/m] motor shaft speed per wheel surface speed
constexpr double kForce = 450, kK = kForce * 0.125 / 3.75;  // [N], [N*m]: mu = 1 at the motor
constexpr double kJ = 0.002, kBeta = 0.001;

double slip(double t) { return kV0 + kA * std::sin(2 * std::numbers::pi * kF * t); }
double slip_rate(double t) { return kA * 2 * std::numbers::pi * kF * std::cos(2 * std::numbers::pi * kF * t); }
// [m] integral of the wheel surface speed kVr + slip(t)
double wheel_path(double t) {
  return (kVr + kV0) * t - kA / (2 * std::numbers::pi * kF) * std::cos(2 * std::numbers::pi * kF * t);
}

std::vector<core::Sample> dithered_record(const plant::AdhesionCurve& curve) {
  control::DisturbanceObserver dob({kJ, kBeta, 0.02, 0.125, 3.75, kForce});
  std::vector<core::Sample> out;
  for (int i = 0; i <= 4000; ++i) {
    const double t = i * kDt;
    const double w = (kVr + slip(t)) * kGear;
    const double torque = kK * curve.mu(slip(t)) + kBeta * w + kJ * kGear * slip_rate(t);
    const double t0 = std::max(0.0, t - 10 * kDt);
    const double w_meas = i == 0 ? w : (wheel_path(t) - wheel_path(t0)) / (t - t0) * kGear;
    core::Sample s;
    s.t = t;
    s.state = 2;
    s.phase = t >= 0.5 ? 0 : -1;  // the observer's start-up left out
    s.slip_active = 1;
    s.torque_est = torque;
    s.v_wheel = w_meas / kGear;
    s.v_roller = kVr;
    s.v_slip = s.v_wheel - kVr;
    s.mu_hat = dob.step(w_meas, torque, kDt).mu_hat;
    out.push_back(s);
  }
  return out;
}

TEST(FitPoints, RawPairsCarryTheObserversDitherErrorAndMatchedPairsLieOnTheCurve) {
  const plant::AdhesionCurve wet(plant::profiles::wet());
  const auto rec = dithered_record(wet);
  const auto raw = phase_points(rec, 0);
  const auto matched = fit_points(rec, 0, -1e300, {});
  ASSERT_EQ(raw.size(), 3501u);
  ASSERT_EQ(matched.size(), raw.size());
  // By hand: mu_hat - mu = J (dw/dt - a_f) / k, a_f = H dw/dt with H the 10-period mean (5 ms
  // delay) and the 20 ms low-pass: at 5 Hz H = 0.847 at -32.1 deg times 1 at -9 deg, so
  // |1 - H| = 0.663; dw/dt peaks at 30 * 0.03 * 2 pi 5 = 28.3 rad/s^2, so the error's amplitude is
  // 0.002 / 15 * 28.3 * 0.663 = 0.0025, mostly in antiphase with the slip's deviation.
  double raw_max = 0, raw_corr = 0, matched_max = 0;
  for (const auto& p : raw) {
    const double e = p.mu - wet.mu(p.v_slip);
    raw_max = std::max(raw_max, std::abs(e));
    raw_corr += e * (p.v_slip - kV0);
  }
  EXPECT_GT(raw_max, 0.0020);
  EXPECT_LT(raw_max, 0.0032);
  EXPECT_LT(raw_corr, 0.0);
  // Matched: H[mu(v)] against mu(H[v]), off by the curvature term mu''/2 (H[v^2] - H[v]^2)
  // <= 1.61 / 2 * A^2 / 2 = 3.6e-4 (mu'' = -1.61 at the wet peak).
  for (const auto& p : matched) matched_max = std::max(matched_max, std::abs(p.mu - wet.mu(p.v_slip)));
  EXPECT_LT(matched_max, 3.6e-4);
  EXPECT_LT(matched_max, raw_max / 8);
}

TEST(FitPoints, ZeroObserverTauGivesTheRawPairs) {
  const auto rec = dithered_record(plant::AdhesionCurve(plant::profiles::wet()));
  PointFilter off;
  off.observer_tau_s = 0;
  const auto raw = phase_points(rec, 0, 1.0);
  const auto got = fit_points(rec, 0, 1.0, off);
  ASSERT_EQ(got.size(), raw.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].v_slip, raw[i].v_slip);
    EXPECT_EQ(got[i].mu, raw[i].mu);
  }
}

TEST(FitPoints, ANonFiniteSampleRestartsTheFiltersAndIsLeftOut) {
  auto rec = dithered_record(plant::AdhesionCurve(plant::profiles::wet()));
  rec[2000].torque_est = std::nan("");
  const auto got = fit_points(rec, 0, -1e300, {});
  EXPECT_EQ(got.size(), 3500u);
  for (const auto& p : got) EXPECT_TRUE(std::isfinite(p.v_slip) && std::isfinite(p.mu));
}

TEST(FitPoints, TheFilterComesFromTheRunsParametersAndRig) {
  const PointFilter d = point_filter_of(json::object(), json::object());
  EXPECT_EQ(d.observer_tau_s, 0.02);  // control/disturbance_observer.cc dob_tau_s default
  EXPECT_EQ(d.speed_window, 10);      // plant/rig.cc speed_window default
  const PointFilter cli = point_filter_of({{"dob_tau_s", 0.05}}, {{"kind", "sim"}, {"speed_window", 4.0}});
  EXPECT_EQ(cli.observer_tau_s, 0.05);
  EXPECT_EQ(cli.speed_window, 4);
  const PointFilter rest = point_filter_of({{"dob_tau_s", 0.01}}, {{"kind", "sim"}, {"overrides", {{"speed_window", 20}}}});
  EXPECT_EQ(rest.observer_tau_s, 0.01);
  EXPECT_EQ(rest.speed_window, 20);
}

TEST(FitPoints, ACsvCarriesTheRunsObserverTimeConstantInItsMetadata) {
  std::istringstream csv(
      "# format: matbench samples CSV v1\n# strategy: flc\n# params: {\"dob_tau_s\": 0.035, \"k_torque\": 1}\n"
      "t,state,phase,v_slip,mu_hat,slip_active\n0.001,2,0,0.3,0.25,1\n");
  json params;
  const auto samples = read_csv_samples(csv, &params);
  ASSERT_EQ(samples.size(), 1u);
  EXPECT_EQ(point_filter_of(params, json()).observer_tau_s, 0.035);
  // No params line, or one that is not an object: null, and the defaults apply.
  std::istringstream bare("# params: [1]\nt,state,phase,v_slip,mu_hat,slip_active\n");
  (void)read_csv_samples(bare, &params);
  EXPECT_TRUE(params.is_null());
  EXPECT_EQ(point_filter_of(params, json()).observer_tau_s, 0.02);
}

}  // namespace
}  // namespace matbench::analysis
