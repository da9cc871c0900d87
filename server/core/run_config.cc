// REST/CLI JSON -> RunConfig, validated before anything moves.
#include <cmath>
#include <limits>

#include "server/core/json_brief.h"
#include "control/strategies/constant_json.h"
#include "control/strategies/flc_json.h"
#include "server/core/run.h"

namespace matbench::core {

using nlohmann::json;

void apply_rig_overrides(plant::RigConfig& cfg, const json& j) {
  if (!j.is_object()) throw ParamError("rig", "rig: must be an object of {\"name\": value} overrides");
  const auto& table = plant::RigConfig::table();
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() == "kind") {
      if (!it->is_string() || it->get<std::string>() != "sim")
        throw ParamError("rig.kind", "rig.kind: only \"sim\" can be configured here");
      continue;
    }
    if (!it->is_number())
      throw ParamError("rig." + it.key(), "rig." + it.key() + ": must be a number, got " + brief_json(*it));
    if (it.key() == "normal_force_N")
      throw ParamError("rig.normal_force_N",
                       "rig.normal_force_N: the spring load is set per test by the sequence's normal_force_N");
    const double v = it->get<double>();
    if ((it.key() == "encoder_ppr" || it.key() == "speed_window") && v != std::floor(v))
      throw ParamError("rig." + it.key(), "rig." + it.key() + " = " + format_number(v) + " must be a whole number");
    if (!table.find(it.key())) {
      std::string known;
      for (const auto& b : table.bindings()) known += (known.empty() ? "" : ", ") + std::string(b.spec.name);
      throw ParamError("rig." + it.key(), "unknown parameter 'rig." + it.key() + "' (known: " + known +
                                              "; see 'matbench strategies' or docs/reference/parameters.md)");
    }
    table.set(cfg, it.key(), v, "rig.");
  }
  cfg.validate();
}

control::ParamValues parse_param_values(const json& p) {
  if (!p.is_object()) throw ParamError("params", "params: must be an object of {\"name\": number}");
  control::ParamValues out;
  for (auto it = p.begin(); it != p.end(); ++it) {
    if (!it->is_number())
      throw ParamError("params." + it.key(), "params." + it.key() + ": must be a number, got " + brief_json(*it));
    out.emplace_back(it.key(), it->get<double>());
  }
  return out;
}

namespace {
//! A ParamError of a nested parser, re-raised with the field under `prefix`.
[[noreturn]] void rethrow_under(const std::string& prefix, const ParamError& e) {
  const std::string what = e.what();
  if (e.field().empty()) throw ParamError(prefix, prefix + ": " + what);
  throw ParamError(prefix + "." + e.field(),
                   what.rfind(e.field(), 0) == 0 ? prefix + "." + what : prefix + "." + e.field() + ": " + what);
}
}  // namespace

std::shared_ptr<const control::FlcRuleBase> parse_flc_rules_field(const json& j) {
  // An engineer's FLC rule base and membership breakpoints (control/strategies/flc_default.json
  // is the paper's), validated now.
  try {
    return std::make_shared<const control::FlcRuleBase>(control::parse_flc_rules(j));
  } catch (const ParamError& e) {
    rethrow_under("flc_rules", e);
  }
}

std::shared_ptr<const control::SlipSpeedTable> parse_v_slip_ref_table_field(const json& j) {
  try {
    return std::make_shared<const control::SlipSpeedTable>(control::parse_slip_speed_table(j));
  } catch (const ParamError& e) {
    rethrow_under("v_slip_ref_table", e);
  }
}

