#pragma once
// The metrics tables `run` and `compare` print for a person. One vocabulary: every column is
// named exactly as the JSON/CSV/REST field (docs/reference/metrics.md), and a second header row
// gives its unit. The fractions utilisation, tracking, ripple_pp and ripple_std are shown in
// percent (unit "%") here and only here: JSON, CSV and REST carry them as fractions.
#include <nlohmann/json.hpp>

#include <ostream>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace matbench::cli {

struct TableColumn {
  std::string_view name;  //!< the metric's JSON name
  std::string_view unit;  //!< as printed ("%" for a fraction shown x100)
  double scale;           //!< printed value = scale * stored value
  const char* format;     //!< printf format of the printed value
};

//! The metric columns, in order.
const std::vector<TableColumn>& table_columns();

//! One table: a header row (`first` then the column names), a unit row, then one row per
//! (label, phase metrics object); a missing or null metric prints as "-". With `suffix` (e.g.
//! "_std") the values are read from "<name><suffix>".
struct TableRow {
  std::string label;
  nlohmann::json phase;
  std::string suffix;
};
void print_metrics_table(std::ostream& os, const std::string& first, const std::vector<TableRow>& rows);

//! A comparison (core::compare / compare_stored JSON) side by side: one table per phase, one row
//! per label (and a "+-" spread row under each with several seeds).
void print_comparison(std::ostream& os, const nlohmann::json& comparison);

//! The same as CSV (machine output: fractions, not percent): a `#` metadata block with units,
//! then "phase,label,strategy,<metrics...>" (and "<metric>_std" with several seeds), one row per
//! phase and label.
void write_comparison_csv(std::ostream& os, const nlohmann::json& comparison);

}  // namespace matbench::cli
