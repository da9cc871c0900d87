// Adhesion models: peaks against domain.md section 2, symmetry, slopes, PCHIP, validation.
#include "plant/adhesion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>

namespace matbench::plant {
namespace {

// The expected message text of a spec that validate() must reject.
std::string rejection(const AdhesionSpec& spec) {
  try {
    validate(spec);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(accepted)";
}

struct PeakCase {
  const char* name;
  AdhesionSpec spec;
  double mu, v;          // domain.md's table
  double tol_mu, tol_v;  // the table's rounding (3 digits) or the fit's
};

class PublishedPeak : public ::testing::TestWithParam<PeakCase> {};

TEST_P(PublishedPeak, MatchesTheDomainTable) {
  const PeakCase& c = GetParam();
  const AdhesionCurve curve(c.spec);
  EXPECT_NEAR(curve.peak().mu, c.mu, c.tol_mu) << c.name;
  EXPECT_NEAR(curve.peak().v_slip, c.v, c.tol_v) << c.name;
  // The peak really is the maximum: neighbours 1 mm/s away are not higher.
  EXPECT_LE(curve.mu(curve.peak().v_slip + 1e-3), curve.peak().mu + 1e-12);
  EXPECT_LE(curve.mu(curve.peak().v_slip - 1e-3), curve.peak().mu + 1e-12);
}

// Tolerances: the double-exponential fits were rounded to 4 significant digits, so the peak
// is within 0.002 (P2's 0.350 is really 0.3503) and its slip within 0.005 m/s; Polach's
// published peaks are given to 3 digits.
INSTANTIATE_TEST_SUITE_P(
    AllProfiles, PublishedPeak,
    ::testing::Values(PeakCase{"dry", profiles::dry(), 0.600, 0.25, 0.002, 0.005},
                      PeakCase{"wet", profiles::wet(), 0.250, 0.35, 0.002, 0.005},
                      PeakCase{"P1", profiles::p1(), 0.450, 0.20, 0.002, 0.005},
                      PeakCase{"P2", profiles::p2(), 0.350, 0.30, 0.002, 0.005},
                      PeakCase{"P3", profiles::p3(), 0.250, 0.45, 0.002, 0.005},
                      PeakCase{"polach_dry", profiles::polach_dry(), 0.491, 0.168, 0.003, 0.01},
                      PeakCase{"polach_wet", profiles::polach_wet(), 0.271, 0.454, 0.003, 0.01}),
    [](const auto& p) { return std::string(p.param.name); });

TEST(DoubleExponential, DryAndWetGiveThePapersConstantSlipValuesAtOneMetrePerSecond) {
  EXPECT_NEAR(AdhesionCurve(profiles::dry()).mu(1.0), 0.500, 0.001);
  EXPECT_NEAR(AdhesionCurve(profiles::wet()).mu(1.0), 0.150, 0.001);
}

TEST(DoubleExponential, PeakIsTheClosedFormLnBOverAOverBMinusA) {
  const AdhesionCurve c(profiles::dry());
  const double v = std::log(16.901 / 0.2640) / (16.901 - 0.2640);
  EXPECT_DOUBLE_EQ(c.peak().v_slip, v);
  EXPECT_DOUBLE_EQ(c.peak().mu, 0.6511 * (std::exp(-0.2640 * v) - std::exp(-16.901 * v)));
}

TEST(AdhesionCurve, DefaultIsTheDryProfile) {
  const AdhesionCurve c;
  EXPECT_EQ(family_name(c.spec()), "double_exponential");
  EXPECT_DOUBLE_EQ(c.mu(0.3), AdhesionCurve(profiles::dry()).mu(0.3));
}

TEST(AdhesionCurve, FamilyNamesAreTheSequenceKeywords) {
  EXPECT_EQ(family_name(profiles::p1()), "double_exponential");
  EXPECT_EQ(family_name(profiles::polach_wet()), "polach");
  EXPECT_EQ(family_name(TableParams{{{0.0, 0.0}, {1.0, 0.5}}}), "table");
}

TableParams measured_table() {
  // A rising-then-falling curve like one identified on the rig (first knot not at 0).
  return TableParams{{{0.05, 0.30}, {0.1, 0.45}, {0.2, 0.55}, {0.3, 0.58}, {0.5, 0.52},
                      {1.0, 0.45}, {2.0, 0.40}}};
}

std::vector<AdhesionCurve> all_families() {
  return {AdhesionCurve(profiles::dry()), AdhesionCurve(profiles::wet()),
          AdhesionCurve(profiles::polach_dry()), AdhesionCurve(profiles::polach_wet()),
          AdhesionCurve(measured_table())};
}

TEST(AdhesionCurve, EveryFamilyIsOddInSlipAndZeroAtZero) {
  for (const auto& c : all_families()) {
    EXPECT_EQ(c.mu(0.0), 0.0) << family_name(c.spec());
    for (double v : {1e-4, 0.01, 0.1, 0.25, 0.7, 1.5, 3.0, 10.0}) {
      EXPECT_EQ(c.mu(-v), -c.mu(v)) << family_name(c.spec()) << " v=" << v;
      // The slope of an odd function is even.
      EXPECT_EQ(c.mu_and_slope(-v).second, c.mu_and_slope(v).second);
    }
  }
}

TEST(AdhesionCurve, SlopeMatchesACentralDifferenceForEveryFamily) {
  // Central difference with dv = 1e-6 m/s has truncation error ~ mu''' dv^2 and round-off
  // ~ 1e-16/dv = 1e-10 s/m; 1e-6 relative to the slope scale (0.1..50 s/m) holds away from knots.
  const double dv = 1e-6;
  for (const auto& c : all_families()) {
    for (double v : {0.003, 0.02, 0.07, 0.15, 0.27, 0.45, 0.8, 1.3, 2.5}) {
      const double fd = (c.mu(v + dv) - c.mu(v - dv)) / (2 * dv);
      const double slope = c.mu_and_slope(v).second;
      EXPECT_NEAR(slope, fd, 1e-6 * std::max(1.0, std::abs(fd)))
          << family_name(c.spec()) << " v=" << v;
      EXPECT_EQ(c.mu_and_slope(v).first, c.mu(v));
    }
  }
}

TEST(Polach, InitialSlopeIsTwoOverPiTimesKaPlusKsTimesKv) {
  // For w -> 0, eps -> Kv w / mu0 and mu -> mu0 (2/pi)(kA + kS) eps = (2/pi)(kA + kS) Kv w.
  const AdhesionCurve c(profiles::polach_dry());
  EXPECT_NEAR(c.mu_and_slope(0.0).second, 2.0 / M_PI * 1.4 * 55.0, 1e-9);
}

TEST(Table, PassesThroughEveryKnot) {
  const TableParams t = measured_table();
  const AdhesionCurve c(t);
  for (const auto& [v, mu] : t.points) EXPECT_NEAR(c.mu(v), mu, 1e-12) << "v=" << v;
  EXPECT_EQ(c.mu(0.0), 0.0);  // the implicit knot (0, 0)
}

TEST(Table, IsMonotoneBetweenMonotoneKnotsAndDoesNotOvershoot) {
  const TableParams t = measured_table();
  const AdhesionCurve c(t);
  // Knot intervals 0..0.05..0.3 rise, 0.3..2.0 fall: the interpolant must follow, on a fine grid.
  double prev = c.mu(0.0);
  for (double v = 1e-4; v <= 0.3; v += 1e-4) {
    const double m = c.mu(v);
    EXPECT_GE(m, prev - 1e-12) << "v=" << v;
    prev = m;
  }
  for (double v = 0.3 + 1e-4; v <= 2.0; v += 1e-4) {
    const double m = c.mu(v);
    EXPECT_LE(m, prev + 1e-12) << "v=" << v;
    prev = m;
  }
  EXPECT_DOUBLE_EQ(c.peak().mu, 0.58);  // a monotone interpolant peaks at a knot
  EXPECT_DOUBLE_EQ(c.peak().v_slip, 0.3);
}

TEST(Table, IsHeldConstantBeyondTheLastKnot) {
  const AdhesionCurve c(measured_table());
  EXPECT_DOUBLE_EQ(c.mu(5.0), 0.40);
  EXPECT_EQ(c.mu_and_slope(5.0).second, 0.0);
}

TEST(Table, TwoPointsInterpolateLinearly) {
  const AdhesionCurve c(TableParams{{{0.0, 0.0}, {1.0, 0.5}}});
  EXPECT_NEAR(c.mu(0.4), 0.2, 1e-12);
  EXPECT_NEAR(c.mu_and_slope(0.4).second, 0.5, 1e-12);
}

TEST(Validation, RejectsBNotAboveAWithBothValuesInTheMessage) {
  EXPECT_EQ(rejection(DoubleExponentialParams{0.2, 0.1, 0.5}),
            "double_exponential: b = 0.1 must be greater than a = 0.2");
  EXPECT_EQ(rejection(DoubleExponentialParams{0.2, 0.2, 0.5}),
            "double_exponential: b = 0.2 must be greater than a = 0.2");
  EXPECT_EQ(rejection(DoubleExponentialParams{-1, 3, 0.5}),
            "double_exponential: a = -1 must be greater than 0");
  EXPECT_THROW(AdhesionCurve(DoubleExponentialParams{0.2, 0.1, 0.5}), std::invalid_argument);
}

TEST(Validation, RejectsATableWithOnePoint) {
  EXPECT_EQ(rejection(TableParams{{{0.1, 0.3}}}), "table: needs at least 2 points, got 1");
}

TEST(Validation, RejectsATableWhoseSlipIsNotIncreasing) {
  EXPECT_EQ(rejection(TableParams{{{0.1, 0.3}, {0.4, 0.5}, {0.3, 0.4}}}),
            "table: v[2] = 0.3 must be greater than v[1] = 0.4 (v must be strictly increasing)");
  EXPECT_EQ(rejection(TableParams{{{0.1, 0.3}, {0.1, 0.5}}}),
            "table: v[1] = 0.1 must be greater than v[0] = 0.1 (v must be strictly increasing)");
}

TEST(Validation, RejectsTableValuesOutsideTheirRange) {
  EXPECT_EQ(rejection(TableParams{{{-0.1, 0.3}, {0.4, 0.5}}}), "table: v[0] = -0.1 must be >= 0");
  EXPECT_EQ(rejection(TableParams{{{0.1, 0.3}, {0.4, 2.5}}}),
            "table: mu[1] = 2.5 is outside [0, 2]");
  EXPECT_EQ(rejection(TableParams{{{0.0, 0.1}, {0.4, 0.5}}}),
            "table: mu[0] = 0.1 at v = 0 must be 0 (the curve is odd in slip)");
}

TEST(Validation, RejectsNonFinitePolachParameters) {
  PolachParams p = profiles::polach_dry();
  p.Kv = NAN;
  EXPECT_EQ(rejection(p), "polach: Kv = nan is not a finite number");
  p = profiles::polach_dry();
  p.A = 1.5;
  EXPECT_EQ(rejection(p), "polach: A = 1.5 is outside [0.001, 1]");
}

TEST(Validation, AcceptsEveryBuiltInProfile) {
  for (const AdhesionSpec& s :
       {AdhesionSpec{profiles::dry()}, AdhesionSpec{profiles::wet()}, AdhesionSpec{profiles::p1()},
        AdhesionSpec{profiles::p2()}, AdhesionSpec{profiles::p3()},
        AdhesionSpec{profiles::polach_dry()}, AdhesionSpec{profiles::polach_wet()}}) {
    EXPECT_NO_THROW(validate(s)) << family_name(s);
  }
}

TEST(BlendedPeak, EndsAreTheComponentPeaks) {
  const AdhesionCurve dry(profiles::dry()), wet(profiles::wet());
  EXPECT_DOUBLE_EQ(blended_peak(dry, wet, 0.0).mu, dry.peak().mu);
  EXPECT_DOUBLE_EQ(blended_peak(dry, wet, 1.0).v_slip, wet.peak().v_slip);
}

// Brute force on a 10 um grid: the blended_peak result must be at least as high as the grid's
// best (to rounding) and within two grid cells of it.
void expect_blended_peak_matches_brute_force(const AdhesionCurve& dry, const AdhesionCurve& wet,
                                             double s) {
  const Peak p = blended_peak(dry, wet, s);
  double best = 0, best_v = 0;
  for (double v = 0; v < 3.0; v += 1e-5) {
    const double m = (1 - s) * dry.mu(v) + s * wet.mu(v);
    if (m > best) best = m, best_v = v;
  }
  EXPECT_GE(p.mu, best - 1e-12) << "s=" << s;
  EXPECT_NEAR(p.v_slip, best_v, 2e-5) << "s=" << s;
}

TEST(BlendedPeak, IsTheMaximumOfTheBlendedDoubleExponentialCurves) {
  const AdhesionCurve dry(profiles::dry()), wet(profiles::wet());
  for (double s : {0.01, 0.3, 0.5, 0.9}) expect_blended_peak_matches_brute_force(dry, wet, s);
  const Peak p = blended_peak(dry, wet, 0.5);
  EXPECT_GT(p.v_slip, dry.peak().v_slip);  // between the two component peaks
  EXPECT_LT(p.v_slip, wet.peak().v_slip);
}

TEST(BlendedPeak, IsTheMaximumOfBlendedPolachAndTableCurves) {
  const AdhesionCurve pd(profiles::polach_dry()), pw(profiles::polach_wet());
  const AdhesionCurve table(measured_table());
  for (double s : {0.2, 0.7}) {
    expect_blended_peak_matches_brute_force(pd, pw, s);
    expect_blended_peak_matches_brute_force(table, pw, s);
  }
}

}  // namespace
}  // namespace matbench::plant