RunConfig run_config_from_json(const json& j) {
  if (!j.is_object()) throw ParamError("body", "body: must be a JSON object");
  RunConfig c;
  if (j.contains("strategy")) {
    if (!j["strategy"].is_string()) throw ParamError("strategy", "strategy: must be a string");
    c.strategy = j["strategy"].get<std::string>();
  }
  if (!control::find_strategy(c.strategy)) {
    std::string known;
    for (const auto& s : control::strategies()) known += (known.empty() ? "" : ", ") + s.id;
    throw ParamError("strategy", "strategy: unknown strategy '" + c.strategy + "' (known: " + known + ")");
  }
  if (j.contains("preset")) {
    if (!j["preset"].is_string()) throw ParamError("preset", "preset: must be a string (\"default\" or \"paper\")");
    c.preset = j["preset"].get<std::string>();
  }
  // The preset's values first, the user's own on top (later values win in make_strategy).
  c.params = control::preset_values(c.strategy, c.preset);
  if (j.contains("params"))
    for (auto& nv : parse_param_values(j["params"])) c.params.push_back(std::move(nv));
  if (!j.contains("sequence")) {
    c.sequence = builtin_sequence("paper-dry-wet");
  } else if (j["sequence"].is_string()) {
    c.sequence = builtin_sequence(j["sequence"].get<std::string>());
  } else if (j["sequence"].is_object()) {
    try {
      c.sequence = parse_sequence(j["sequence"]);
    } catch (const ParamError& e) {
      throw ParamError("sequence." + e.field(), std::string("sequence.") + e.what());
    }
  } else {
    throw ParamError("sequence", "sequence: must be a built-in name or a sequence object");
  }
  if (j.contains("rig") && !j["rig"].is_null()) apply_rig_overrides(c.rig, j["rig"]);
  if (j.contains("seed")) {
    const json& s = j["seed"];
    if (!s.is_number_integer() || s.get<long long>() < 0)
      throw ParamError("seed", "seed: must be a non-negative integer, got " + brief_json(s));
    c.seed = s.get<std::uint64_t>();
  }
  if (j.contains("flc_rules") && !j["flc_rules"].is_null()) {
    if (c.strategy != "flc")
      throw ParamError("flc_rules", "flc_rules: only strategy 'flc' uses a rule base, this run is '" + c.strategy + "'");
    c.extras.flc_rules = parse_flc_rules_field(j["flc_rules"]);
  }
  if (j.contains("v_slip_ref_table") && !j["v_slip_ref_table"].is_null()) {
    if (c.strategy != "constant")
      throw ParamError("v_slip_ref_table", "v_slip_ref_table: only strategy 'constant' takes a slip reference "
                                           "against train speed, this run is '" + c.strategy + "'");
    c.extras.v_slip_ref_table = parse_v_slip_ref_table_field(j["v_slip_ref_table"]);
  }
  if (j.contains("period_s")) {
    if (!j["period_s"].is_number()) throw ParamError("period_s", "period_s: must be a number");
    c.period_s = j["period_s"].get<double>();
  }
  // Build once to validate the strategy and slip-block parameters (names and ranges) now.
  {
    struct NullRig final : Rig {
      std::string kind() const override { return "sim"; }
      Feedback read() override { return {}; }
      void write(const Command&) override {}
      void sync(double) override {}
      void safe_stop() override {}
      bool set_adhesion(bool, std::shared_ptr<const plant::AdhesionCurve>) override { return true; }
      bool set_normal_force(double) override { return true; }
      bool supports_scenarios() const override { return true; }
    } null_rig;
    Run probe(c, null_rig);
  }
  return c;
}

json to_json(const RunConfig& c) {
  json params = json::object();
  // Effective values: the block's and the strategy's schema defaults with overrides applied.
  control::SlipControlConfig block;
  for (const auto& [n, v] : control::SlipControlConfig::table().values(block)) params[n] = v;
  for (const auto& [n, v] : control::DisturbanceObserverConfig::table().values(block.dob)) params[n] = v;
  if (const auto* info = control::find_strategy(c.strategy))
    for (const auto& p : info->params) params[std::string(p.name)] = p.default_value;
  for (const auto& [n, v] : c.params) params[n] = v;
  json rig = json::object();
  rig["kind"] = "sim";
  for (const auto& [n, v] : plant::RigConfig::table().values(c.rig)) rig[n] = v;
  json out = {{"strategy", c.strategy}, {"preset", c.preset}, {"params", params},  {"sequence", to_json(c.sequence)},
              {"rig", rig},             {"seed", c.seed},    {"period_s", c.period_s}};
  if (c.extras.flc_rules) out["flc_rules"] = control::to_json(*c.extras.flc_rules);
  if (c.extras.v_slip_ref_table) out["v_slip_ref_table"] = control::to_json(*c.extras.v_slip_ref_table);
  return out;
}

}  // namespace matbench::core
