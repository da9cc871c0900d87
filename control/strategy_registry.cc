// The one place that knows every strategy id, its title and its schema.
#include <stdexcept>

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

const std::vector<Entry>& entries() {
  static const std::vector<Entry> e = {
      {{"constant", "Constant slip velocity", ConstantSlip::Config::table().specs()},
       [](const ParamValues& v, std::uint64_t, const StrategyExtras&) { return build<ConstantSlip>(v, "constant"); }},
      {{"po", "MAT: Perturb and Observe", PerturbObserve::Config::table().specs()},
       [](const ParamValues& v, std::uint64_t, const StrategyExtras&) { return build<PerturbObserve>(v, "po"); }},
      {{"sg", "MAT: Steepest Gradient", SteepestGradient::Config::table().specs()},
       [](const ParamValues& v, std::uint64_t, const StrategyExtras&) { return build<SteepestGradient>(v, "sg"); }},
      {{"flc", "MAT: Fuzzy Logic Control", FuzzyMat::Config::table().specs()},
       [](const ParamValues& v, std::uint64_t, const StrategyExtras& x) -> std::unique_ptr<Strategy> {
         const auto cfg = config_of<FuzzyMat>(v, "flc");
         if (x.flc_rules) return std::make_unique<FuzzyMat>(cfg, *x.flc_rules);
         return std::make_unique<FuzzyMat>(cfg);
       }},
      {{"pso", "MAT: Particle Swarm Optimisation", ParticleSwarm::Config::table().specs()},
       [](const ParamValues& v, std::uint64_t seed, const StrategyExtras&) -> std::unique_ptr<Strategy> {
         return std::make_unique<ParticleSwarm>(config_of<ParticleSwarm>(v, "pso"), seed);
       }},
      {{"es", "MAT: Extremum Seeking", ExtremumSeeking::Config::table().specs()},
       [](const ParamValues& v, std::uint64_t, const StrategyExtras&) { return build<ExtremumSeeking>(v, "es"); }},
  };
  return e;
}

}  // namespace

std::unique_ptr<Strategy> make_strategy(std::string_view id, const ParamValues& values,
                                        std::uint64_t seed, const StrategyExtras& extras) {
  for (const auto& e : entries())
    if (e.info.id == id) return e.make(values, seed, extras);
  std::string known;
  for (const auto& e : entries()) known += (known.empty() ? "" : ", ") + e.info.id;
  throw ParamError("strategy", "unknown strategy '" + std::string(id) + "' (known: " + known + ")");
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

}  // namespace matbench::control
