#pragma once
// Verdicts of a run against its sequence's criteria (OpenHTF measurements with validators).
//  - a criterion:  "pass" when its metric's value lies in [min, max] (each bound optional),
//                  "fail" outside, "not_measured" when the phase has no such value (a search
//                  that never settled is null, a phase the run never reached has no metrics)
//  - a phase:      "fail" if any of its criteria fails, else "not_measured" if any was not
//                  measured, else "pass"; null when it has no criteria
//  - the run:      the same over its phases; a run that did not complete cannot pass (at best
//                  "not_measured": what it did not run was not measured); "" when the
//                  sequence has no criteria at all
#include <nlohmann/json.hpp>

#include <string>

#include "server/core/sequence.h"

namespace matbench::core {

//! Adds to each phase object of `phases` (the `run --json` / stored metrics array, matched by
//! "name") a "verdict" (string or null) and "criteria": [{"metric", "min"|"max", "value",
//! "verdict"}], and appends an entry with no metrics for a criteria phase missing from the
//! array. Returns the overall verdict ("" when the sequence has no criteria).
std::string apply_criteria(const Sequence& seq, nlohmann::json& phases, bool completed);

}  // namespace matbench::core
