// Identification on synthetic data with known parameters: noise-free exact, noisy within bounds,
// the falling-side warning, and the failure modes.
#include "server/analysis/identify.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <variant>

namespace matbench::analysis {
namespace {

using plant::AdhesionCurve;

// n points evenly over [lo, hi] on the curve, plus Gaussian noise of sigma on mu.
std::vector<SlipPoint> sample_curve(const AdhesionCurve& c, double lo, double hi, int n, double sigma = 0,
                                    unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma > 0 ? sigma : 1.0);
  std::vector<SlipPoint> pts;
  for (int i = 0; i < n; ++i) {
    const double v = lo + (hi - lo) * i / (n - 1);
    pts.push_back({v, c.mu(v) + (sigma > 0 ? noise(rng) : 0.0)});
  }
  return pts;
}

TEST(Identify, NoiseFreeDoubleExponentialRecoversItsParametersWithin1e6) {
  for (const auto& truth : {plant::profiles::dry(), plant::profiles::wet(), plant::profiles::p3()}) {
    const AdhesionCurve c(truth);
    const auto pts = sample_curve(c, 0.02, 1.2, 400);
    const IdentifyResult r = identify(pts, {});
    const auto& p = std::get<plant::DoubleExponentialParams>(r.model);
    EXPECT_NEAR(p.a, truth.a, 1e-6);
    EXPECT_NEAR(p.b, truth.b, 1e-6);
    EXPECT_NEAR(p.c, truth.c, 1e-6);
    EXPECT_NEAR(r.mu_peak, c.peak().mu, 1e-6);
    EXPECT_NEAR(r.v_peak, c.peak().v_slip, 1e-6);
    EXPECT_LT(r.rms, 1e-6);
    EXPECT_EQ(r.points, 400u);
    EXPECT_DOUBLE_EQ(r.slip_lo, 0.02);
    EXPECT_DOUBLE_EQ(r.slip_hi, 1.2);
    EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
  }
}

TEST(Identify, NegativeSlipPointsAreFoldedOntoTheOddCurve) {
  const AdhesionCurve c(plant::profiles::dry());
  auto pts = sample_curve(c, 0.02, 1.2, 400);
  for (std::size_t i = 0; i < pts.size(); i += 2) pts[i] = {-pts[i].v_slip, -pts[i].mu};
  const IdentifyResult r = identify(pts, {});
  EXPECT_NEAR(r.mu_peak, 0.600, 1e-3);
  EXPECT_NEAR(std::get<plant::DoubleExponentialParams>(r.model).b, 16.901, 1e-6);
}

TEST(Identify, NoiseFreePolachRecoversItsCurveWithin1e6) {
  IdentifyConfig cfg;
  cfg.model = ModelFamily::polach;
  for (const auto& truth : {plant::profiles::polach_dry(), plant::profiles::polach_wet()}) {
    const AdhesionCurve c(truth);
    const auto pts = sample_curve(c, 0.005, 2.0, 600);
    const IdentifyResult r = identify(pts, cfg);
    const auto& p = std::get<plant::PolachParams>(r.model);
    EXPECT_NEAR(p.mu0, truth.mu0, 1e-6);
    EXPECT_NEAR(p.A, truth.A, 1e-6);
    EXPECT_NEAR(p.B, truth.B, 1e-6);
    EXPECT_NEAR(p.kA, truth.kA, 1e-6);
    EXPECT_NEAR(p.kS, truth.kS, 1e-6);
    EXPECT_DOUBLE_EQ(p.Kv, 55.0);
    EXPECT_NEAR(r.mu_peak, c.peak().mu, 1e-6);
    EXPECT_NEAR(r.v_peak, c.peak().v_slip, 1e-6);
    EXPECT_LT(r.rms, 1e-6);
  }
}

TEST(Identify, NoisyDoubleExponentialPeakWithinStatedBoundsAndInsideItsInterval) {
  // sigma 0.01 on mu (about the simulated mu_hat's noise), 3000 points over 0.05..0.8 m/s:
  // stated bounds 0.005 on mu_peak and 0.02 m/s on v_peak; the 95 % intervals cover the truth.
  const AdhesionCurve c(plant::profiles::dry());
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const auto pts = sample_curve(c, 0.05, 0.8, 3000, 0.01, seed);
    const IdentifyResult r = identify(pts, {});
    EXPECT_NEAR(r.mu_peak, 0.600, 0.005) << "seed " << seed;
    EXPECT_NEAR(r.v_peak, c.peak().v_slip, 0.02) << "seed " << seed;
    EXPECT_NEAR(r.rms, 0.01, 0.001);
    ASSERT_EQ(r.params.size(), 3u);
    for (const auto& p : r.params) {
      EXPECT_TRUE(std::isfinite(p.std_error)) << p.name;
      EXPECT_GT(p.std_error, 0.0) << p.name;
      EXPECT_LT(p.lo, p.value);
      EXPECT_GT(p.hi, p.value);
    }
    EXPECT_LE(r.mu_peak_ci.lo, 0.600 + 1e-3);
    EXPECT_GE(r.mu_peak_ci.hi, 0.600 - 1e-3);
  }
}

