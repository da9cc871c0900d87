#pragma once
// Identification of a recorded run: which samples feed the fit, the JSON the CLI and REST
// print, and the per-phase driver both use. The run store and CSV reading are the I/O edge;
// identify() itself stays pure.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <istream>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "db/run_store.h"
#include "server/analysis/identify.h"
#include "server/core/sample.h"

namespace matbench::analysis {

//! The (v_slip, mu_hat) points of metrics phase `phase_index`: samples in the running state
//! with the slip controller engaged (the searching and steady samples; before engagement the
//! wheel creeps at the encoder's resolution and mu_hat follows the torque ramp, not the curve).
//! Samples before t_from [s] are left out (see PhaseWindow).
std::vector<SlipPoint> phase_points(std::span<const core::Sample> samples, int phase_index,
                                    double t_from = -1e300);

//! Which samples of metrics phase i identify its curve: those from t_from on. A phase whose
//! contact changes gradually (a `spray` step: the wetting transient) starts when the contact is
//! stationary: from the time the 1 s moving mean of mu_hat stays within 0.5 % of the phase's
//! steady mean (its last min(5 s, half the phase)) to the end. Before that the points lie
//! between two curves; the metrics' 2 % settling band is too loose for a fit (at 2 % the
//! residual wetting still tilts the near-peak points by ~0.001, which moves the fitted peak
//! slip of the flat wet curve by 0.1 m/s).
struct PhaseWindow {
  std::string name;
  double t_from = -1e300;  //!< [s] sequence time
  std::string note;        //!< why t_from was chosen, "" when the whole phase is used
};

//! The windows of a run: its sequence's (JSON) phases over its samples.
std::vector<PhaseWindow> phase_windows(const nlohmann::json& sequence, std::span<const core::Sample> samples);

//! [s] the time from which the 1 s moving mean of mu_hat of phase i stays within `band`
//! (relative) of the phase's steady mean; NaN when it never does (or the phase has no samples).
double stationary_from(std::span<const core::Sample> samples, int phase_index, double band = 0.005);

//! {"phase", "model": {...as sequences take it...}, "mu_peak", "v_peak", "rms",
//!  "slip_range": [lo, hi], "points", "confidence": {"level": 0.95, "<param>": {"value",
//!  "std_error", "lo", "hi"}, ..., "mu_peak": {...}, "v_peak": {...}}, "warnings": [...]}
nlohmann::json to_json(const IdentifyResult& r, const std::string& phase);

//! One phase's outcome: a result, or why there is none.
struct PhaseIdentification {
  std::string phase;
  int index = -1;
  std::optional<IdentifyResult> result;
  std::string error;  //!< IdentifyError's message when result is empty
  double t_from = -1e300;  //!< [s] window start used
  std::string note;
  //! The result's JSON (plus "t_from" [s] or null and "note" when a window was applied), or
  //! {"phase", "error"}.
  nlohmann::json to_json() const;
};

//! Identifies the phases (`phases[i]` is metrics phase i of the samples). With `only`
//! non-empty, just that phase (its name, or its index as text); an unknown one throws
//! ParamError(field "phase") listing the phases.
std::vector<PhaseIdentification> identify_phases(std::span<const core::Sample> samples,
                                                 const std::vector<PhaseWindow>& phases,
                                                 const std::string& only, const IdentifyConfig& cfg);

//! A stored run's phase names (from its sequence) and samples. Throws db::RunNotFound.
struct RunData {
  db::RunRecord record;
  std::vector<PhaseWindow> phases;
  std::vector<core::Sample> samples;
};
RunData load_run(const db::RunStore& store, std::int64_t id);

//! Samples from a CSV written by `run --csv` or GET /runs/{id}/samples?format=csv (columns by
//! header name; missing columns and empty fields are NaN). Throws ParamError(field "csv").
std::vector<core::Sample> read_csv_samples(std::istream& in);
//! Phases of CSV samples, named by their indices as text ("0", "1", ...), from t_from on.
std::vector<PhaseWindow> csv_phases(std::span<const core::Sample> samples, double t_from = -1e300);

//! Identifies phases of stored run `id` and stores each result with the run. The JSON is one
//! object with `only` set, else an array over the phases.
nlohmann::json identify_stored_run(db::RunStore& store, std::int64_t id, const std::string& only,
                                   const IdentifyConfig& cfg, bool* all_ok = nullptr);

}  // namespace matbench::analysis
