// FLC inference checked against hand-computed membership degrees and centroids, and the JSON
// rule-base loader's validation.
#include <gtest/gtest.h>

#include <fstream>

#include "control/strategies/flc.h"
#include "control/strategies/flc_json.h"

namespace matbench::control {
namespace {

const FlcRuleBase kPaper = FlcRuleBase::paper_default();

TEST(Flc, MembershipOfTheTorqueUniverseMatchesThePaperBreakpoints) {
  // x1 = 7.5, x2 = 15: 3.75 is half Z, half PS; beyond +-15 the shoulders are 1.
  EXPECT_DOUBLE_EQ(flc_membership(kPaper.torque, FlcTerm::Z, 3.75), 0.5);
  EXPECT_DOUBLE_EQ(flc_membership(kPaper.torque, FlcTerm::PS, 3.75), 0.5);
  EXPECT_DOUBLE_EQ(flc_membership(kPaper.torque, FlcTerm::PB, 3.75), 0.0);
  EXPECT_DOUBLE_EQ(flc_membership(kPaper.torque, FlcTerm::PB, 40.0), 1.0);
  EXPECT_DOUBLE_EQ(flc_membership(kPaper.torque, FlcTerm::NB, -40.0), 1.0);
  EXPECT_DOUBLE_EQ(flc_membership(kPaper.torque, FlcTerm::NB, -11.25), 0.5);
  EXPECT_DOUBLE_EQ(flc_membership(kPaper.torque, FlcTerm::NS, -11.25), 0.5);
}

TEST(Flc, ZeroIncrementsGiveZeroOutput) {
  // Only rule (Z, Z) -> Z fires (degree 1); Z is symmetric about 0.
  EXPECT_NEAR(flc_infer(kPaper, 0.0, 0.0), 0.0, 1e-12);
}

TEST(Flc, HalfZeroHalfPositiveSmallGivesTheHandComputedCentroid) {
  // e_T = 3.75 N*m: mu_Z = mu_PS = 0.5; e_v = 0.75 m/s: mu_PS = mu_PB = 0.5.
  // Rules (Z,PS)->Z, (Z,PB)->Z, (PS,PS)->PS, (PS,PB)->PS, all at min(0.5, 0.5) = 0.5:
  // alpha_Z = alpha_PS = 0.5. Aggregate: ramp 0 -> 0.5 on [-0.25, -0.125], 0.5 flat up to 0.375,
  // ramp down to 0 at 0.5: symmetric about (-0.125 + 0.375)/2 = 0.125 m/s.
  EXPECT_NEAR(flc_infer(kPaper, 3.75, 0.75), 0.125, 1e-9);
}

TEST(Flc, TorqueUpWhileSlipFallsGivesTheHandComputedNegativeCentroid) {
  // e_T = 11.25: mu_PS = mu_PB = 0.5; e_v = -0.25: mu_NS = mu_Z = 0.5.
  // Rules (PS,NS)->NS, (PS,Z)->Z, (PB,NS)->NB, (PB,Z)->Z: alpha_NB = alpha_NS = alpha_Z = 0.5.
  // Aggregate: 0.5 on [-0.5, 0.125] (area 0.3125, centroid -0.1875), then Z's falling edge from
  // 0.5 at 0.125 to 0 at 0.25 (area 0.03125, centroid 0.125 + 0.125/3 = 1/6).
  // Centroid = (-0.3125*0.1875 + 0.03125/6) / 0.34375 = -(41/768)/(11/32) = -41/264.
  EXPECT_NEAR(flc_infer(kPaper, 11.25, -0.25), -41.0 / 264.0, 1e-9);
}

TEST(Flc, OnlyPositiveBigFiringGivesTheRightTriangleCentroid) {
  // e_T = 20 (PB = 1), e_v = 0.5 (PS = 1): rule (PB, PS) -> PB at 1. PB on [-y2, y2] is the
  // triangle rising from y1 = 0.25 to y2 = 0.5: centroid 0.25 + 2/3 * 0.25 = 5/12 m/s.
  EXPECT_NEAR(flc_infer(kPaper, 20.0, 0.5), 5.0 / 12.0, 1e-9);
}

TEST(Flc, SignOfTheOutputFollowsTheSlopeSign) {
  EXPECT_GT(flc_infer(kPaper, 5.0, 0.4), 0.0);    // climbing the stable side
  EXPECT_GT(flc_infer(kPaper, -5.0, -0.4), 0.0);  // slipping back down the stable side
  EXPECT_LT(flc_infer(kPaper, -5.0, 0.4), 0.0);   // past the peak
  EXPECT_LT(flc_infer(kPaper, 5.0, -0.4), 0.0);   // coming back on the unstable side
}

TEST(FlcJson, DefaultFileEqualsTheBuiltInRuleBase) {
  std::ifstream f(MATBENCH_FLC_DEFAULT_JSON);
  ASSERT_TRUE(f.good()) << MATBENCH_FLC_DEFAULT_JSON;
  const auto j = nlohmann::json::parse(f);
  const FlcRuleBase rb = parse_flc_rules(j);
  EXPECT_EQ(rb.torque.breakpoints, kPaper.torque.breakpoints);
  EXPECT_EQ(rb.slip.breakpoints, kPaper.slip.breakpoints);
  EXPECT_EQ(rb.output.breakpoints, kPaper.output.breakpoints);
  EXPECT_EQ(rb.rules, kPaper.rules);
  EXPECT_EQ(to_json(kPaper), j);
}

TEST(FlcJson, RoundTripsThroughToJson) {
  const FlcRuleBase rb = parse_flc_rules(to_json(kPaper));
  EXPECT_EQ(rb.rules, kPaper.rules);
}

std::string field_of_error(const nlohmann::json& j, std::string* what = nullptr) {
  try {
    parse_flc_rules(j);
  } catch (const ParamError& e) {
    if (what) *what = e.what();
    return e.field();
  }
  return "(no error)";
}

TEST(FlcJson, RejectsAMissingRuleNamingIt) {
  auto j = to_json(kPaper);
  j["rules"]["NB"].erase("PS");
  std::string what;
  EXPECT_EQ(field_of_error(j, &what), "rules.NB.PS");
  EXPECT_NE(what.find("missing"), std::string::npos) << what;
}

TEST(FlcJson, RejectsAnUnknownOutputTermNamingTheRule) {
  auto j = to_json(kPaper);
  j["rules"]["PS"]["Z"] = "PM";
  std::string what;
  EXPECT_EQ(field_of_error(j, &what), "rules.PS.Z");
  EXPECT_NE(what.find("'PM'"), std::string::npos) << what;
}

TEST(FlcJson, RejectsAnUnknownInputTermNamingIt) {
  auto j = to_json(kPaper);
  j["rules"]["NB"]["XL"] = "Z";
  EXPECT_EQ(field_of_error(j), "rules.NB.XL");
}

TEST(FlcJson, RejectsNonIncreasingBreakpointsNamingTheIndex) {
  auto j = to_json(kPaper);
  j["slip"]["breakpoints"] = {-1.0, -0.5, 0.0, 0.0, 1.0};
  std::string what;
  EXPECT_EQ(field_of_error(j, &what), "slip.breakpoints[3]");
  EXPECT_NE(what.find("strictly increasing"), std::string::npos) << what;
}

TEST(FlcJson, RejectsAWrongNumberOfBreakpoints) {
  auto j = to_json(kPaper);
  j["output"]["breakpoints"] = {-0.5, 0.0, 0.5};
  EXPECT_EQ(field_of_error(j), "output.breakpoints");
}

TEST(FlcJson, RejectsAMissingUniverse) {
  auto j = to_json(kPaper);
  j.erase("torque");
  EXPECT_EQ(field_of_error(j), "torque");
}

}  // namespace
}  // namespace matbench::control
