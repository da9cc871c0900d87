// `matbench strategies [ID]`: the parameter schema without a running server, and the hidden
// `matbench schema --json`: every parameter, channel, sequence field and metric the code knows,
// from the same tables the code validates with (scripts/gen-docs renders docs/reference/ from it).
#include "server/cli/strategies_cli.h"

#include <cmath>
#include <cstring>
#include <iomanip>
#include <iostream>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "control/disturbance_observer.h"
#include "control/slip_controller.h"
#include "control/strategy.h"
#include "plant/rig.h"
#include "server/core/metrics.h"
#include "server/core/run.h"
#include "server/core/sample.h"
#include "server/core/sequence_schema.h"

using nlohmann::json;

namespace matbench::cli {
namespace {

//! Unit and definition of each metric of kMetricFields (matched by name: a metric without an
//! entry here shows with an empty unit and description, which the docs test refuses).
struct MetricDoc {
  std::string_view name, unit, description;
};
constexpr MetricDoc kMetricDocs[] = {
    {"t_start", "s", "start of the phase (sequence time of the step that names it)"},
    {"t_end", "s", "end of the phase (start of the next phase, or the end of the sequence)"},
    {"mu_hat", "-", "mean of the estimated adhesion coefficient mu^ (eq. 12) over the steady window"},
    {"mu_true", "-", "mean of the true adhesion coefficient over the steady window (simulated rig)"},
    {"mu_peak", "-", "mean of the peak adhesion of the curve in force over the steady window (simulated rig)"},
    {"utilisation", "-", "mu_true / mu_peak over the steady window, a fraction (1 = the peak is used); null while coasting"},
    {"search_time_s", "s", "from max(phase start, slip-control activation) until the 100 ms moving mean of mu^ enters "
                           "and stays for 1 s within 2 % of its steady value; null when it never settles"},
    {"ripple_pp", "-", "(max - min) / mean of the torque estimate over the steady window, a fraction; null while coasting"},
    {"ripple_std", "-", "standard deviation / mean of the torque estimate over the steady window, a fraction"},
    {"slip_mean", "m/s", "mean slip velocity over the steady window"},
    {"slip_max", "m/s", "largest slip velocity over the steady window"},
    {"slip_peak", "m/s", "mean over the steady window of the slip velocity at the curve's peak (simulated rig)"},
    {"slip_error", "m/s", "slip_mean - slip_peak: how far the operating point sits from the peak (> 0: beyond it)"},
    {"tracking", "-", "integral of mu_true over the whole phase / integral of mu_peak (transients included; simulated rig), a fraction"},
    {"recovery_s", "s", "after an instant adhesion change in the phase: time until mu_true stays within 2 % of the new peak"},
    {"probe_share", "-", "of the strategy's search updates in the steady window, the fraction its dead-zone probe set "
                         "(not its own law), a fraction; null for a strategy that does not count its probe steps (today every one but flc)"},
};

const MetricDoc* metric_doc(std::string_view n) {
  for (const auto& d : kMetricDocs)
    if (d.name == n) return &d;
  return nullptr;
}

json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json spec_json(const ParamSpec& p) {
  return {{"name", p.name}, {"unit", p.unit}, {"default", num(p.default_value)}, {"min", p.min}, {"max", p.max},
          {"description", p.description}};
}

json specs_json(const std::vector<ParamSpec>& v) {
  json a = json::array();
  for (const auto& p : v) a.push_back(spec_json(p));
  return a;
}

//! [{"name", "description", "values": {"param": value}}], "default" first (docs/strategies.md "Presets").
json presets_json(const control::StrategyInfo& s) {
  json a = json::array();
  for (const auto& p : s.presets) {
    json v = json::object();
    for (const auto& [n, x] : p.values) v[n] = x;
    a.push_back({{"name", p.name}, {"description", p.description}, {"values", v}});
  }
  return a;
}

json strategy_json(const control::StrategyInfo& s) {
  return {{"id", s.id}, {"title", s.title}, {"params", specs_json(s.params)}, {"presets", presets_json(s)}};
}

std::vector<ParamSpec> slip_block_specs() {
  auto v = control::SlipControlConfig::table().specs();
  for (const auto& p : control::DisturbanceObserverConfig::table().specs()) v.push_back(p);
  return v;
}

json schema_json() {
  json out;
  out["version"] = MATBENCH_VERSION;
  json st = json::array();
  for (const auto& s : control::strategies()) st.push_back(strategy_json(s));
  out["strategies"] = st;
  out["slip_block"] = specs_json(slip_block_specs());
  out["safety"] = specs_json(core::SafetyConfig::table().specs());
  out["rig"] = specs_json(plant::RigConfig::table().specs());
  json ch = json::array();
  for (const auto& c : core::kChannels) ch.push_back({{"name", c.name}, {"unit", c.unit}, {"description", c.description}});
  out["channels"] = ch;
  json states = json::array();
  for (std::size_t i = 0; i < core::kRunStateNames.size(); ++i)
    states.push_back({{"code", i}, {"name", core::kRunStateNames[i]}});
  out["states"] = states;
  json sf = json::array();
  for (const auto& f : core::kSequenceFields) {
    json o = spec_json(f.spec);
    o["owner"] = f.owner;
    o["required"] = std::isnan(f.spec.default_value);
    sf.push_back(o);
  }
  out["sequence_fields"] = sf;
  json mf = json::array();
  for (const auto& m : core::kMetricFields) {
    const MetricDoc* d = metric_doc(m.name);
    mf.push_back({{"name", m.name}, {"unit", d ? d->unit : ""}, {"description", d ? d->description : ""}});
  }
  out["metrics"] = mf;
  return out;
}

std::string known_ids() {
  std::string k;
  for (const auto& s : control::strategies()) k += (k.empty() ? "" : ", ") + s.id;
  return k;
}

void print_table(const char* title, const std::vector<ParamSpec>& v) {
  std::cout << title << "\n";
  std::size_t w = 4;
  for (const auto& p : v) w = std::max(w, p.name.size());
  std::cout << "  " << std::left << std::setw(static_cast<int>(w)) << "name" << "  " << std::setw(8) << "unit"
            << std::right << std::setw(10) << "default" << std::setw(10) << "min" << std::setw(10) << "max"
            << "  description\n";
  for (const auto& p : v)
    std::cout << "  " << std::left << std::setw(static_cast<int>(w)) << p.name << "  " << std::setw(8) << p.unit
              << std::right << std::setw(10) << format_number(p.default_value) << std::setw(10)
              << format_number(p.min) << std::setw(10) << format_number(p.max) << "  " << p.description << "\n";
}

constexpr const char* kStrategiesHelp =
    "Usage: matbench strategies [ID] [--json]\n"
    "Prints the strategies and their parameters (name, unit, default, min, max, description):\n"
    "what `run --set name=value` and REST `params` accept. With ID, only that strategy plus the\n"
    "slip-control block every strategy shares, and each strategy's presets (`run --preset`).\n"
    "  --json     print the schema as JSON (as REST GET /api/v1/strategies lists it)\n"
    "  --version  print the version\n";

}  // namespace

int strategies_main(int argc, char** argv) {
  std::string id;
  bool as_json = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kStrategiesHelp;
      return 0;
    }
    if (a == "--version") {
      std::cout << "matbench " << MATBENCH_VERSION << "\n";
      return 0;
    }
    if (a == "--json") {
      as_json = true;
    } else if (a.rfind("-", 0) == 0 || !id.empty()) {
      std::cerr << "matbench strategies: unexpected argument '" << a << "'\n" << kStrategiesHelp;
      return 2;
    } else {
      id = a;
    }
  }
  if (!id.empty() && !control::find_strategy(id)) {
    std::cerr << "matbench strategies: unknown strategy '" << id << "' (known: " << known_ids() << ")\n";
    return 2;
  }
  const auto block = slip_block_specs();
  if (as_json) {
    json st = json::array();
    for (const auto& s : control::strategies())
      if (id.empty() || s.id == id) st.push_back(strategy_json(s));
    std::cout << json{{"strategies", st}, {"slip_block", specs_json(block)}}.dump(2) << "\n";
    return 0;
  }
  for (const auto& s : control::strategies()) {
    if (!id.empty() && s.id != id) continue;
    const std::string title = s.id + ": " + s.title;
    if (s.params.empty())
      std::cout << title << "\n  (no parameters of its own)\n";
    else
      print_table(title.c_str(), s.params);
    for (const auto& p : s.presets) {
      std::cout << "  preset " << p.name << ":";
      for (const auto& [n, x] : p.values) std::cout << " " << n << "=" << format_number(x);
      std::cout << (p.values.empty() ? " (schema defaults)" : "") << " -- " << p.description << "\n";
    }
    std::cout << "\n";
  }
  print_table("slip-control block (every strategy):", block);
  return 0;
}

int schema_main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--version") {
      std::cout << "matbench " << MATBENCH_VERSION << "\n";
      return 0;
    }
    if (a != "--json") {
      std::cerr << "matbench schema: usage: matbench schema --json (the schema docs/reference/ is generated from)\n";
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  std::cout << schema_json().dump(2) << "\n";
  return 0;
}

}  // namespace matbench::cli
