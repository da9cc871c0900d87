#pragma once
// Perturb & Observe maximum adhesion tracking (paper section III-B-1, Fig. "PO", eqs. 6-7):
//
//   a_0 = a_W - da  (6),   a_1 = a_W + da  (7),   v*_W(k) = v*_W(k-1) + a_{S_m} dt
//
// a_W, "the current acceleration", is in.a_wheel (the observer's 20 ms-filtered wheel
// acceleration) low-passed again with tau_accel_s and clamped to +-accel_max: the acceleration
// of the vehicle that the wheel shares when the slip is held. The clamp (0.1 m/s^2) is below
// the smallest da, so a_0 always slows the wheel relative to itself: with 1 m/s^2 a wheel
// slowly running away fed its own a_W and a_0 still accelerated (slip watchdog in braking).
//
// Step size (not in the paper, whose da is a constant): da = delta_a_rel |v_slip| within
// [delta_a_min, delta_a], |v_slip| low-passed over one period. One period then moves the slip
// by delta_a_rel * period_s = 10 % of itself, on a 0.05 m/s ice peak as on a 0.8 m/s plateau;
// the constant 0.5 m/s^2 moved it 0.05 m/s per period, the whole width of a sharp low-slip peak.
// This and the stall detection are the only places P&O reads the measured slip. With the PI tracking v*_W, the slip
// is then ramped up (a_1) or down (a_0) at da. P&O therefore needs no roller speed.
// Why not the 20 ms signal itself: integrating it reproduces the wheel speed, so v*_W follows the
// wheel and the PI error only grows at da while a wheel past the peak accelerates at ~10 m/s^2;
// the remaining speed feedback (ki * tau_dob = 0.8 N*m/(m/s)) is weaker than the fall of the
// dry curve's torque (~2 N*m/(m/s)) and the first sweep ran away to overspeed.
//
// Maximum Torque Search: T_max = max of the (lightly filtered) torque estimate T^_eW since the
// last counter reset; dT_e = T_max - T_now.
// Search Logic (S_m = 1 selects a_1, S_m = 0 selects a_0): once the current perturbation has
// lasted at least one perturbation period, dT_e > T_threshold means the torque is falling, i.e.
// the operating point is moving away from the peak -> S_m flips, and the reset signal restarts
// the counter and T_max. Under a_1 on the stable side and under a_0 on the unstable side the
// torque rises (T_now = T_max) and the perturbation continues; once the peak is crossed in either
// direction the torque falls and the perturbation reverses, so the operating point alternates
// around the peak. The period is the minimum dwell: the reversal transient itself (the PI error
// swinging from +lead to -lead) is not read as a new decision.
//
// Why both directions reverse on a drop: with a_W integrated into v*_W, the PI error is an
// integral of +-da, so a_0 held for one fixed period only partly undoes what a_1 built; a
// fixed-length a_0 let the slip ratchet up the flat side of the dry curve (run-away in the
// first sweep).
//
// Safety bound (`bounds` = 1; P&O must not need v_R): v_W - lag_max <= v*_W <= v_W + lead_max. It bounds the
// PI error, so the integrator cannot wind up while the wheel cannot follow (torque-limited by
// T*), and the lower bound is wider so that a wheel accelerating past the peak can be pulled
// back hard (kp*lag_max at once, ki*lag_max per second).
// Change detection ("stall"): under a_0 the slip can reach ~0 while the torque neither rises nor
// falls (the PI output at its limit 0: no slip, no adhesion torque, nothing to compare), which
// the torque test never reverses; this happened after a change to a curve whose peak is at less
// slip, and in braking. Slip below stall_slip_mps under a_0 means there is no peak on that side:
// S_m flips to a_1 and the search climbs again from where it is, at no less than da while the
// slip stays below that (a negative a_W estimate would otherwise hold it there).
// Inactive (slip control not engaged): v*_W = v_W + lead_idle so the PI rests at its dynamic
// limit T*, and the search restarts from S_m = 1 at engagement.
// v_slip_ref = v*_W - v_R is reported for plotting only.
// Best-point memory (issue 8, drop_rel > 0; control/strategies/best_point.h, as SG and FLC, on
// the filtered torque estimate, read once per perturbation period): the torque drop_rel below
// the best since the last change sends v*_W back to v_R + the best point's slip once (P&O past a
// sharp low-slip peak otherwise settles on its flat tail, where the torque barely falls); below it
// for forget_s the memory restarts, and after a drop of restart_drop the search restarts at
// restart_rel of the present slip under a_1. A go-back whose target lies within back_min_rel x
// the best point's slip of the present command is not made (a scan's return always is): the
// search's own steps (10 % of the slip per period) cover that distance in a few periods, while the
// jump's transient (the wheel slowing reads as a torque dip in the estimate) reverses the search
// and costs more (after paper-sim's P1 -> P2 drop the go-back went from 0.21 to the old peak at
// 0.17 m/s, below the new one at 0.3).
// Scan after a rise (scan_rise > 0, best_point.h, as SG and FLC): the torque scan_rise above the
// settled best steps v*_W down in slip (scan_rel per period, to scan_v_min) while the torque
// holds, then back to the best point seen, for a curve that rose to a peak at much less slip
// behind a flat tail, where the torque barely changes with the slip.
// Learned ceiling (ceiling_hold_s > 0 with the memory; control/strategies/runaway_ceiling.h, as
// SG and FLC): two runaways of the wheel at one slip cap v*_W at v_R + just below it for
// ceiling_hold_s, since past a sharp low-slip peak the PI cannot hold the wheel (needs v_R).
#include "control/filters.h"
#include "control/strategies/best_point.h"
#include "control/strategies/runaway_ceiling.h"
#include "control/strategies/search_cadence.h"
#include "control/params.h"
#include "control/strategy.h"

