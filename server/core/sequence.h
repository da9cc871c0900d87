#pragma once
// Test sequences as data (JSON), validated before anything moves.
//
// {"name": "...", "duration_s": 75, "normal_force_N": 450, "roller_speed_rpm": 60,
//  "adhesion": {"dry": MODEL, "wet": MODEL},
//  "steps": [{"at_s": 5, "action": "torque_ramp", "target_Nm": 10, "rate_Nm_per_s": 5,
//             "phase": "dry"}, ...]}
// MODEL = {"model":"double_exponential","a":..,"b":..,"c":..}
//       | {"model":"polach","mu0":..,"A":..,"B":..,"kA":..,"kS":..,"Kv":..}
//       | {"model":"table","points":[[v,mu],...]}
// Actions: torque_ramp {target_Nm, rate_Nm_per_s}, spray {on}, set_adhesion {model,
// target: "dry"(default)|"wet"}, roller_speed {rpm}. A step's optional "phase" starts a
// metrics phase at its time; a phase lasts until the next one starts or the sequence ends.
// A step with a phase may carry "criteria": [{"metric": NAME, "min": x, "max": y}, ...].
#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "plant/adhesion.h"
#include "server/core/rig_interface.h"

namespace matbench::core {

struct TorqueRamp {
  double target_Nm = 0;       //!< [N*m] operator torque reference to reach
  double rate_Nm_per_s = 5;   //!< [N*m/s] slew rate, > 0
};
struct Spray {
  bool on = false;
};
struct SetAdhesion {
  plant::AdhesionSpec model;
  bool wet = false;  //!< replaces the wet curve instead of the dry one
};
struct RollerSpeed {
  double rpm = 60;  //!< [rpm] roller (not motor) speed
};
//! Fault campaign stimulus (simulated rig only): the fault holds for duration_s.
struct InjectFault {
  FaultKind kind = FaultKind::drive_fault;
  double duration_s = 0.1;  //!< [s]
};
using Action = std::variant<TorqueRamp, Spray, SetAdhesion, RollerSpeed, InjectFault>;

//! A limit on one metric of a phase (OpenHTF-style measurement validator), e.g.
//! {"metric":"utilisation","min":0.97}: pass when min <= value <= max (each bound optional,
//! at least one given). See server/core/criteria.h for the verdicts.
struct Criterion {
  std::string metric;               //!< a PhaseMetrics field name (kMetricFields)
  std::optional<double> min, max;
};

struct Step {
  double at_s = 0;     //!< [s] sequence time of the step
  Action action;
  std::string phase;   //!< non-empty: a metrics phase of this name starts here
  std::vector<Criterion> criteria;  //!< limits on that phase's metrics (only with `phase`)
};

struct Phase {
  std::string name;
  double start_s = 0;  //!< [s]
  double end_s = 0;    //!< [s]
  std::vector<Criterion> criteria;
};

struct Sequence {
  std::string name;
  double duration_s = 75;
  double normal_force_N = 450;
  double roller_speed_rpm = 60;
  plant::AdhesionSpec dry, wet;
  std::vector<Step> steps;  //!< in time order (parse_sequence refuses others)

  //! The metrics phases, in time order (derived from the steps' `phase` names).
  std::vector<Phase> phases() const;
};

//! Parses and validates; throws ParamError whose field() is the JSON path ("steps[2].rate_Nm_per_s")
//! and whose message names the value and the limit.
Sequence parse_sequence(const nlohmann::json& j);
nlohmann::json to_json(const Sequence& s);
nlohmann::json adhesion_to_json(const plant::AdhesionSpec& spec);
plant::AdhesionSpec parse_adhesion(const nlohmann::json& j, const std::string& path);

//! Built-in sequences: "paper-dry-wet" (domain.md section 3), "paper-sim", and the braking
//! (wheel-slide protection) ones "wsp-low", "wsp-very-low", "wsp-change".
const std::vector<std::string>& builtin_sequence_names();
//! Throws ParamError(field "sequence") for an unknown name.
Sequence builtin_sequence(std::string_view name);
//! A built-in name, or a path to a JSON file.
Sequence load_sequence(std::string_view name_or_path);

}  // namespace matbench::core
