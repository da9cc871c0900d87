#pragma once
// JSON form of an FLC rule base (control/strategies/flc_default.json is the built-in default,
// rule_table 1; FlcRuleBase::paper_default() is the paper's, rule_table 0):
//   {"torque": {"unit": "N*m", "breakpoints": [-15, -7.5, 0, 7.5, 15]},
//    "slip":   {"unit": "m/s", "breakpoints": [-1, -0.5, 0, 0.5, 1]},
//    "output": {"unit": "m/s", "breakpoints": [-0.5, -0.25, 0, 0.25, 0.5]},
//    "rules":  {"NB": {"NB": "PS", "NS": "PB", "Z": "Z", "PS": "NB", "PB": "NS"}, ...}}
// rules[<torque-increment term>][<slip-increment term>] = <output term>; all 25 are required.
// Kept out of matbench_control (which links only Eigen): target matbench_control_json.
#include <nlohmann/json.hpp>

#include "control/strategies/flc.h"

namespace matbench::control {

//! Parses and validates a rule base; throws ParamError naming the field ("rules.NB.PS",
//! "torque.breakpoints[3]") on a missing rule, an unknown term or non-increasing breakpoints.
FlcRuleBase parse_flc_rules(const nlohmann::json& j);
//! The JSON form above (round-trips through parse_flc_rules).
nlohmann::json to_json(const FlcRuleBase& rb);

}  // namespace matbench::control
