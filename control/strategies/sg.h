#pragma once
// Steepest Gradient maximum adhesion tracking (paper section III-B-2, eqs. 8-11,
// Fig. "steepest_block"), evaluated every update_s (not every control period):
//
//   dmu^(k)     = mu^_f(k) - mu^_f(k-1)                          (9)
//   dv_slip(k)  = v_slip,f(k) - v_slip,f(k-1)                    (10)
//   K(k)        = dmu^(k) / dv_slip(k)                           (11)
//   v*_slip(k)  = base(k) + clamp(alpha K(k), +-limit(k))        (8)
//   limit(k)    = min(step_max, step_rel s),  s = max(v_slip,f(k), v_min)
//   base(k)     = clamp(v_slip,f(k), v*_slip(k-1) +- track_band)   (base_mode 0, default)
//   v*_slip     clamped to [v_min, v_max];   v*_W = v_R + v*_slip
//
// mu^_f and v_slip,f are the two low-pass filters of the paper (control/filters.h LowPass) ahead
// of the discrete differences. The paper's eq. (8) adds the step to v_slip(k-1), the measured
// slip of the previous update (base_mode 1: v_slip,f(k-1), the signal eq. (10) differentiates;
// base_mode 2: the raw sample). The default uses the filtered slip of *this* update instead (one
// update_s less lag, no command wind-up when the PI is torque-limited either). But a sudden
// loss of adhesion throws the measured slip far above the command for a few tens of ms while the
// PI pulls it back; adopting that excursion as the new command would park the wheel on the far,
// flat side of the curve where the gradient is too small to climb back (measured: 35 % of the
// wet peak after a dry->wet drop). So the measured slip is used within track_band of the last
// command, which is all of normal tracking, and the command is the base outside it.
//
// Guard (|dv_slip| < eps_dv, the slope 0/0 is undefined): the slope is not evaluated; instead a
// probing step of max(probe_mps, probe_rel s) is taken in the direction of the last valid step
// (initially +1, i.e. towards more slip). Holding instead would freeze the command at any point
// where the slip happens to be still (e.g. after an adhesion change), while the probe keeps the
// gradient observable and costs a dither of about probe_mps (2 % of the slip above 0.5 m/s)
// around the peak. On a stiff curve (slope x F_N x r ~ 90 N*m/(m/s), ten times kp) the torque,
// not the curve, holds the slip: the PI's integrator raises it at ki x (command - slip) and a
// command one probe above the measured slip climbed 0.03 m/s per second (battery-2-28: 79 % of
// the peak after 7 s). With probe_lead > 0 a guarded probe whose slip is still behind the last
// command while mu^_f moved with the probe by more than probe_lead (rose probing up, fell probing
// down) builds on that command (within track_band of the slip, never less far than the base
// above), so the lead and with it the torque's rate grow until the slip moves; at the peak
// mu^_f does not move and the base is the measured slip again. The step clamp is relative to the slip as well (issue 8): the former
// 0.05 m/s clamp was the whole width of a 0.05 m/s ice peak. alpha_rel > 0 raises alpha where the curve is flat and mu^ low
// (max(alpha, alpha_rel s^2/mu^)); 0.1 by default since the best-point memory below (alone it
// gained little; with the memory it cut the battery's misses by a fifth, at a higher torque ripple
// on low-adhesion curves: docs/strategies.md). Momentum too: while consecutive valid steps keep their
// sign (the operating point is far from the peak), alpha K is multiplied by gain_grow per update
// up to gain_max, and back to 1 on a sign change (the peak was crossed), so the search speeds up
// on flat curves without a larger gain at the peak, where the gradient is noise.
//
// Best-point memory (issue 8, drop_rel > 0): SG remembers the best (v_slip,f, mu^_f) since the last
// detected change. When mu^_f falls below (1 - drop_rel) of it, the command goes back once to that
// slip (the peak of a sharp curve is crossed in one step and the slip loop loses the wheel for a
// moment: without the memory SG then walks down to v_min and climbs the whole rising side again);
// when mu^_f stays below for forget_s, the curve itself has dropped and the memory restarts from
// the present point (a better point replaces the best at once). A sudden rise of the settled
// memory's mu^_f by scan_rise starts a scan down in slip (best_point.h: the new peak may lie at
// much less slip behind a flat tail, where the gradient is zero), back to the best point seen.
//
// Change detection (issue 8): the guard-path probe (a still slip after a change is probed, so the
// new slope is measured), the track band (an excursion after a drop is not adopted), and bound
// detection: a step that ends on v_min (v_max) turns the probe up (down), since the peak lies
// inside; before it SG stayed at v_min 0.05 m/s when adhesion rose again (issue 8: 60 %).
#include "control/filters.h"
#include "control/params.h"
#include "control/strategies/best_point.h"
#include "control/strategies/runaway_ceiling.h"
#include "control/strategies/search_cadence.h"
#include "control/strategy.h"

