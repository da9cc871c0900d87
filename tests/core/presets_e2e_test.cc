// Presets end to end (issue 14): the paper's pure FLC against ours on the paper's sequences, the
// FLC's probe share, how run configs and comparisons take a preset, and constant slip with a
// slip reference against train speed in the closed loop.
#include <gtest/gtest.h>

#include <cmath>

#include "control/strategies/constant.h"
#include "server/core/compare.h"
#include "server/core/run.h"

using namespace matbench;
using namespace matbench::core;
using nlohmann::json;

namespace {

const PhaseMetrics& phase(const RunResult& r, const std::string& name) {
  for (const auto& p : r.phases)
    if (p.name == name) return p;
  throw std::runtime_error("no phase " + name);
}

RunResult run(const std::string& strategy, const std::string& preset, const std::string& sequence) {
  return run_simulated(run_config_from_json({{"strategy", strategy}, {"preset", preset}, {"sequence", sequence}}));
}

std::string field_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ParamError& e) {
    return e.field();
  }
  return "(no error)";
}

}  // namespace

// The check: the pure FLC (paper preset) ends below 95 % of P3's peak, ours >= 99.5 %.
TEST(FlcPresets, ThePurePaperFlcStallsBelowP3sPeakAndOursReachesIt) {
  const RunResult paper = run("flc", "paper", "paper-sim");
  const RunResult ours = run("flc", "default", "paper-sim");
  ASSERT_EQ(paper.state, RunState::completed);
  ASSERT_EQ(ours.state, RunState::completed);
  EXPECT_LT(phase(paper, "P3").utilisation, 0.95);
  EXPECT_GE(phase(ours, "P3").utilisation, 0.995);
  EXPECT_EQ(phase(paper, "P3").probe_share, 0.0);  // no probe: the inference set every step
}

// Ours is fuzzy: in steady state the inference, not the dead-zone probe, sets >= 80 % of the
// steps, and it still ends at >= 99.5 % of the peak on the paper's experiment.
TEST(FlcPresets, OursSetsMostStepsByInferenceAndHoldsThePeakOnDryAndWet) {
  const RunResult r = run("flc", "default", "paper-dry-wet");
  ASSERT_EQ(r.state, RunState::completed);
  for (const char* name : {"dry", "wet"}) {
    const PhaseMetrics& p = phase(r, name);
    EXPECT_LT(p.probe_share, 0.20) << name;
    EXPECT_GE(p.utilisation, 0.995) << name;
  }
}

TEST(RunConfigPresets, PresetValuesComeFirstAndTheUsersOwnWin) {
  const RunConfig c = run_config_from_json({{"strategy", "flc"}, {"preset", "paper"}, {"params", {{"probe_mps", 0.002}}}});
  EXPECT_EQ(c.preset, "paper");
  ASSERT_EQ(c.params.size(), 8u);  // 6 FLC values, the paper's slip block (accel_fb 0), the user's
  EXPECT_EQ(c.params[0], (std::pair<std::string, double>{"probe_mps", 0.0}));
  EXPECT_EQ(c.params[1], (std::pair<std::string, double>{"rule_table", 0.0}));
  EXPECT_EQ(c.params[5], (std::pair<std::string, double>{"drop_rel", 0.0}));
  EXPECT_EQ(c.params[6], (std::pair<std::string, double>{"accel_fb", 0.0}));
  EXPECT_EQ(c.params[7], (std::pair<std::string, double>{"probe_mps", 0.002}));
  const json eff = to_json(c);
  EXPECT_EQ(eff["preset"], "paper");
  EXPECT_EQ(eff["params"]["probe_mps"], 0.002);  // the user's value on top
  EXPECT_EQ(eff["params"]["rule_table"], 0.0);
}

TEST(RunConfigPresets, AnUnknownOrMissingPresetIsRefusedNamingTheField) {
  EXPECT_EQ(field_of([] { run_config_from_json({{"strategy", "flc"}, {"preset", "fast"}}); }), "preset");
  EXPECT_EQ(field_of([] { run_config_from_json({{"strategy", "es"}, {"preset", "paper"}}); }), "preset");
  EXPECT_EQ(field_of([] { run_config_from_json({{"strategy", "flc"}, {"preset", 1}}); }), "preset");
}

