#pragma once
// JSON form of a slip reference against train speed (constant slip's second mode):
//   {"train_speed_mps": [0, 5, 10], "v_slip_ref_mps": [1.0, 0.8, 0.5]}
// Kept out of matbench_control (which links only Eigen): target matbench_control_json.
#include <nlohmann/json.hpp>

#include "control/strategies/constant.h"

namespace matbench::control {

//! Parses and validates; throws ParamError naming the field ("train_speed_mps[2]",
//! "v_slip_ref_mps") on a missing or non-numeric entry, or what SlipSpeedTable::validate refuses.
SlipSpeedTable parse_slip_speed_table(const nlohmann::json& j);
//! The JSON form above (round-trips through parse_slip_speed_table).
nlohmann::json to_json(const SlipSpeedTable& t);

}  // namespace matbench::control
