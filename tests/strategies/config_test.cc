// Every strategy's Config rejects out-of-range values with a message naming field, value and
// limit, both directly and through make_strategy; the registry lists the paper's order.
#include <gtest/gtest.h>

#include <algorithm>

#include <string>

#include "control/strategies/flc.h"
#include "control/strategies/po.h"
#include "control/strategies/pso.h"
#include "control/strategies/sg.h"
#include "control/slip_controller.h"
#include "control/strategy.h"

namespace matbench::control {
namespace {

TEST(Registry, ListsTheStrategiesInThePapersOrder) {
  std::vector<std::string> ids;
  for (const auto& s : strategies()) ids.push_back(s.id);
  EXPECT_EQ(ids, (std::vector<std::string>{"constant", "po", "sg", "flc", "pso", "es"}));
}

TEST(Registry, BuildsEveryMatStrategyWithItsDefaults) {
  for (const char* id : {"po", "sg", "flc", "pso", "es"}) {
    auto s = make_strategy(id, {}, 1);
    ASSERT_TRUE(s) << id;
    EXPECT_EQ(s->id(), id);
  }
}

TEST(Registry, EveryParameterHasAUnitADescriptionAndADefaultInsideItsLimits) {
  for (const auto& s : strategies()) {
    for (const auto& p : s.params) {
      EXPECT_FALSE(p.unit.empty()) << s.id << "." << p.name;
      EXPECT_GT(p.description.size(), 20u) << s.id << "." << p.name;
      EXPECT_LE(p.min, p.default_value) << s.id << "." << p.name;
      EXPECT_GE(p.max, p.default_value) << s.id << "." << p.name;
    }
  }
}

// For every parameter of every MAT strategy: a value above max and one below min are rejected
// by make_strategy with a ParamError naming the field, the value and the limit.
TEST(Registry, EveryMatParameterRejectsValuesOutsideItsLimitsNamingFieldValueAndLimit) {
  for (const char* id : {"po", "sg", "flc", "pso", "es"}) {
    const auto* info = find_strategy(id);
    ASSERT_NE(info, nullptr);
    for (const auto& p : info->params) {
      for (const bool above : {true, false}) {
        const double bad = above ? p.max + 1.0 : p.min - 1.0;
        try {
          make_strategy(id, {{std::string(p.name), bad}});
          ADD_FAILURE() << id << "." << p.name << " = " << bad << " accepted";
        } catch (const ParamError& e) {
          const std::string what = e.what();
          EXPECT_EQ(e.field(), p.name);
          EXPECT_NE(what.find(std::string(p.name) + " = " + format_number(bad)), std::string::npos) << what;
          EXPECT_NE(what.find(above ? "above the maximum " + format_number(p.max)
                                    : "below the minimum " + format_number(p.min)),
                    std::string::npos)
              << what;
        }
      }
    }
  }
}

TEST(Registry, RejectsAnUnknownParameterNamingIt) {
  try {
    make_strategy("sg", {{"v_slip_ref", 1.0}});
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "v_slip_ref");
    EXPECT_NE(std::string(e.what()).find("strategy 'sg'"), std::string::npos);
  }
}

template <class S>
std::string field_rejected(typename S::Config c) {
  try {
    if constexpr (std::is_same_v<S, ParticleSwarm>) {
      S s(c, 1);
    } else {
      S s(c);
    }
  } catch (const ParamError& e) {
    return e.field();
  }
  return "(accepted)";
}

TEST(Configs, RejectAConstructedConfigOutsideItsLimits) {
  auto po = PerturbObserve::Config::table().defaults();
  po.delta_a = -1;
  EXPECT_EQ(field_rejected<PerturbObserve>(po), "delta_a");
  auto sg = SteepestGradient::Config::table().defaults();
  sg.alpha = NAN;
  EXPECT_EQ(field_rejected<SteepestGradient>(sg), "alpha");
  auto flc = FuzzyMat::Config::table().defaults();
  flc.k_torque = 1e9;
  EXPECT_EQ(field_rejected<FuzzyMat>(flc), "k_torque");
  auto pso = ParticleSwarm::Config::table().defaults();
  pso.w = 1.5;  // the paper: w <= 1 for safety
  EXPECT_EQ(field_rejected<ParticleSwarm>(pso), "w");
}

TEST(Configs, RejectInconsistentRangesNamingTheField) {
  auto sg = SteepestGradient::Config::table().defaults();
  sg.v_min = 0.8;
  sg.v_max = 0.5;
  EXPECT_EQ(field_rejected<SteepestGradient>(sg), "v_min");
  auto flc = FuzzyMat::Config::table().defaults();
  flc.v_start = 2.0;
  flc.v_max = 1.0;
  EXPECT_EQ(field_rejected<FuzzyMat>(flc), "v_start");
  auto pso = ParticleSwarm::Config::table().defaults();
  pso.max_iter = 2.5;
  EXPECT_EQ(field_rejected<ParticleSwarm>(pso), "max_iter");
  auto po = PerturbObserve::Config::table().defaults();
  po.lead_idle = 0.5;
  po.lead_max = 0.2;
  EXPECT_EQ(field_rejected<PerturbObserve>(po), "lead_idle");
}

TEST(Registry, PassesAnFlcRuleBaseFromTheExtras) {
  auto rb = std::make_shared<FlcRuleBase>(FlcRuleBase::paper_default());
  rb->output.breakpoints = {-0.2, -0.1, 0.0, 0.1, 0.2};
  StrategyExtras x;
  x.flc_rules = rb;
  auto s = make_strategy("flc", {}, 1, x);
  auto* f = dynamic_cast<FuzzyMat*>(s.get());
  ASSERT_NE(f, nullptr);
  EXPECT_EQ(f->rules().output.breakpoints, rb->output.breakpoints);
}


// Presets (issue 14): every strategy has "default" (no values) first; the paper's five have
// "paper"; an unknown preset names the field and the presets there are.
TEST(StrategyPresets, DefaultFirstPaperForThePapersFiveAndAClearErrorOtherwise) {
  for (const auto& info : strategies()) {
    ASSERT_FALSE(info.presets.empty()) << info.id;
    EXPECT_EQ(info.presets.front().name, "default") << info.id;
    EXPECT_TRUE(info.presets.front().values.empty()) << info.id;
    const bool has_paper = info.presets.size() > 1 && info.presets[1].name == "paper";
    EXPECT_EQ(has_paper, info.id != "es") << info.id;
    for (const auto& p : info.presets) {
      // Every preset builds (values in range); its slip-block values are the run's, not the
      // strategy's (server/core/run.cc splits them the same way) and must be in that schema.
      ParamValues own;
      for (const auto& [name, v] : p.values) {
        if (SlipControlConfig::table().find(name)) {
          SlipControlConfig c;
          EXPECT_NO_THROW(c.set(name, v)) << info.id << " " << name;
        } else {
          own.emplace_back(name, v);
        }
      }
      auto s = make_strategy(info.id, own, 1);
      EXPECT_EQ(s->id(), info.id);
    }
    if (has_paper) {  // the paper's slip block: no slip-acceleration feedback
      const auto& v = info.presets[1].values;
      const auto it = std::find_if(v.begin(), v.end(), [](const auto& nv) { return nv.first == "accel_fb"; });
      ASSERT_NE(it, v.end()) << info.id;
      EXPECT_EQ(it->second, 0.0) << info.id;
    }
  }
  EXPECT_TRUE(preset_values("po", "default").empty());
  try {
    preset_values("es", "paper");
    FAIL() << "es has no paper preset";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "preset");
    EXPECT_NE(std::string(e.what()).find("default"), std::string::npos) << e.what();
  }
  EXPECT_THROW(preset_values("nope", "default"), ParamError);
}

}  // namespace
}  // namespace matbench::control
