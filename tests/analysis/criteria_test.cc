// Criteria in sequence phases: validation naming the field, and the verdict rules.
#include "server/core/criteria.h"

#include <gtest/gtest.h>

#include "control/params.h"

namespace matbench::core {
namespace {

using nlohmann::json;

json with_criteria(json dry, json wet = nullptr) {
  json s = to_json(builtin_sequence("paper-dry-wet"));
  for (auto& st : s["steps"]) {
    if (st.value("phase", "") == "dry") st["criteria"] = dry;
    if (st.value("phase", "") == "wet" && !wet.is_null()) st["criteria"] = wet;
  }
  return s;
}

std::string field_of(const json& s) {
  try {
    parse_sequence(s);
  } catch (const ParamError& e) {
    // Without the pointer to the sequence reference every sequence error ends with.
    std::string what = e.what();
    const std::string ref = " (see docs/sequences.md)";
    if (what.size() >= ref.size() && what.compare(what.size() - ref.size(), ref.size(), ref) == 0)
      what.resize(what.size() - ref.size());
    return e.field() + " | " + what;
  }
  return "accepted";
}

TEST(Criteria, AreParsedAndWrittenBackAsTheSequenceGaveThem) {
  const json c = json::array({{{"metric", "utilisation"}, {"min", 0.97}}, {{"metric", "search_time_s"}, {"max", 2.0}}});
  const Sequence s = parse_sequence(with_criteria(c));
  ASSERT_EQ(s.phases()[0].criteria.size(), 2u);
  EXPECT_EQ(s.phases()[0].criteria[0].metric, "utilisation");
  EXPECT_EQ(*s.phases()[0].criteria[0].min, 0.97);
  EXPECT_FALSE(s.phases()[0].criteria[0].max);
  EXPECT_EQ(to_json(s)["steps"][0]["criteria"], c);
  EXPECT_TRUE(s.phases()[1].criteria.empty());
}

TEST(Criteria, BadCriteriaAreRejectedNamingTheField) {
  EXPECT_EQ(field_of(with_criteria(json::array({{{"metric", "utilisaton"}, {"min", 1}}}))).substr(0, 35),
            "steps[0].criteria[0].metric | steps");
  EXPECT_NE(field_of(with_criteria(json::array({{{"metric", "utilisaton"}, {"min", 1}}}))).find("unknown metric \"utilisaton\" (known: t_start"),
            std::string::npos);
  EXPECT_EQ(field_of(with_criteria(json::array({{{"metric", "ripple_pp"}}}))),
            "steps[0].criteria[0] | steps[0].criteria[0]: needs \"min\" and/or \"max\"");
  EXPECT_EQ(field_of(with_criteria(json::array({{{"metric", "ripple_pp"}, {"max", "0.1"}}}))),
            "steps[0].criteria[0].max | steps[0].criteria[0].max: must be a finite number, got \"0.1\"");
  EXPECT_EQ(field_of(with_criteria(json::array({{{"metric", "ripple_pp"}, {"min", 0.2}, {"max", 0.1}}}))),
            "steps[0].criteria[0].min | steps[0].criteria[0].min: min = 0.2 is above max = 0.1");
  EXPECT_EQ(field_of(with_criteria(json::array({{{"metric", "ripple_pp"}, {"max", 0.1}, {"limit", 1}}}))),
            "steps[0].criteria[0].limit | steps[0].criteria[0].limit: unknown field");
  EXPECT_EQ(field_of(with_criteria(json::object())).substr(0, 17), "steps[0].criteria");
  json s = to_json(builtin_sequence("paper-dry-wet"));
  s["steps"].push_back({{"at_s", 70}, {"action", "spray"}, {"on", false}, {"criteria", json::array()}});
  EXPECT_EQ(field_of(s), "steps[3].criteria | steps[3].criteria: needs a \"phase\" on the same step (criteria judge a phase)");
}

json metrics(double util, json search) {
  return json::array({{{"name", "dry"}, {"utilisation", util}, {"search_time_s", search}},
                      {{"name", "wet"}, {"utilisation", 0.99}},
                      {{"name", "coast"}, {"utilisation", nullptr}}});
}

TEST(Criteria, VerdictsPerCriterionPhaseAndRun) {
  const Sequence s = parse_sequence(with_criteria(
      json::array({{{"metric", "utilisation"}, {"min", 0.97}}, {{"metric", "search_time_s"}, {"max", 2.0}}}),
      json::array({{{"metric", "utilisation"}, {"min", 0.98}, {"max", 1.0}}})));
  json m = metrics(0.99, 1.5);
  EXPECT_EQ(apply_criteria(s, m, true), "pass");
  EXPECT_EQ(m[0]["verdict"], "pass");
  EXPECT_EQ(m[0]["criteria"][0], json({{"metric", "utilisation"}, {"min", 0.97}, {"value", 0.99}, {"verdict", "pass"}}));
  EXPECT_EQ(m[2]["verdict"], nullptr);  // no criteria on coast
  EXPECT_EQ(m[2]["criteria"], json::array());

  m = metrics(0.96, 1.5);  // below min: fail, and the run fails
  EXPECT_EQ(apply_criteria(s, m, true), "fail");
  EXPECT_EQ(m[0]["criteria"][0]["verdict"], "fail");
  EXPECT_EQ(m[0]["criteria"][1]["verdict"], "pass");
  EXPECT_EQ(m[0]["verdict"], "fail");
  EXPECT_EQ(m[1]["verdict"], "pass");

  m = metrics(0.97, nullptr);  // a bound is inclusive; a search that never settled is not measured
  EXPECT_EQ(apply_criteria(s, m, true), "not_measured");
  EXPECT_EQ(m[0]["criteria"][0]["verdict"], "pass");
  EXPECT_EQ(m[0]["criteria"][1], json({{"metric", "search_time_s"}, {"max", 2.0}, {"value", nullptr},
                                       {"verdict", "not_measured"}}));

  m = metrics(0.96, nullptr);  // fail outranks not_measured
  EXPECT_EQ(apply_criteria(s, m, true), "fail");
  EXPECT_EQ(m[0]["verdict"], "fail");
}

TEST(Criteria, ARunCutShortCannotPassAndAPhaseNeverReachedIsNotMeasured) {
  const Sequence s = parse_sequence(with_criteria(json::array({{{"metric", "utilisation"}, {"min", 0.5}}}),
                                                  json::array({{{"metric", "utilisation"}, {"min", 0.5}}})));
  json m = json::array({{{"name", "dry"}, {"utilisation", 0.99}}});  // faulted in dry
  EXPECT_EQ(apply_criteria(s, m, false), "not_measured");
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[1]["name"], "wet");
  EXPECT_EQ(m[1]["verdict"], "not_measured");
  json ok = metrics(0.99, 1.0);
  EXPECT_EQ(apply_criteria(s, ok, false), "not_measured");
  // No criteria anywhere: no verdict.
  json none = metrics(0.99, 1.0);
  EXPECT_EQ(apply_criteria(builtin_sequence("paper-dry-wet"), none, true), "");
}

}  // namespace
}  // namespace matbench::core
