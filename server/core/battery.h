#pragma once
// The seeded random battery of issue 8: sequences over the range of curves the rig may show, to
// check that every MAT strategy tracks the peak on curves nobody tuned it on.
//
// Each case: one curve (double exponential, Polach or PCHIP table, chosen at random; each keeps
// at least ~1/3 of its peak 1 m/s past it, as a rail does) with peak
// mu 0.05..0.7 at a peak slip of 0.05..0.8 m/s (braking: at most 0.4 v_R, the wheel cannot slip
// more than it rolls), F_N 300..900 N, roller 30..120 rpm; a torque ramp at 20 N*m/s to 1.5x the
// larger peak torque of the two curves (traction, or the same negative: braking) from 0.5 s
// (phase `before`), an instant change to a second curve at 8 s (phase `after`), up (peak x1.4..4)
// or down (x0.25..0.7), end at 16 s. Pure code: no I/O.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "server/core/run.h"
#include "server/core/sequence.h"

namespace matbench::core {

struct BatteryCase {
  Sequence sequence;
  bool braking = false;    //!< negative torque reference
  bool change_up = false;  //!< the change at t_change raises the peak
  double t_change = 8.0;   //!< [s] sequence time of the instant change
  std::string family_before, family_after;  //!< "double_exponential" | "polach" | "table"
};

//! `count` cases from `seed` (same seed, same battery). Every sequence passes parse_sequence.
std::vector<BatteryCase> make_battery(int count, std::uint64_t seed);

//! One strategy on one case.
struct BatteryResult {
  std::string strategy;
  std::size_t case_index = 0;
  RunState state = RunState::idle;
  Alarm alarm = Alarm::none;
  std::vector<PhaseMetrics> phases;  //!< `before`, `after`
  double slip_max_after = 0;  //!< [m/s] max |v_slip| from t_change + 1 s to the end
  double slip_limit = 0;      //!< [m/s] 3 |v_peak after| + 0.3
};

//! Every strategy on every case on the simulated rig (fast), over `threads` threads (0 = one per
//! core). `params` apply to the strategies whose schema has them (sweeps); `safety` overrides
//! the supervisor's limits (SafetyConfig names, checked: an unknown name throws ParamError).
//! Results in (strategy, case) order. `on_progress` (optional) gets (runs done, total) after
//! each run (serialised; for a progress line).
std::vector<BatteryResult> run_battery(const std::vector<BatteryCase>& cases,
                                       const std::vector<std::string>& strategies, int threads = 0,
                                       std::uint64_t run_seed = 1,
                                       const control::ParamValues& params = {},
                                       const control::ParamValues& safety = {},
                                       const std::function<void(std::size_t, std::size_t)>& on_progress = {});

//! The distribution of one strategy over one kind of phase: "traction/before", "braking/up"
//! (the phase after a change up), ... Quantiles are of steady utilisation (|mu_true| / mu_peak).
struct BatteryRow {
  std::string strategy, kind;
  int n = 0;                    //!< phases
  double util_min = kNaN, util_p10 = kNaN, util_median = kNaN;
  double tracking_median = kNaN;
  double recovery_median = kNaN, recovery_p90 = kNaN;  //!< [s] missing (never recovered) counts as +inf
  int unrecovered = 0;          //!< phases after a change whose recovery_s is missing
  int below_target = 0;         //!< phases below 0.97 steady utilisation
  int faulted = 0;              //!< runs that did not complete (counted on `before` rows)
  int slip_violations = 0;      //!< runs whose slip after the change broke 3 v_peak + 0.3 (on change rows)
  double slip_ratio_max = kNaN; //!< max over runs of slip_max_after / slip_limit (on change rows)
};

//! Rows per strategy and kind, in strategy order then traction/before, traction/up,
//! traction/down, braking/before, braking/up, braking/down.
std::vector<BatteryRow> summarize(const std::vector<BatteryCase>& cases,
                                  const std::vector<BatteryResult>& results);

//! Quantile q in [0, 1] of x (linear interpolation); NaN for an empty x. +inf sorts last.
double quantile(std::vector<double> x, double q);

}  // namespace matbench::core
