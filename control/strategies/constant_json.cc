#include "control/strategies/constant_json.h"

#include <string>

namespace matbench::control {

namespace {
std::vector<double> numbers(const nlohmann::json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end()) throw ParamError(key, std::string(key) + " is missing");
  if (!it->is_array()) throw ParamError(key, std::string(key) + " must be an array of numbers");
  // Refused before copying: a huge array costs nothing but this check.
  if (it->size() > SlipSpeedTable::kMaxKnots)
    throw ParamError(key, std::string(key) + ": " + std::to_string(it->size()) + " knots, at most " +
                              std::to_string(SlipSpeedTable::kMaxKnots));
  std::vector<double> out;
  for (std::size_t i = 0; i < it->size(); ++i) {
    if (!(*it)[i].is_number()) {
      const std::string f = std::string(key) + "[" + std::to_string(i) + "]";
      throw ParamError(f, f + " must be a number");
    }
    out.push_back((*it)[i].get<double>());
  }
  return out;
}
}  // namespace

SlipSpeedTable parse_slip_speed_table(const nlohmann::json& j) {
  if (!j.is_object())
    throw ParamError("", "must be an object {\"train_speed_mps\": [...], \"v_slip_ref_mps\": [...]}");
  for (const auto& [k, v] : j.items())
    if (k != "train_speed_mps" && k != "v_slip_ref_mps")
      throw ParamError(k, k + ": unknown field (known: train_speed_mps, v_slip_ref_mps)");
  SlipSpeedTable t;
  t.train_speed_mps = numbers(j, "train_speed_mps");
  t.v_slip_ref_mps = numbers(j, "v_slip_ref_mps");
  t.validate();
  return t;
}

nlohmann::json to_json(const SlipSpeedTable& t) {
  return {{"train_speed_mps", t.train_speed_mps}, {"v_slip_ref_mps", t.v_slip_ref_mps}};
}

}  // namespace matbench::control
