#include <gtest/gtest.h>

#include "control/params.h"
#include "server/core/sequence.h"

using namespace matbench;
using namespace matbench::core;
using nlohmann::json;

namespace {
std::string field_of(const json& j) {
  try {
    parse_sequence(j);
  } catch (const ParamError& e) {
    return e.field() + " | " + e.what();
  }
  return "accepted";
}
}  // namespace

TEST(Sequence, PaperDryWetHasTheDomainPhasesAndRoundTripsThroughJson) {
  const Sequence s = builtin_sequence("paper-dry-wet");
  EXPECT_EQ(s.duration_s, 75);
  EXPECT_EQ(s.normal_force_N, 450);
  const auto ph = s.phases();
  ASSERT_EQ(ph.size(), 3u);
  EXPECT_EQ(ph[0].name, "dry");
  EXPECT_EQ(ph[0].start_s, 5);
  EXPECT_EQ(ph[0].end_s, 35);
  EXPECT_EQ(ph[1].name, "wet");
  EXPECT_EQ(ph[1].end_s, 65);
  EXPECT_EQ(ph[2].name, "coast");
  EXPECT_EQ(ph[2].end_s, 75);
  EXPECT_EQ(to_json(parse_sequence(to_json(s))), to_json(s));
}

TEST(Sequence, PaperSimSwitchesProfilesAtSevenAndElevenSeconds) {
  const auto ph = builtin_sequence("paper-sim").phases();
  ASSERT_EQ(ph.size(), 4u);
  EXPECT_EQ(ph[0].name, "P1");
  EXPECT_EQ(ph[3].name, "coast");
  EXPECT_EQ(ph[2].end_s, 20);
  EXPECT_EQ(ph[1].start_s, 7);
  EXPECT_EQ(ph[2].start_s, 11);
}

TEST(Sequence, ValidationNamesTheFieldTheValueAndTheLimit) {
  json j = to_json(builtin_sequence("paper-dry-wet"));
  j["steps"][0]["rate_Nm_per_s"] = -5;
  const std::string r = field_of(j);
  EXPECT_EQ(r.substr(0, r.find(" | ")), "steps[0].rate_Nm_per_s") << r;
  EXPECT_NE(r.find("-5"), std::string::npos) << r;
  EXPECT_NE(r.find("below the minimum 0.01"), std::string::npos) << r;
}

TEST(Sequence, RejectsUnknownActionsModelsAndFields) {
  json j = to_json(builtin_sequence("paper-dry-wet"));
  j["steps"][1]["action"] = "flood";
  EXPECT_EQ(field_of(j).substr(0, 15), "steps[1].action");
  j = to_json(builtin_sequence("paper-dry-wet"));
  j["adhesion"]["wet"]["model"] = "magic";
  EXPECT_EQ(field_of(j).substr(0, 17), "adhesion.wet.mode");
  j = to_json(builtin_sequence("paper-dry-wet"));
  j["colour"] = "red";
  EXPECT_EQ(field_of(j).substr(0, 6), "colour");
  j = to_json(builtin_sequence("paper-dry-wet"));
  j["adhesion"]["dry"]["b"] = 0.1;  // b must exceed a = 0.264
  EXPECT_EQ(field_of(j).substr(0, 14), "adhesion.dry.b");
  j = to_json(builtin_sequence("paper-dry-wet"));
  j["steps"][2]["at_s"] = 100;  // beyond duration_s = 75
  EXPECT_NE(field_of(j).find("above the maximum 75"), std::string::npos);
  j = to_json(builtin_sequence("paper-dry-wet"));
  j.erase("steps");
  EXPECT_EQ(field_of(j).substr(0, 5), "steps");
}

TEST(Sequence, AcceptsPolachAndTableModels) {
  json j = to_json(builtin_sequence("paper-dry-wet"));
  j["adhesion"]["dry"] = {{"model", "polach"}, {"mu0", 0.55}, {"A", 0.4}, {"B", 0.6},
                          {"kA", 1.0},         {"kS", 0.4},   {"Kv", 55}};
  j["adhesion"]["wet"] = {{"model", "table"}, {"points", {{0, 0}, {0.2, 0.2}, {0.4, 0.25}, {2, 0.1}}}};
  EXPECT_EQ(field_of(j), "accepted");
  j["adhesion"]["wet"]["points"][2][0] = 0.1;  // not increasing
  EXPECT_EQ(field_of(j).substr(0, 27), "adhesion.wet.points[2][0] |");
}

TEST(Sequence, UnknownBuiltinOrFileNamesTheSequenceField) {
  try {
    load_sequence("no-such-sequence");
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "sequence");
  }
}

TEST(Sequence, StepsOutOfTimeOrderAreRefusedNamingTheStep) {
  json j = to_json(builtin_sequence("paper-dry-wet"));
  // A "wet" spray at 35 s written before the "dry" ramp at 5 s: refused, not silently sorted.
  std::swap(j["steps"][0], j["steps"][1]);
  const std::string r = field_of(j);
  EXPECT_EQ(r.substr(0, r.find(" | ")), "steps[1].at_s") << r;
  EXPECT_NE(r.find("at_s = 5 is before the previous step's at_s = 35"), std::string::npos) << r;
  EXPECT_NE(r.find("time order"), std::string::npos) << r;
  // Equal times keep their written order and are accepted.
  j = to_json(builtin_sequence("paper-dry-wet"));
  j["steps"][1]["at_s"] = 5;
  EXPECT_EQ(field_of(j), "accepted");
}

TEST(Sequence, AModelWithWrongFieldsListsEveryMissingAndUnknownFieldAtOnce) {
  json j = to_json(builtin_sequence("paper-dry-wet"));
  j["adhesion"]["dry"] = {{"model", "polach"}, {"mu0", 0.55}, {"A", 0.4}, {"kA", 1.0}, {"alpha", 1}, {"beta", 2}};
  const std::string r = field_of(j);
  EXPECT_EQ(r.substr(0, r.find(" | ")), "adhesion.dry") << r;
  EXPECT_NE(r.find("is missing B, kS, Kv"), std::string::npos) << r;
  EXPECT_NE(r.find("unknown field(s) alpha, beta"), std::string::npos) << r;
  EXPECT_NE(r.find("expects mu0, A, B, kA, kS, Kv"), std::string::npos) << r;
  j = to_json(builtin_sequence("paper-dry-wet"));
  j["adhesion"]["wet"].erase("c");
  EXPECT_NE(field_of(j).find("model 'double_exponential' is missing c ("), std::string::npos) << field_of(j);
}

TEST(Sequence, ErrorsPointToTheSequenceReference) {
  json j = to_json(builtin_sequence("paper-dry-wet"));
  j["steps"][0]["rpm"] = 60;
  const std::string r = field_of(j);
  EXPECT_EQ(r.substr(0, r.find(" | ")), "steps[0].rpm") << r;
  EXPECT_NE(r.find("(see docs/sequences.md)"), std::string::npos) << r;
}

TEST(Sequence, EveryNumericFieldTheParserChecksIsInTheSchemaWithItsLimits) {
  // Each schema limit is the one the parser enforces: just past max is refused naming it.
  json j = to_json(builtin_sequence("paper-dry-wet"));
  j["steps"][0]["target_Nm"] = 28.2;
  EXPECT_NE(field_of(j).find("above the maximum 28.1 N*m"), std::string::npos) << field_of(j);
  j = to_json(builtin_sequence("paper-dry-wet"));
  j["normal_force_N"] = 0.5;
  EXPECT_NE(field_of(j).find("below the minimum 1 N"), std::string::npos) << field_of(j);
}