TEST(ComparePresets, PaperWithoutAListComparesThePapersFiveAndAListedEsIsRefused) {
  CompareRequest req = compare_request_from_json({{"preset", "paper"}, {"sequence", "paper-sim"}});
  EXPECT_EQ(req.preset, "paper");
  std::vector<std::string> ids;
  for (const auto& e : entries_of(req)) ids.push_back(e.strategy);
  EXPECT_EQ(ids, (std::vector<std::string>{"constant", "po", "sg", "flc", "pso"}));
  req.preset = "default";
  EXPECT_EQ(entries_of(req).size(), 6u);  // es too
  const RunConfig flc = config_for(compare_request_from_json({{"preset", "paper"}, {"params", {{"kp", 9.0}}}}), "flc", 3);
  EXPECT_EQ(flc.preset, "paper");
  EXPECT_EQ(flc.seed, 3u);
  EXPECT_EQ(flc.params, (control::ParamValues{{"probe_mps", 0.0}, {"rule_table", 0.0}, {"k_torque", 30.0},
                                               {"k_slip", 25.0}, {"out_gain", 0.1}, {"drop_rel", 0.0},
                                               {"accel_fb", 0.0}, {"kp", 9.0}}));
  EXPECT_EQ(field_of([] { compare(compare_request_from_json({{"preset", "paper"}, {"strategies", {"flc", "es"}}})); }),
            "preset");
  EXPECT_EQ(field_of([] { compare_request_from_json({{"preset", "fast"}}); }), "preset");
}

// The paper's second slip mode: v*_slip against train speed, in the closed loop. The roller is
// taken from 60 to 120 rpm; every period's reference is the table at that period's roller speed
// (linear between knots), and the slip follows it.
TEST(ConstantSlipTable, TheReferenceFollowsItsTableAsTheTrainSpeedChanges) {
  json seq = to_json(builtin_sequence("paper-dry-wet"));
  seq["name"] = "speed-ramp";
  // Steps are in time order: the speed change goes in before the spray at 35 s.
  json steps = json::array();
  bool inserted = false;
  for (const auto& st : seq["steps"]) {
    if (st["at_s"].get<double>() > 20.0 && !inserted) {
      steps.push_back({{"at_s", 20.0}, {"action", "roller_speed"}, {"rpm", 120.0}});
      inserted = true;
    }
    steps.push_back(st);
  }
  ASSERT_EQ(steps.size(), seq["steps"].size() + 1);
  seq["steps"] = steps;
  const json table = {{"train_speed_mps", {0.0, 1.0, 2.0, 4.0}}, {"v_slip_ref_mps", {1.0, 0.8, 0.6, 0.5}}};
  RunConfig c = run_config_from_json({{"strategy", "constant"}, {"sequence", seq}, {"v_slip_ref_table", table}});
  ASSERT_TRUE(c.extras.v_slip_ref_table);
  EXPECT_EQ(to_json(c)["v_slip_ref_table"], table);
  const control::SlipSpeedTable& t = *c.extras.v_slip_ref_table;
  double v_lo = 1e9, v_hi = 0, worst = 0, slip_err = 0;
  std::size_t n = 0;
  const RunResult r = run_simulated(c, [&](const Sample& s) {
    if (s.state != 2) return;  // running
    v_lo = std::min(v_lo, s.v_roller);
    v_hi = std::max(v_hi, s.v_roller);
    worst = std::max(worst, std::abs(s.v_slip_ref - t.at(s.v_roller)));
    if (s.slip_active > 0 && s.t > 30 && s.t < 35) {  // engaged, after the speed change settled
      slip_err += std::abs(s.v_slip - s.v_slip_ref);
      ++n;
    }
  });
  ASSERT_EQ(r.state, RunState::completed) << alarm_name(r.alarm);
  EXPECT_LT(worst, 1e-12);
  EXPECT_LT(v_lo, 2.0);  // the run crossed a knot: the table, not one value, was followed
  EXPECT_GT(v_hi, 2.0);
  ASSERT_GT(n, 0u);
  EXPECT_LT(slip_err / static_cast<double>(n), 0.05);  // [m/s] the slip PI follows the reference
  // Off the table's speed range the strategy refuses at validation, naming the field.
  EXPECT_EQ(field_of([&] {
              run_config_from_json({{"strategy", "constant"},
                                    {"v_slip_ref_table", {{"train_speed_mps", {0, 1}}, {"v_slip_ref_mps", {1, 9}}}}});
            }),
            "v_slip_ref_table.v_slip_ref_mps[1]");
  EXPECT_EQ(field_of([&] { run_config_from_json({{"strategy", "flc"}, {"v_slip_ref_table", table}}); }),
            "v_slip_ref_table");
}
