#pragma once
// Export of a run's samples: CSV (MATLAB readtable / pandas read_csv as is: one header row of
// channel names, '.' decimal, empty field for NaN), JSON ({"run_id", "states":[names of the
// state codes], "channels":[{name,unit}], "samples":[[...],...]}), and MATLAB .mat via matio (one double column variable per channel
// plus a `meta` struct: run id, strategy, sequence name, status, units). Streamed: CSV and JSON
// are produced chunk by chunk through `sink`; .mat is written to a file then streamed.
#include <functional>
#include <string>
#include <string_view>

#include "db/run_store.h"

namespace matbench::db {

//! Receives output chunks; returns false to abort (client went away).
using Sink = std::function<bool(std::string_view chunk)>;

void export_csv(const RunStore& store, std::int64_t id, const SampleRange& range, const Sink& sink);
void export_json(const RunStore& store, std::int64_t id, const SampleRange& range, const Sink& sink);
//! Writes a MATLAB v7.3/v5 .mat file at `path` (throws std::runtime_error on failure).
void export_mat(const RunStore& store, std::int64_t id, const SampleRange& range,
                const std::string& path);
// CSV rows use core::csv_header() / core::append_csv_row() from server/core/sample.h, shared
// with `matbench run --csv`.

}  // namespace matbench::db
