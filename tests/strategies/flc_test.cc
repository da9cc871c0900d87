// FLC inference checked against hand-computed membership degrees and centroids, and the JSON
// rule-base loader's validation.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <utility>
#include <vector>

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

TEST(FlcJson, DefaultFileEqualsTheBuiltInDefaultRuleBase) {
  // The file is what a default run uses (rule_table 1), for an engineer to copy and edit.
  std::ifstream f(MATBENCH_FLC_DEFAULT_JSON);
  ASSERT_TRUE(f.good()) << MATBENCH_FLC_DEFAULT_JSON;
  const auto j = nlohmann::json::parse(f);
  const FlcRuleBase rb = parse_flc_rules(j);
  const FlcRuleBase ours = FlcRuleBase::matbench_default();
  EXPECT_EQ(rb.torque.breakpoints, kPaper.torque.breakpoints);
  EXPECT_EQ(rb.slip.breakpoints, kPaper.slip.breakpoints);
  EXPECT_EQ(rb.output.breakpoints, kPaper.output.breakpoints);
  EXPECT_EQ(rb.rules, ours.rules);
  EXPECT_EQ(to_json(ours), j);
}

TEST(Flc, OurTableDiffersFromThePapersOnlyWhereTheTorqueIncrementIsZero) {
  using enum FlcTerm;
  const FlcRuleBase ours = FlcRuleBase::matbench_default();
  for (int i = 0; i < 5; ++i) {
    if (i != static_cast<int>(Z)) {
      EXPECT_EQ(ours.rules[i], kPaper.rules[i]) << i;
    }
  }
  const std::array<FlcTerm, 5> z_row = {PS, PS, Z, NS, NS};  // slip up, no torque: step back
  EXPECT_EQ(ours.rules[static_cast<int>(Z)], z_row);
  EXPECT_EQ(kPaper.rules[static_cast<int>(Z)], (std::array<FlcTerm, 5>{Z, Z, Z, Z, Z}));
}

TEST(Flc, TheDeadZoneIsWhereZIsTheStrongestConclusion) {
  EXPECT_TRUE(flc_in_dead_zone({0, 0, 1, 0, 0}));
  EXPECT_TRUE(flc_in_dead_zone({0, 0.5, 0.5, 0, 0}));   // a tie counts as Z
  EXPECT_FALSE(flc_in_dead_zone({0, 0.6, 0.4, 0, 0}));
  EXPECT_FALSE(flc_in_dead_zone({0, 0, 0, 0, 0.1}));
  EXPECT_TRUE(flc_in_dead_zone({0, 0, 0, 0, 0}));       // nothing fired
  // Both increments zero: only (Z, Z) fires.
  EXPECT_TRUE(flc_in_dead_zone(flc_fire(kPaper, 0.0, 0.0)));
  // e_T = 3.75 (Z 0.5, PS 0.5), e_v = 0.75 (PS 0.5, PB 0.5): Z and PS both 0.5 -> dead zone.
  EXPECT_TRUE(flc_in_dead_zone(flc_fire(kPaper, 3.75, 0.75)));
  // e_T = 20 (PB), e_v = 0.5 (PS): PB alone.
  EXPECT_FALSE(flc_in_dead_zone(flc_fire(kPaper, 20.0, 0.5)));
}

// One update per 10 ms step, no low-pass: each step's increments are exactly the inputs' changes.
FuzzyMat::Config fast_config(std::vector<std::pair<std::string, double>> overrides = {}) {
  auto cfg = FuzzyMat::Config::table().defaults();
  cfg.update_s = 0.01;
  cfg.tau_s = 0.0;
  cfg.k_slip = 25;  // the paper preset's gains, for round hand-derived numbers
  cfg.out_gain = 0.1;
  for (const auto& [n, v] : overrides) FuzzyMat::Config::table().set(cfg, n, v);
  return cfg;
}

StrategyInput engaged(double torque, double slip) {
  StrategyInput in;
  in.dt = 0.01;
  in.active = true;
  in.v_roller = 5.0;
  in.v_wheel = 5.0 + slip;
  in.v_slip = slip;
  in.torque_est = torque;
  return in;
}

TEST(FlcStep, ProbesOnlyInTheDeadZoneAndOtherwiseTakesTheInferredStep) {
  FuzzyMat f(fast_config());  // rule_table 1, probe 5 mm/s, k_slip 25, out_gain 0.1, v_start 0.15
  // First update: no increments -> dead zone -> the probe, upwards: 0.15 + 0.005.
  EXPECT_NEAR(f.step(engaged(5.0, 0.20)).v_slip_ref, 0.155, 1e-12);
  EXPECT_TRUE(f.status().probe);
  // Slip +0.02 m/s with the torque still: e_v = 25 * 0.02 = 0.5 (PS, 1), e_T = 0 (Z, 1). Our
  // table: (Z, PS) -> NS alone, the triangle peaking at -0.25 on [-0.5, 0]: centroid -0.25 m/s,
  // step 0.1 * -0.25 = -0.025: the inference sets it, no probe.
  EXPECT_NEAR(f.step(engaged(5.0, 0.22)).v_slip_ref, 0.13, 1e-12);
  EXPECT_FALSE(f.status().probe);
  EXPECT_NEAR(f.status().output, -0.025, 1e-12);
  EXPECT_EQ(f.counters().updates, 2u);
  EXPECT_EQ(f.counters().probe_updates, 1u);
  f.reset();  // the tallies are totals since construction
  EXPECT_EQ(f.counters().updates, 2u);
}

TEST(FlcStep, ThePapersTableConcludesZeroThereSoOnlyTheProbeMoves) {
  FuzzyMat f(fast_config({{"rule_table", 0}}));
  EXPECT_NEAR(f.step(engaged(5.0, 0.20)).v_slip_ref, 0.155, 1e-12);
  EXPECT_NEAR(f.step(engaged(5.0, 0.22)).v_slip_ref, 0.160, 1e-12);  // (Z, PS) -> Z: the probe
  EXPECT_EQ(f.counters().probe_updates, 2u);
}

TEST(FlcStep, ThePaperPresetIsThePureFlcThatStallsWhereTheIncrementsVanish) {
  auto values = FuzzyMat::Config::paper_preset();
  EXPECT_EQ(values, (ParamValues{{"probe_mps", 0.0}, {"rule_table", 0.0}, {"k_torque", 30.0}, {"k_slip", 25.0},
                                  {"out_gain", 0.1}, {"drop_rel", 0.0}}));
  FuzzyMat f(fast_config(values));
  for (int k = 0; k < 10; ++k) EXPECT_NEAR(f.step(engaged(5.0, 0.20)).v_slip_ref, 0.15, 1e-12) << k;
  EXPECT_NEAR(f.step(engaged(5.0, 0.22)).v_slip_ref, 0.15, 1e-12);  // Z: nothing
  EXPECT_EQ(f.counters().updates, 11u);
  EXPECT_EQ(f.counters().probe_updates, 0u);
}

TEST(FlcStep, RuleTableMustBeZeroOrOne) {
  auto cfg = fast_config();
  cfg.rule_table = 0.5;
  try {
    FuzzyMat f(cfg);
    FAIL() << "accepted rule_table 0.5";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "rule_table");
  }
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