TEST(Identify, RobustLossKeepsThePeakWhenATenthOfThePointsAreTransients) {
  // 10 % of the points 0.1 above the curve (a search's transients): a plain least squares would
  // lift the peak by about 0.01; the Cauchy loss keeps it within 0.005.
  const AdhesionCurve c(plant::profiles::wet());
  auto pts = sample_curve(c, 0.05, 0.9, 3000, 0.005, 7);
  for (std::size_t i = 0; i < pts.size(); i += 10) pts[i].mu += 0.1;
  const IdentifyResult r = identify(pts, {});
  EXPECT_NEAR(r.mu_peak, 0.250, 0.005);
  EXPECT_NEAR(r.v_peak, c.peak().v_slip, 0.02);
}

TEST(Identify, NoisyPolachPeakWithinStatedBounds) {
  IdentifyConfig cfg;
  cfg.model = ModelFamily::polach;
  const AdhesionCurve c(plant::profiles::polach_wet());
  const auto pts = sample_curve(c, 0.02, 1.2, 3000, 0.005, 3);
  const IdentifyResult r = identify(pts, cfg);
  EXPECT_NEAR(r.mu_peak, c.peak().mu, 0.005);
  EXPECT_NEAR(r.v_peak, c.peak().v_slip, 0.03);
}

TEST(Identify, AFlatTopGivesAPeakSlipWarningWithItsIntervalInsteadOfAConfidentNumber) {
  // The published wet Polach set is flat on top: mu(v* -+ 0.03) lies 6.6e-5 / 5.8e-5 below its
  // peak 0.27071 at 0.4542 m/s, a quarter of mu_resolution (2.5e-4). Points over 0.30..0.56 m/s
  // (what a MAT strategy holding that top visits), noise 0.0009 (the observer-matched points' rms
  // on the simulated rig), 6000 of them: the peak mu is found, the peak slip is not, and the
  // result says so with an interval that holds the truth.
  const AdhesionCurve c(plant::profiles::polach_wet());
  EXPECT_LT(c.peak().mu - c.mu(c.peak().v_slip - 0.03), 2.5e-4);
  EXPECT_LT(c.peak().mu - c.mu(c.peak().v_slip + 0.03), 2.5e-4);
  IdentifyConfig cfg;
  cfg.model = ModelFamily::polach;
  const IdentifyResult r = identify(sample_curve(c, 0.30, 0.56, 6000, 0.0009, 5), cfg);
  EXPECT_NEAR(r.mu_peak, c.peak().mu, 0.002);
  std::string w;
  for (const auto& x : r.warnings)
    if (x.find("peak slip not determined to +-0.03 m/s") != std::string::npos) w = x;
  ASSERT_FALSE(w.empty()) << "no peak-slip warning; v_peak " << r.v_peak;
  EXPECT_NE(w.find(format_number(r.v_peak_ci.lo) + " to " + format_number(r.v_peak_ci.hi) + " m/s"), std::string::npos)
      << w;
  EXPECT_LT(r.v_peak_ci.lo, c.peak().v_slip);
  EXPECT_GT(r.v_peak_ci.hi, c.peak().v_slip);
  EXPECT_GT(r.v_peak_ci.hi - r.v_peak_ci.lo, 2 * 0.03);
  // The data leave Polach's parameters undetermined (the weak prior held them), so the interval
  // is the plateau: where the fitted curve lies 2 mu_resolution below its peak.
  EXPECT_FALSE(std::isfinite(r.v_peak_ci.std_error));
  const AdhesionCurve fitted(r.model);
  EXPECT_NEAR(fitted.mu(r.v_peak_ci.lo), r.mu_peak - 5e-4, 1e-9);
  EXPECT_NEAR(fitted.mu(r.v_peak_ci.hi), r.mu_peak - 5e-4, 1e-9);
}

TEST(Identify, APeakedTopCoveredOnBothSidesGivesNoPeakSlipWarning) {
  // The dry double exponential over 0.09..0.29 m/s (the FLC's dry range), the same noise: its top
  // falls 9e-4..1.2e-3 within 0.03 m/s of the peak, well above the resolution.
  const AdhesionCurve c(plant::profiles::dry());
  const IdentifyResult r = identify(sample_curve(c, 0.09, 0.29, 6000, 0.0009, 5), {});
  EXPECT_NEAR(r.v_peak, c.peak().v_slip, 0.03);
  EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
  EXPECT_LT(r.v_peak_ci.hi - r.v_peak_ci.lo, 2 * 0.03);
}