namespace matbench::control {

class PerturbObserve final : public Strategy {
 public:
  struct Config {
    double delta_a = 0.5;         //!< [m/s^2] acceleration perturbation da (the largest, when relative)
    double tau_accel_s = 2.0;     //!< [s] low-pass of in.a_wheel giving the current acceleration a_W
    double accel_max = 0.1;       //!< [m/s^2] clamp of |a_W|
    double period_s = 0.05;       //!< [s] perturbation period: minimum dwell of a_0 / a_1
    double threshold_Nm = 0.08;   //!< [N*m] torque drop T_max - T_now that reverses S_m
    double tau_torque_s = 0.005;  //!< [s] low-pass on T^_eW before the max search
    double lead_max = 0.2;        //!< [m/s] bound on v*_W - v_W (how far the reference leads)
    double lag_max = 2.0;         //!< [m/s] bound on v_W - v*_W (how far it may lag)
    double lead_idle = 0.15;      //!< [m/s] v*_W - v_W while slip control is not engaged
    double stall_slip_mps = 0.03; //!< [m/s] a_0 that has brought the slip below this reverses
    double delta_a_rel = 2.0;     //!< [1/s] da = delta_a_rel |v_slip| within [delta_a_min, delta_a]; 0 = constant da
    double delta_a_min = 0.2;     //!< [m/s^2] floor of the slip-relative da
    double bounds = 1;            //!< [-] 1 = the lead/lag safety bound around v_W, 0 = off (paper)
    double drop_rel = 0.05;       //!< [-] best-point memory: torque this far below the best goes back (0 = off)
    double forget_s = 0.15;       //!< [s] ... below it this long: the curve dropped, the memory restarts
    double restart_drop = 0.35;   //!< [-] ... and a drop of at least this restarts the search lower
    double restart_rel = 0.5;     //!< [-] ... at this fraction of the present slip
    double back_min_rel = 0.4;    //!< [-] a go-back this x the best slip from the command or nearer is not made (0 = all made)
    double verify = 0;            //!< [-] 1 = a go-back that finds threshold_Nm less than where P&O was is undone
    double verify_restart = 0;    //!< [-] 1 = restarts are verified too
    double scan_rise = 0.1;       //!< [-] > 0: torque this far above the best, settled, scans down (a rise of the curve)
    double scan_rel = 0.5;        //!< [-] ... each scan step commands this fraction of the last
    double scan_settle_s = 1.0;   //!< [s] ... the best point settled this long before a rise counts
    double scan_v_min = 0.05;     //!< [m/s] ... down to this slip
    double ceiling_hold_s = 5.0;  //!< [s] learned ceiling after a runaway held this long (0 = off)
    double ceiling_margin = 0.1;  //!< [-] ... this fraction below the command where it started
    double ceiling_jump_mps = 0.05;  //!< [m/s] ... a runaway: slip this far above the tracked command
    double ceiling_jump_rel = 0.25;  //!< [-] ... and this fraction of it
    double ceiling_drop_release = 1;  //!< [-] 1 = a forget far below the last runaway's level releases it
    double ceiling_drop_rel = 0.3;    //!< [-] ... far below: the level this fraction below it
    static const ParamTable<Config>& table();
    //! The `paper` preset: values that make this strategy the algorithm as literally as the
    //! paper gives it (docs/strategies.md, "Presets"); applied before any `--set`.
    static ParamValues paper_preset();
  };

  //! Search-logic state, exposed for tests and plots.
  struct Status {
    bool accelerating = true;  //!< S_m: true = a_1 (increase), false = a_0 (decrease)
    double torque_max = 0;     //!< [N*m] T_max held in this period
    double torque_now = 0;     //!< [N*m] filtered T^_eW
    double counter_s = 0;      //!< [s] time since the last counter reset
    BestPoint best;            //!< best-point memory (drop_rel > 0), read once per period
  };

  explicit PerturbObserve(const Config& cfg);
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override;
  std::string_view id() const override { return "po"; }
  const Status& status() const { return st_; }

 private:
  void restart_period();
  //! Best-point memory, once per period: may move v_ref_ (back to the best, or a restart).
  //! v_roller [m/s] as measured (NaN: the memory reads but does not move v*_W).
  void apply_memory(double v_roller, double dt);
  //! Learned ceiling (ceiling_hold_s > 0): may cap v_ref_ at v_R + the cap after a runaway.
  void apply_ceiling(double v_slip, double v_roller, double dt);
  BestPoint::Verify verify() const;  // the memory's verification from the Config
  BestPoint::Scan scan() const;      // its scan after a rise from the Config
  Config cfg_;
  Status st_;
  double current_delta_a() const;
  double v_ref_ = 0;
  RunawayCeiling ceiling_;  // learned slip ceiling after a runaway (ceiling_hold_s > 0)
  LowPass accel_f_;
  SearchCadence memory_cadence_;  // the memory's once-per-period reading
  LowPass slip_f_;  // |v_slip| over one perturbation period: the base of the relative da
  bool engaged_ = false;
  bool primed_ = false;  // torque filter started
};

}  // namespace matbench::control
