// The one place that knows every strategy id, its title and its schema.
#include <stdexcept>
#include <utility>

#include "control/slip_controller.h"
#include "control/strategies/constant.h"
#include "control/strategies/es.h"
#include "control/strategies/flc.h"
#include "control/strategies/po.h"
#include "control/strategies/pso.h"
#include "control/strategies/sg.h"
#include "control/strategy.h"

namespace matbench::control {
namespace {

template <class S>
typename S::Config config_of(const ParamValues& values, std::string_view id) {
  using Config = typename S::Config;
  const auto& table = Config::table();
  Config cfg = table.defaults();
  for (const auto& [name, v] : values) {
    if (!table.find(name)) {
      throw ParamError(name, "unknown parameter '" + name + "' for strategy '" + std::string(id) + "'");
    }
    table.set(cfg, name, v);
  }
  return cfg;
}

template <class S>
std::unique_ptr<Strategy> build(const ParamValues& values, std::string_view id) {
  return std::make_unique<S>(config_of<S>(values, id));
}

struct Entry {
  StrategyInfo info;
  std::unique_ptr<Strategy> (*make)(const ParamValues&, std::uint64_t seed, const StrategyExtras&);
};

std::vector<StrategyPreset> presets_of(const ParamValues* paper, std::string_view paper_description) {
  std::vector<StrategyPreset> out = {
      {"default", "the schema defaults: matbench's robust strategy (docs/strategies.md)", {}}};
  if (paper) {
    // The paper's slip block has no slip-acceleration feedback (ours against a runaway after a
    // drop, control/slip_controller.h): every paper preset turns it off.
    ParamValues v = *paper;
    v.emplace_back("accel_fb", 0.0);
    out.push_back({"paper", std::string(paper_description), std::move(v)});
  }
  return out;
}

template <class S>
StrategyInfo info_of(std::string id, std::string title, std::string_view paper_description) {
  const auto specs = S::Config::table().specs();
  const ParamValues paper = S::Config::paper_preset();
  return {std::move(id), std::move(title), specs, presets_of(&paper, paper_description)};
}

const std::vector<Entry>& entries() {
  static const std::vector<Entry> e = {
      {info_of<ConstantSlip>("constant", "Constant slip velocity",
                             "constant slip is the paper's own (section III-A): as default, with the paper's slip block (no slip-acceleration feedback)"),
       [](const ParamValues& v, std::uint64_t, const StrategyExtras& x) -> std::unique_ptr<Strategy> {
         return std::make_unique<ConstantSlip>(config_of<ConstantSlip>(v, "constant"), x.v_slip_ref_table);
       }},
      {info_of<PerturbObserve>("po", "MAT: Perturb and Observe", "P&O as the paper's eqs. 6-7 give it"),
       [](const ParamValues& v, std::uint64_t, const StrategyExtras&) { return build<PerturbObserve>(v, "po"); }},
      {info_of<SteepestGradient>("sg", "MAT: Steepest Gradient", "SG as the paper's eqs. 8-11 give it"),
       [](const ParamValues& v, std::uint64_t, const StrategyExtras&) { return build<SteepestGradient>(v, "sg"); }},
      {info_of<FuzzyMat>("flc", "MAT: Fuzzy Logic Control", "the pure FLC of the paper's section IV-A"),
       [](const ParamValues& v, std::uint64_t, const StrategyExtras& x) -> std::unique_ptr<Strategy> {
         const auto cfg = config_of<FuzzyMat>(v, "flc");
         if (x.flc_rules) return std::make_unique<FuzzyMat>(cfg, *x.flc_rules);
         return std::make_unique<FuzzyMat>(cfg);
       }},
      {info_of<ParticleSwarm>("pso", "MAT: Particle Swarm Optimisation", "PSO as the paper's eqs. 15-16 give it"),
       [](const ParamValues& v, std::uint64_t seed, const StrategyExtras&) -> std::unique_ptr<Strategy> {
         return std::make_unique<ParticleSwarm>(config_of<ParticleSwarm>(v, "pso"), seed);
       }},
      // Extremum seeking is not in the paper: it has no paper preset.
      {{"es", "MAT: Extremum Seeking", ExtremumSeeking::Config::table().specs(),
        presets_of(nullptr, {})},
       [](const ParamValues& v, std::uint64_t, const StrategyExtras&) { return build<ExtremumSeeking>(v, "es"); }},
  };
  return e;
}

}  // namespace

std::unique_ptr<Strategy> make_strategy(std::string_view id, const ParamValues& values,
                                        std::uint64_t seed, const StrategyExtras& extras) {
  // A run's values (a preset's too, e.g. the paper's accel_fb 0) also carry the slip block's and
  // the observer's names; those are theirs, not the strategy's. Any other name is checked.
  ParamValues own;
  for (const auto& nv : values)
    if (!SlipControlConfig::has(nv.first)) own.push_back(nv);
  for (const auto& e : entries())
    if (e.info.id == id) return e.make(own, seed, extras);
  std::string known;
  for (const auto& e : entries()) known += (known.empty() ? "" : ", ") + e.info.id;
  throw ParamError("strategy", "unknown strategy '" + std::string(id) + "' (known: " + known + ")");
}

ParamValues params_for(std::string_view id, const ParamValues& values) {
  ParamValues out;
  const StrategyInfo* info = find_strategy(id);
  if (!info) return out;
  for (const auto& [n, v] : values) {
    bool own = SlipControlConfig::has(n);
    for (const auto& p : info->params) own = own || p.name == n;
    if (own) out.emplace_back(n, v);
  }
  return out;
}

const std::vector<StrategyInfo>& strategies() {
  static const std::vector<StrategyInfo> v = [] {
    std::vector<StrategyInfo> out;
    for (const auto& e : entries()) out.push_back(e.info);
    return out;
  }();
  return v;
}

const StrategyInfo* find_strategy(std::string_view id) {
  for (const auto& s : strategies())
    if (s.id == id) return &s;
  return nullptr;
}

const ParamValues& preset_values(std::string_view id, std::string_view preset) {
  const StrategyInfo* info = find_strategy(id);
  if (!info) throw ParamError("strategy", "unknown strategy '" + std::string(id) + "'");
  std::string known;
  for (const auto& p : info->presets) {
    if (p.name == preset) return p.values;
    known += (known.empty() ? "" : ", ") + p.name;
  }
  throw ParamError("preset", "preset: strategy '" + std::string(id) + "' has no preset '" + std::string(preset) +
                                 "' (it has: " + known + ")");
}

}  // namespace matbench::control
