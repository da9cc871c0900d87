#pragma once
// The test record a run carries (issue 12): specimen (wheel/roller pair id), operator, notes,
// tags. Validated the same way for REST (POST /runs, PATCH /runs/{id}) and the CLI flags.
#include <nlohmann/json.hpp>

#include "db/run_store.h"

namespace matbench::analysis {

inline constexpr std::size_t kMaxIdLength = 100;       //!< [chars] specimen, operator, one tag
inline constexpr std::size_t kMaxNotesLength = 10000;  //!< [chars] notes
inline constexpr std::size_t kMaxTags = 20;

//! Copies "specimen", "operator", "notes", "tags" present in `j` into `r`; throws ParamError
//! naming the field, the value's problem and the limit. Other keys are ignored.
void apply_test_record(const nlohmann::json& j, db::RunRecord& r);

//! Checks a notes value (for PATCH): a string of at most kMaxNotesLength characters.
std::string checked_notes(const nlohmann::json& v);

}  // namespace matbench::analysis
