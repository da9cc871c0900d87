#pragma once
// Perturb & Observe maximum adhesion tracking (paper section III-B-1, Fig. "PO", eqs. 9-10):
//
//   a_0 = a_W - da,   a_1 = a_W + da,   v*_W(k) = v*_W(k-1) + a_{S_m} dt
//
// where a_W is the drive's filtered wheel acceleration (in.a_wheel). Integrating a_W alone
// reproduces the (low-passed) wheel speed, so the PI error v*_W - v_W is the integral of +-da:
// a_1 makes the PI push more torque (slip grows), a_0 less. P&O therefore needs no roller speed.
//
// Maximum Torque Search: T_max = max of the (lightly filtered) torque estimate T^_eW since the
// last counter reset; dT_e = T_max - T_now.
// Search Logic (S_m = 1 selects a_1, S_m = 0 selects a_0):
//  - while S_m = 1: if dT_e > T_threshold the torque is falling although the command keeps
//    increasing, i.e. the operating point has passed the peak -> S_m = 0, counter reset;
//    at the end of each perturbation period without such a drop the counter and T_max are
//    reset (so a slow adhesion change is compared over one period only) and S_m stays 1.
//  - while S_m = 0: hold a_0 for one perturbation period (bring the point back over the peak),
//    then reset the counter and T_max and return to S_m = 1.
// The operating point thus alternates around the peak of the torque-slip curve.
//
// Safety bound (P&O must not need v_R): |v*_W - v_W| <= lead_max, so the PI error, and with it
// the extra torque the integrator can build, stays bounded whatever the acceleration signal does.
// Inactive (slip control not engaged): v*_W = v_W + lead_idle so the PI rests at its dynamic
// limit T*, and the search restarts from S_m = 1 at engagement.
// v_slip_ref = v*_W - v_R is reported for plotting only.
#include "control/params.h"
#include "control/strategy.h"

namespace matbench::control {

class PerturbObserve final : public Strategy {
 public:
  struct Config {
    double delta_a = 0.5;         //!< [m/s^2] acceleration perturbation da
    double period_s = 0.1;        //!< [s] perturbation period (counter of the max-torque search)
    double threshold_Nm = 0.08;   //!< [N*m] torque drop T_max - T_now that flips to a_0
    double tau_torque_s = 0.005;  //!< [s] low-pass on T^_eW before the max search
    double lead_max = 0.1;        //!< [m/s] bound on |v*_W - v_W|
    double lead_idle = 0.05;      //!< [m/s] v*_W - v_W while slip control is not engaged
    static const ParamTable<Config>& table();
  };

  //! Search-logic state, exposed for tests and plots.
  struct Status {
    bool accelerating = true;  //!< S_m: true = a_1 (increase), false = a_0 (decrease)
    double torque_max = 0;     //!< [N*m] T_max held in this period
    double torque_now = 0;     //!< [N*m] filtered T^_eW
    double counter_s = 0;      //!< [s] time since the last counter reset
  };

  explicit PerturbObserve(const Config& cfg);
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override;
  std::string_view id() const override { return "po"; }
  const Status& status() const { return st_; }

 private:
  void restart_period();
  Config cfg_;
  Status st_;
  double v_ref_ = 0;
  bool engaged_ = false;
  bool primed_ = false;  // torque filter started
};

}  // namespace matbench::control