TEST(Identify, TableKnotsAreBinnedMediansOnTheCurve) {
  // 16 bins of 15 points each (odd counts, so each lower median is a sample of the curve).
  const AdhesionCurve c(plant::profiles::dry());
  const auto pts = sample_curve(c, 0.05, 0.85, 16 * 15);
  IdentifyConfig cfg;
  cfg.model = ModelFamily::table;
  const IdentifyResult r = identify(pts, cfg);
  const auto& t = std::get<plant::TableParams>(r.model);
  ASSERT_EQ(t.points.size(), 16u);
  for (const auto& [v, m] : t.points) EXPECT_NEAR(m, c.mu(v), 1e-12) << "v " << v;
  // The peak of a table is its highest knot: within one bin (0.05 m/s) of the true peak.
  EXPECT_NEAR(r.v_peak, c.peak().v_slip, 0.05);
  EXPECT_NEAR(r.mu_peak, 0.600, 0.01);
  EXPECT_LT(r.rms, 0.01);  // PCHIP between knots 0.05 m/s apart
  EXPECT_TRUE(r.warnings.empty());
  // Same table as a sequence would build it.
  EXPECT_NO_THROW(plant::AdhesionCurve{r.model});
}

TEST(Identify, WarnsThatThePeakIsAnExtrapolationWhenTheFallingSideWasNeverVisited) {
  const AdhesionCurve c(plant::profiles::dry());  // peak at 0.247 m/s
  const auto pts = sample_curve(c, 0.02, 0.22, 400);
  for (ModelFamily f : {ModelFamily::double_exponential, ModelFamily::table}) {
    IdentifyConfig cfg;
    cfg.model = f;
    cfg.table_min_per_bin = 1;
    const IdentifyResult r = identify(pts, cfg);
    ASSERT_EQ(r.warnings.size(), 1u) << model_family_name(f);
    EXPECT_NE(r.warnings[0].find("falling side not visited"), std::string::npos) << r.warnings[0];
    EXPECT_NE(r.warnings[0].find("extrapolation"), std::string::npos);
  }
  // Reaching well past the peak: no warning.
  EXPECT_TRUE(identify(sample_curve(c, 0.02, 0.5, 400), {}).warnings.empty());
}

TEST(Identify, TooFewPointsIsAClearError) {
  const AdhesionCurve c(plant::profiles::dry());
  auto pts = sample_curve(c, 0.02, 1.0, 49);
  pts.push_back({std::nan(""), 0.3});  // non-finite points are not counted
  try {
    identify(pts, {});
    FAIL() << "no error";
  } catch (const IdentifyError& e) {
    EXPECT_STREQ(e.what(), "identify: 49 usable (finite) points, at least 50 are needed");
  }
}

TEST(Identify, NoSlipActivityIsAClearErrorNotABogusCurve) {
  // The wheel adhered all phase: slip stays in one encoder count around 0.01 m/s.
  std::vector<SlipPoint> pts;
  for (int i = 0; i < 500; ++i) pts.push_back({0.01 + 0.0001 * (i % 10), 0.05});
  for (ModelFamily f : {ModelFamily::double_exponential, ModelFamily::polach, ModelFamily::table}) {
    IdentifyConfig cfg;
    cfg.model = f;
    try {
      identify(pts, cfg);
      FAIL() << "no error for " << model_family_name(f);
    } catch (const IdentifyError& e) {
      EXPECT_NE(std::string(e.what()).find("no slip activity"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("0.0109"), std::string::npos) << e.what();
    }
  }
}

TEST(Identify, NoPositiveAdhesionIsAnError) {
  std::vector<SlipPoint> pts;
  for (int i = 0; i < 100; ++i) pts.push_back({0.01 * i, -0.01});
  EXPECT_THROW(identify(pts, {}), IdentifyError);
}

TEST(Identify, BadConfigAndModelNamesAreRejectedNamingTheField) {
  IdentifyConfig cfg;
  cfg.loss_scale = 0;
  try {
    cfg.validate();
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "loss_scale");
    EXPECT_NE(std::string(e.what()).find("loss_scale = 0 is outside"), std::string::npos) << e.what();
  }
  cfg = {};
  cfg.mu_resolution = -1e-4;
  try {
    cfg.validate();
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "mu_resolution");
  }
  cfg = {};
  cfg.peak_slip_tolerance = 11;
  try {
    cfg.validate();
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_STREQ(e.what(), "peak_slip_tolerance = 11 is outside [0, 10] m/s");
  }
  try {
    parse_model_family("magic", "--model");
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "--model");
    EXPECT_STREQ(e.what(), "--model = 'magic' is not one of double_exponential, polach, table");
  }
  EXPECT_EQ(parse_model_family("polach"), ModelFamily::polach);
}

TEST(Identify, SeededRandomCurvesGiveFiniteResults) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> ua(0.1, 1.5), ur(3.0, 80.0), uc(0.2, 0.8);
  for (int k = 0; k < 10; ++k) {
    const double a = ua(rng);
    const plant::DoubleExponentialParams truth{a, a * ur(rng), uc(rng)};
    const AdhesionCurve c(truth);
    const auto pts = sample_curve(c, 0.01, 3.0 * c.peak().v_slip, 1000, 0.01, static_cast<unsigned>(k));
    const IdentifyResult r = identify(pts, {});
    EXPECT_TRUE(std::isfinite(r.mu_peak) && std::isfinite(r.v_peak) && std::isfinite(r.rms));
    EXPECT_NEAR(r.mu_peak, c.peak().mu, 0.01) << "case " << k;
  }
}

}  // namespace
}  // namespace matbench::analysis
