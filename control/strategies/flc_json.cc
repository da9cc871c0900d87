#include "control/strategies/flc_json.h"

#include <string>

namespace matbench::control {

namespace {

using nlohmann::json;

const json& member(const json& j, const char* key, const std::string& path) {
  const std::string field = path.empty() ? key : path + "." + key;
  if (!j.is_object()) throw ParamError(path.empty() ? "flc_rules" : path, (path.empty() ? std::string("flc_rules") : path) + " must be a JSON object");
  const auto it = j.find(key);
  if (it == j.end()) throw ParamError(field, field + " is missing");
  return *it;
}

FlcTerm term_of(const json& j, const std::string& field) {
  if (j.is_string()) {
    const auto s = j.get<std::string>();
    for (std::size_t k = 0; k < kFlcTermNames.size(); ++k)
      if (s == kFlcTermNames[k]) return static_cast<FlcTerm>(k);
    throw ParamError(field, field + " = '" + s + "' is not a known term (NB NS Z PS PB)");
  }
  throw ParamError(field, field + " must be a term name (NB NS Z PS PB)");
}

FlcUniverse universe_of(const json& j, const char* name) {
  const json& u = member(j, name, "");
  const std::string path = name;
  const json& b = member(u, "breakpoints", path);
  const std::string field = path + ".breakpoints";
  if (!b.is_array() || b.size() != 5) {
    throw ParamError(field, field + " must be an array of 5 numbers (NB NS Z PS PB peaks)");
  }
  FlcUniverse out;
  for (std::size_t i = 0; i < 5; ++i) {
    if (!b[i].is_number()) {
      const std::string f = field + "[" + std::to_string(i) + "]";
      throw ParamError(f, f + " must be a number");
    }
    out.breakpoints[i] = b[i].get<double>();
  }
  return out;
}

}  // namespace

FlcRuleBase parse_flc_rules(const json& j) {
  if (!j.is_object()) throw ParamError("flc_rules", "flc_rules must be a JSON object");
  FlcRuleBase rb;
  rb.torque = universe_of(j, "torque");
  rb.slip = universe_of(j, "slip");
  rb.output = universe_of(j, "output");
  const json& rules = member(j, "rules", "");
  if (!rules.is_object()) throw ParamError("rules", "rules must be an object {dT term: {dv term: out term}}");
  for (const auto& [key, row] : rules.items()) {
    bool known = false;
    for (auto n : kFlcTermNames) known = known || key == n;
    if (!known) throw ParamError("rules." + key, "rules." + key + ": '" + key + "' is not a known term (NB NS Z PS PB)");
    if (!row.is_object()) throw ParamError("rules." + key, "rules." + key + " must be an object {dv term: out term}");
    for (const auto& [k2, v] : row.items()) {
      bool ok = false;
      for (auto n : kFlcTermNames) ok = ok || k2 == n;
      const std::string f = "rules." + key + "." + k2;
      if (!ok) throw ParamError(f, f + ": '" + k2 + "' is not a known term (NB NS Z PS PB)");
    }
  }
  for (std::size_t i = 0; i < 5; ++i) {
    const std::string ti(kFlcTermNames[i]);
    const auto row = rules.find(ti);
    if (row == rules.end()) throw ParamError("rules." + ti, "rules." + ti + " is missing (5 rules for dT = " + ti + ")");
    for (std::size_t k = 0; k < 5; ++k) {
      const std::string tk(kFlcTermNames[k]);
      const std::string f = "rules." + ti + "." + tk;
      const auto cell = row->find(tk);
      if (cell == row->end()) throw ParamError(f, f + " is missing (rule for dT = " + ti + ", dv = " + tk + ")");
      rb.rules[i][k] = term_of(*cell, f);
    }
  }
  rb.validate();
  return rb;
}

json to_json(const FlcRuleBase& rb) {
  auto uni = [](const FlcUniverse& u, const char* unit) {
    return json{{"unit", unit}, {"breakpoints", u.breakpoints}};
  };
  json rules = json::object();
  for (std::size_t i = 0; i < 5; ++i) {
    json row = json::object();
    for (std::size_t k = 0; k < 5; ++k)
      row[std::string(kFlcTermNames[k])] = std::string(kFlcTermNames[static_cast<int>(rb.rules[i][k])]);
    rules[std::string(kFlcTermNames[i])] = row;
  }
  return json{{"torque", uni(rb.torque, "N*m")},
              {"slip", uni(rb.slip, "m/s")},
              {"output", uni(rb.output, "m/s")},
              {"rules", rules}};
}

}  // namespace matbench::control
