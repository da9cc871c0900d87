// Which configured curve each phase's identification replaces in the twin sequence.
#include "server/analysis/replay.h"

#include <gtest/gtest.h>

namespace matbench::analysis {
namespace {

using nlohmann::json;

json de(double a, double b, double c) { return {{"model", "double_exponential"}, {"a", a}, {"b", b}, {"c", c}}; }

TEST(TwinSequence, DryWetPhasesReplaceTheDryAndWetCurvesAndCoastingIsSkipped) {
  const json seq = core::to_json(core::builtin_sequence("paper-dry-wet"));
  std::vector<std::string> notes;
  const core::Sequence t = twin_sequence(
      seq, {{"dry", {{"model", de(0.3, 17, 0.65)}}}, {"wet", {{"model", de(1, 6, 0.45)}}}, {"coast", {{"model", de(0.1, 8, 0.3)}}}},
      &notes);
  EXPECT_EQ(std::get<plant::DoubleExponentialParams>(t.dry).a, 0.3);
  EXPECT_EQ(std::get<plant::DoubleExponentialParams>(t.wet).b, 6.0);
  EXPECT_EQ(notes, (std::vector<std::string>{"phase dry: dry curve", "phase wet: wet curve",
                                             "phase coast: skipped (the wet curve comes from an earlier phase)"}));
  EXPECT_EQ(t.name, "paper-dry-wet (identified)");
}

TEST(TwinSequence, SetAdhesionPhasesReplaceTheirStepsModels) {
  const json seq = core::to_json(core::builtin_sequence("paper-sim"));
  std::vector<std::string> notes;
  const core::Sequence t = twin_sequence(seq, {{"P1", {{"model", de(0.2, 20, 0.5)}}}, {"P2", {{"model", de(0.5, 12, 0.4)}}}},
                                         &notes);
  ASSERT_EQ(notes.size(), 2u);
  EXPECT_EQ(notes[1], "phase P2: set_adhesion at 7 s");
  bool found = false;
  for (const auto& st : t.steps)
    if (const auto* sa = std::get_if<core::SetAdhesion>(&st.action); sa && st.at_s == 7.0) {
      EXPECT_EQ(std::get<plant::DoubleExponentialParams>(sa->model).a, 0.5);
      found = true;
    }
  EXPECT_TRUE(found);
  // P3 untouched: its configured model.
  for (const auto& st : t.steps)
    if (const auto* sa = std::get_if<core::SetAdhesion>(&st.action); sa && st.at_s == 11.0)
      EXPECT_EQ(std::get<plant::DoubleExponentialParams>(sa->model).a, plant::profiles::p3().a);
}

TEST(TwinSequence, NoIdentifiedPhaseIsAnErrorNamingTheField) {
  const json seq = core::to_json(core::builtin_sequence("paper-dry-wet"));
  try {
    twin_sequence(seq, json::object());
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "identifications");
    EXPECT_NE(std::string(e.what()).find("run 'matbench identify' first"), std::string::npos);
  }
}

}  // namespace
}  // namespace matbench::analysis
