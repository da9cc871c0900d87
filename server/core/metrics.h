#pragma once
// Comparison metrics per phase (domain.md section 4; paper Figs. "comparison_charts").
//  - steady window: the last min(steady_window_s, half the phase) of the phase
//  - mu_hat, mu_true, mu_peak: means over the steady window; utilisation = mu_true / mu_peak
//  - search_time_s: from max(phase start, slip-control activation) to the first time the
//    100-ms moving mean of mu_hat enters and stays within 2 % of its steady value for 1 s
//    (NaN / JSON null when it never settles)
//  - ripple_pp = (max - min) / mean of the torque estimate over the steady window,
//    ripple_std = std / mean; ripple and utilisation are NaN (null) when the mean torque is
//    below 0.1 N*m (coasting)
//  - slip_mean, slip_max over the steady window; slip_peak = mean curve peak slip, on the side
//    the wheel works (negative while braking: mean torque < 0); slip_error = slip_mean - slip_peak
//  - utilisation = |mu_true| / mu_peak (mu_peak is the curve's peak magnitude, so braking, with
//    mu_true < 0, reads like traction)
//  - tracking = integral |mu_true| dt / integral mu_peak dt over the whole phase, transients
//    included (NaN when coasting, like utilisation)
//  - recovery_s, for a phase that starts with an instant adhesion change (mu_peak jumps by more
//    than 2 % across the phase start; a wetting transient never does): time from the phase start
//    until the 100-ms moving mean of |mu_true| is within settle_band of mu_peak and stays there
//    to the end of the phase (NaN when it never does, or the phase has no instant change)
//  - probe_share: of the strategy's search updates in the steady window, the fraction in which
//    its fallback probe, not its own law, set the step (StrategyCounters; NaN for a strategy
//    that does not count, or no update in the window)
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "control/strategy.h"
#include "server/core/sample.h"
#include "server/core/sequence.h"

namespace matbench::core {

struct MetricsConfig {
  double steady_window_s = 5.0;  //!< [s] length of the steady-state window
  double settle_band = 0.02;     //!< [-] relative band around the steady mu_hat
  double settle_hold_s = 1.0;    //!< [s] time mu_hat must stay in the band
  double smooth_s = 0.1;         //!< [s] moving-mean window applied to mu_hat before the test
};

struct PhaseMetrics {
  std::string name;
  double t_start = 0, t_end = 0;  //!< [s]
  double mu_hat = kNaN, mu_true = kNaN, mu_peak = kNaN, utilisation = kNaN;
  double search_time_s = kNaN;
  double ripple_pp = kNaN, ripple_std = kNaN;
  double slip_mean = kNaN, slip_max = kNaN, slip_peak = kNaN, slip_error = kNaN;
  double tracking = kNaN;    //!< [-] integral |mu_true| / integral mu_peak over the phase
  double recovery_s = kNaN;  //!< [s] after an instant adhesion change at the phase start
  double probe_share = kNaN; //!< [-] fallback-probe updates / search updates, steady window
};

//! Accumulates the few channels the metrics need (reserve() first: push() must not allocate
//! in the loop) and computes them on demand.
//! The channel buffers (~4 MB for a 75 s run) are recycled per thread: a recorder destroyed
//! hands them to the next one reserve()d on that thread, so back-to-back runs (compare, sweep,
//! benchmarks) write into memory that is already mapped instead of page-faulting 1000+ fresh
//! pages per run (measured: a fifth of a run's CPU in this VM).
class MetricsRecorder {
 public:
  MetricsRecorder(std::vector<Phase> phases, MetricsConfig cfg = {});
  ~MetricsRecorder();
  MetricsRecorder(const MetricsRecorder&) = default;
  MetricsRecorder& operator=(const MetricsRecorder&) = default;
  void reserve(std::size_t samples);
  //! Keeps the sample and the strategy's update tallies at that period if there is reserved
  //! room, else counts it in dropped(); never allocates.
  void push(const Sample& s, const control::StrategyCounters& search = {});
  std::size_t dropped() const { return dropped_; }
  //! activation_t: first slip-control activation time [s] or NaN.
  std::vector<PhaseMetrics> compute(double activation_t) const;

 private:
  std::vector<Phase> phases_;
  MetricsConfig cfg_;
  std::vector<double> t_, mu_hat_, mu_true_, mu_peak_, v_peak_, torque_, slip_, updates_, probes_;
  std::size_t dropped_ = 0;
};

//! The numeric fields of PhaseMetrics by JSON name, in output order: the one list that
//! to_json, phase_metrics_from_json and compare's mean/spread use.
struct MetricField {
  const char* name;
  double PhaseMetrics::*member;
};
inline constexpr MetricField kMetricFields[] = {
    {"t_start", &PhaseMetrics::t_start},       {"t_end", &PhaseMetrics::t_end},
    {"mu_hat", &PhaseMetrics::mu_hat},         {"mu_true", &PhaseMetrics::mu_true},
    {"mu_peak", &PhaseMetrics::mu_peak},       {"utilisation", &PhaseMetrics::utilisation},
    {"search_time_s", &PhaseMetrics::search_time_s}, {"ripple_pp", &PhaseMetrics::ripple_pp},
    {"ripple_std", &PhaseMetrics::ripple_std}, {"slip_mean", &PhaseMetrics::slip_mean},
    {"slip_max", &PhaseMetrics::slip_max},     {"slip_peak", &PhaseMetrics::slip_peak},
    {"slip_error", &PhaseMetrics::slip_error}, {"tracking", &PhaseMetrics::tracking},
    {"recovery_s", &PhaseMetrics::recovery_s}, {"probe_share", &PhaseMetrics::probe_share},
};

//! JSON object with the fields of `matbench run --json` (NaN becomes null).
nlohmann::json to_json(const PhaseMetrics& m);
PhaseMetrics phase_metrics_from_json(const nlohmann::json& j);

}  // namespace matbench::core
