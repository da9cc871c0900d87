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

#include "control/disturbance_observer.h"
#include "db/run_store.h"
#include "plant/rig.h"
#include "server/analysis/identify.h"
#include "server/core/sample.h"

namespace matbench::analysis {

//! The (v_slip, mu_hat) points of metrics phase `phase_index`: samples in the running state
//! with the slip controller engaged (the searching and steady samples; before engagement the
//! wheel creeps at the encoder's resolution and mu_hat follows the torque ramp, not the curve).
//! Samples before t_from [s] are left out (see PhaseWindow).
std::vector<SlipPoint> phase_points(std::span<const core::Sample> samples, int phase_index,
                                    double t_from = -1e300);

//! How identification pairs mu_hat with slip (fit_points). The observer (eq. 14) gives
//!   mu_hat = (T_e - beta w - J a_f) / k,  a_f = d/dt LPF_tau(w),  k = F_N r_W / Rg_W,
//! with the drive's torque estimate T_e unfiltered, the acceleration filtered by tau and the
//! speed w itself the encoders' mean over N periods. So mu_hat - mu = J (dw/dt - a_f) / k, about
//! J tau d2w/dt2 / k: under a strategy's periodic slip (FLC's probe, P&O's steps) that error is in
//! antiphase with the slip's deviation and tilts the points (measured on the paper-dry-wet FLC
//! run, wet phase: +0.004 at 0.32 m/s to -0.006 at 0.41 m/s), which moved the fitted wet
//! double-exponential peak from 0.35 to 0.26 m/s. Filtering every term of the torque balance
//! alike, H = LPF_tau after the N-period mean, gives the consistent pair
//!   mu_c = mu_hat + (H[T_e] - T_e) / k_hat  (= H[mu], up to beta's share),  v_c = LPF_tau(v_slip)
//! (= H[v_slip]), which lies on the curve to 2e-4 there. k_hat is the least-squares ratio of T_e
//! to mu_hat over the run's slip-controlled samples (the beta w and J a_f terms bias it by ~1 %,
//! of a correction below 0.01: < 1e-4 in mu).
struct PointFilter {
  //! [s] the run's dob_tau_s (default 0.02); 0 = the raw (v_slip, mu_hat) pairs
  double observer_tau_s = control::DisturbanceObserverConfig{}.tau_s;
  //! [periods] the rig's encoder speed window (default 10)
  int speed_window = static_cast<int>(plant::RigConfig{}.speed_window);
};

//! The run's PointFilter: dob_tau_s from its parameters, speed_window from its rig (its value or
//! its overrides'); the schema defaults where the record has none (a CSV, a CAN rig).
PointFilter point_filter_of(const nlohmann::json& params, const nlohmann::json& rig);

//! The points identification fits for metrics phase `phase_index`: the samples phase_points
//! selects, each as the observer-matched pair (v_c, mu_c) of PointFilter, the filters run over
//! the whole recording in time order (restarted after a non-finite value). With
//! observer_tau_s = 0, or no usable torque-to-mu ratio, the raw pairs of phase_points.
std::vector<SlipPoint> fit_points(std::span<const core::Sample> samples, int phase_index, double t_from,
                                  const PointFilter& pf);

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
//! Points by fit_points with `pf`.
std::vector<PhaseIdentification> identify_phases(std::span<const core::Sample> samples,
                                                 const std::vector<PhaseWindow>& phases,
                                                 const std::string& only, const IdentifyConfig& cfg,
                                                 const PointFilter& pf = {});

//! A stored run's phase names (from its sequence) and samples. Throws db::RunNotFound.
struct RunData {
  db::RunRecord record;
  std::vector<PhaseWindow> phases;
  std::vector<core::Sample> samples;
  PointFilter filter;  //!< point_filter_of(record.params, record.rig)
};
RunData load_run(const db::RunStore& store, std::int64_t id);

//! Samples from a CSV written by `run --csv` or GET /runs/{id}/samples?format=csv (columns by
//! header name; missing columns and empty fields are NaN). Throws ParamError(field "csv").
//! `params`, when given, receives the metadata block's `# params:` object (null when absent or
//! not a JSON object), so that the observer-matching filter uses the run's `dob_tau_s`.
std::vector<core::Sample> read_csv_samples(std::istream& in, nlohmann::json* params = nullptr);
//! Phases of CSV samples, named by their indices as text ("0", "1", ...), from t_from on.
std::vector<PhaseWindow> csv_phases(std::span<const core::Sample> samples, double t_from = -1e300);

//! Identifies phases of stored run `id` and stores each result with the run. The JSON is one
//! object with `only` set, else an array over the phases.
nlohmann::json identify_stored_run(db::RunStore& store, std::int64_t id, const std::string& only,
                                   const IdentifyConfig& cfg, bool* all_ok = nullptr);

}  // namespace matbench::analysis
