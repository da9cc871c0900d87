#pragma once
// The test report of a run: one self-contained HTML file (inline SVG plots, inline CSS, no
// script, no network) with the record, configuration, sequence, verdicts, metrics per phase,
// the paper's four time panels (torque, speeds, slip, adhesion), mu-slip with the identified
// curves, and the events and alarms. What a test engineer files or mails.
#include <nlohmann/json.hpp>

#include <string>

#include "server/analysis/run_identify.h"

namespace matbench::analysis {

//! `identifications`: {phase: Identification JSON} (stored ones; phases missing there are
//! drawn without a curve). Metric cells carry data-phase, data-metric and data-value (full
//! precision, "null" for none) so a checker can compare them with GET /runs/{id}.
std::string html_report(const RunData& run, const nlohmann::json& identifications, const nlohmann::json& events);

}  // namespace matbench::analysis
