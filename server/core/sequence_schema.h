#pragma once
// The numeric fields of a test sequence (top level, step actions, adhesion models) with unit,
// default, limits and description: the one table parse_sequence() checks values against and
// `matbench schema --json` / docs/reference/sequences.md print, so the two cannot drift.
#include <array>
#include <string_view>

#include "control/params.h"

namespace matbench::core {

//! One numeric field of a sequence object. `owner` is "sequence", an action name
//! ("torque_ramp", ...) or a model name ("double_exponential", ...). default_value is NaN
//! when the field is required.
struct SequenceField {
  std::string_view owner;
  ParamSpec spec;
};

inline constexpr double kRequired = __builtin_nan("");

inline constexpr std::array<SequenceField, 18> kSequenceFields{{
    {"sequence", {"duration_s", "s", kRequired, 0.01, 3600, "length of the sequence; the run stops when it ends"}},
    {"sequence", {"normal_force_N", "N", kRequired, 1, 5000, "wheel-on-roller normal force F_N for the whole test"}},
    {"sequence", {"roller_speed_rpm", "rpm", kRequired, 0, 200, "roller (not motor) speed the roller drive holds; 60 rpm = 1.571 m/s"}},
    {"step", {"at_s", "s", kRequired, 0, 3600, "sequence time of the step, in [0, duration_s]; steps must be in time order"}},
    {"torque_ramp", {"target_Nm", "N*m", kRequired, -28.1, 28.1, "operator torque reference T*_eW to reach (wheel motor rated torque 28.1 N*m)"}},
    {"torque_ramp", {"rate_Nm_per_s", "N*m/s", kRequired, 0.01, 1000, "slew rate of the torque reference towards target_Nm"}},
    {"roller_speed", {"rpm", "rpm", kRequired, 0, 200, "new roller speed set point"}},
    {"fault", {"duration_s", "s", kRequired, 0.001, 60, "how long the injected fault holds (simulated rig only)"}},
    {"double_exponential", {"a", "s/m", kRequired, 1e-6, 1000, "decay rate of the falling branch: mu = c (exp(-a v) - exp(-b v)); a < b"}},
    {"double_exponential", {"b", "s/m", kRequired, 1e-6, 1000, "rate of the rising branch near zero slip; must be greater than a"}},
    {"double_exponential", {"c", "-", kRequired, 1e-6, 5, "scale of the curve (the peak is below c)"}},
    {"polach", {"mu0", "-", kRequired, 1e-6, 2, "maximum friction coefficient at zero slip velocity"}},
    {"polach", {"A", "-", kRequired, 0, 1, "ratio of the limit friction at infinite slip velocity to mu0"}},
    {"polach", {"B", "s/m", kRequired, 0, 100, "exponential decay rate of friction with slip velocity"}},
    {"polach", {"kA", "-", kRequired, 1e-6, 10, "reduction factor of the stiffness in the adhesion area"}},
    {"polach", {"kS", "-", kRequired, 0, 10, "reduction factor of the stiffness in the slip area"}},
    {"polach", {"Kv", "s/m", kRequired, 1e-3, 1e4, "gradient of the tangential stress per slip velocity (contact stiffness over F_N)"}},
    {"table", {"points", "[m/s, -]", kRequired, 0, 100, "[[v_slip, mu], ...]: at least 2 pairs, v_slip strictly increasing in [0, 100] m/s, mu in [0, 2]; PCHIP between points"}},
}};

//! The spec of owner.name; nullptr when the table has none.
inline const ParamSpec* sequence_field(std::string_view owner, std::string_view name) {
  for (const auto& f : kSequenceFields)
    if (f.owner == owner && f.spec.name == name) return &f.spec;
  return nullptr;
}

//! Where errors send the user for the format.
inline constexpr std::string_view kSequenceDocs = "docs/sequences.md";

}  // namespace matbench::core
