#pragma once
// Twin replay: the recorded run's sequence on the simulated rig with each phase's identified
// curve in place of the configured one, so a bench run can be reproduced (and other
// strategies tried) on the contact that was measured.
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "server/analysis/run_identify.h"
#include "server/core/run.h"

namespace matbench::analysis {

//! The run's sequence with its curves replaced by the identified ones. Which curve a phase
//! identifies: the model of a set_adhesion step at the phase's start if there is one, else the
//! wet curve while the spray is on, else the dry curve. The first phase to identify a curve
//! wins (coasting after the wet phase does not replace the wet fit). `notes` says what was
//! replaced and what was skipped. Throws ParamError(field "identifications") when none apply.
core::Sequence twin_sequence(const nlohmann::json& sequence, const nlohmann::json& identifications,
                             std::vector<std::string>* notes = nullptr);

//! The recorded run's configuration (strategy, its parameters, rig overrides, seed) with
//! `seq`; with `strategy` other than the recorded one, that strategy at its defaults.
core::RunConfig replay_config(const db::RunRecord& rec, const core::Sequence& seq, const std::string& strategy);

//! Runs the replay per strategy (default: the recorded one) and returns
//! {"run_id", "sequence": <twin sequence>, "replaced": [notes],
//!  "results": [{"strategy", "status", "phases": [{"name", "recorded": {mu_hat, search_time_s,
//!  ripple_pp, slip_mean}, "simulated": {...}}]}]}.
nlohmann::json replay(const RunData& run, const nlohmann::json& identifications, std::vector<std::string> strategies);

}  // namespace matbench::analysis