namespace matbench::control {

class SteepestGradient final : public Strategy {
 public:
  struct Config {
    double alpha = 0.02;        //!< [(m/s)^2] adaptation constant of eq. (8)
    double update_s = 0.05;     //!< [s] interval of the discrete differences
    double tau_slip_s = 0.02;   //!< [s] low-pass on v_slip before D(z)
    double tau_mu_s = 0.02;     //!< [s] low-pass on mu^ before D(z)
    double eps_dv = 0.004;      //!< [m/s] |dv_slip| below this takes the guard path
    double probe_mps = 0.01;    //!< [m/s] guard-path probing step
    double step_max = 0.05;     //!< [m/s] clamp of |alpha K| per update
    double v_min = 0.05;        //!< [m/s] lowest slip command
    double v_max = 1.5;         //!< [m/s] highest slip command
    double v_start = 0.15;      //!< [m/s] slip command before/at engagement
    double track_band = 0.1;    //!< [m/s] measured slip is eq. (8)'s base within this of the command
    double alpha_rel = 0.1;     //!< [-] > 0: alpha = max(alpha, alpha_rel s^2 / mu^), s = max(v_slip,f, v_min)
    double step_rel = 0.6;      //!< [-] > 0: |step| also within step_rel s; 0 = step_max only
    double probe_rel = 0.02;    //!< [-] guard-path probe = max(probe_mps, probe_rel s)
    double probe_lead = 0.002;  //!< [-] mu^_f change with the probe per update above which a guarded probe the slip has not followed builds on the last command (0 = off)
    double gain_grow = 1.5;     //!< [-] alpha K multiplier grows by this per same-sign step (1 = off)
    double gain_max = 4.0;      //!< [-] ceiling of that multiplier
    double base_mode = 0;       //!< [-] eq. (8)'s base: 0 = banded v_slip,f(k), 1 = v_slip,f(k-1), 2 = raw v_slip(k-1)
    double drop_rel = 0.05;     //!< [-] > 0: mu^_f below (1 - drop_rel) x the best since the last change returns to its slip
    double forget_s = 0.5;      //!< [s] mu^_f that long below that: the curve changed, the best point is forgotten
    double restart_rel = 0.5; //!< [-] after that detected drop the command restarts at restart_rel x v_slip,f
    double restart_drop = 0.3; //!< [-] ... only when that drop is at least this fraction of the best
    double verify = 0;         //!< [-] 1 = a go-back that finds verify_tol less than where the search was is undone
    double verify_tol = 0.003;  //!< [-] ... by this much lower mu^_f
    double verify_restart = 0; //!< [-] 1 = restarts are verified too
    double scan_rise = 0.1;    //!< [-] > 0: |mu^| this far above the best, settled, scans down (a rise of the curve)
    double scan_rel = 0.5;     //!< [-] ... each scan step commands this fraction of the last
    double scan_settle_s = 1.0; //!< [s] ... the best point settled this long before a rise counts
    double ceiling_hold_s = 5.0;  //!< [s] learned ceiling after a runaway held this long (0 = off)
    double ceiling_margin = 0.1;  //!< [-] ... this fraction below the command where it started
    double ceiling_jump_mps = 0.05; //!< [m/s] ... a runaway: slip this far above the tracked command
    double ceiling_jump_rel = 0.5;  //!< [-] ... and this fraction of it
    double ceiling_drop_release = 1;  //!< [-] 1 = a forget far below the last runaway's level releases it
    double ceiling_drop_rel = 0.3;    //!< [-] ... far below: the level this fraction below it
    static const ParamTable<Config>& table();
    //! The `paper` preset: values that make this strategy the algorithm as literally as the
    //! paper gives it (docs/strategies.md, "Presets"); applied before any `--set`.
    static ParamValues paper_preset();
  };

  struct Status {
    double slope = 0;      //!< [1/(m/s)] last valid K(k)
    double step = 0;       //!< [m/s] last applied step
    bool guarded = false;  //!< last update took the guard path
    int direction = 1;     //!< sign of the last valid step
    double gain = 1;       //!< [-] momentum multiplier of alpha K (grows while the sign repeats)
    BestPoint best;        //!< best-point memory (drop_rel > 0)
  };

  explicit SteepestGradient(const Config& cfg);
  //! The step of one update from the slope and the operating point (eqs. 8, 11), before the
  //! command limits; exposed for tests.
  double slope_step(double slope, double v_slip_f, double mu_f) const;
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override;
  std::string_view id() const override { return "sg"; }
  const Status& status() const { return st_; }

 private:

  BestPoint::Verify verify() const;  // the memory's verification from the Config
  BestPoint::Scan scan() const;      // its scan after a rise from the Config
  Config cfg_;
  Status st_;
  LowPass slip_f_, mu_f_;
  double v_cmd_ = 0;
  double prev_v_ = 0, prev_mu_ = 0;
  double prev_raw_ = 0;  // [m/s] unfiltered slip sampled at the last update (base_mode 2)
  SearchCadence cadence_;
  RunawayCeiling ceiling_;  // learned slip ceiling after a runaway (ceiling_hold_s > 0)
};

}  // namespace matbench::control
