#pragma once
// Steepest Gradient maximum adhesion tracking (paper section III-B-2, eqs. 11-14,
// Fig. "steepest_block"), evaluated every update_s (not every control period):
//
//   dmu^(k)     = mu^_f(k) - mu^_f(k-1)                          (12)
//   dv_slip(k)  = v_slip,f(k) - v_slip,f(k-1)                    (13)
//   K(k)        = dmu^(k) / dv_slip(k)                           (14)
//   v*_slip(k)  = base(k) + clamp(alpha K(k), +-step_max)        (11)
//   base(k)     = clamp(v_slip,f(k), v*_slip(k-1) +- track_band)
//   v*_slip     clamped to [v_min, v_max];   v*_W = v_R + v*_slip
//
// mu^_f and v_slip,f are the two low-pass filters of the paper (control/filters.h LowPass) ahead
// of the discrete differences. Eq. (11) adds the step to the *measured* previous slip (as the
// paper writes it), so the command cannot wind up when the PI is torque-limited. But a sudden
// loss of adhesion throws the measured slip far above the command for a few tens of ms while the
// PI pulls it back; adopting that excursion as the new command would park the wheel on the far,
// flat side of the curve where the gradient is too small to climb back (measured: 35 % of the
// wet peak after a dry->wet drop). So the measured slip is used within track_band of the last
// command, which is all of normal tracking, and the command is the base outside it.
//
// Guard (|dv_slip| < eps_dv, the slope 0/0 is undefined): the slope is not evaluated; instead a
// probing step of probe_mps is taken in the direction of the last valid step (initially +1,
// i.e. towards more slip). Holding instead would freeze the command at any point where the slip
// happens to be still (e.g. after an adhesion change), while the probe keeps the gradient
// observable and costs a dither of about probe_mps around the peak.
//
// Change detection (issue 8): the guard-path probe (a still slip after a change is probed, so the
// new slope is measured), the track band (an excursion after a drop is not adopted), and bound
// detection: a step that ends on v_min (v_max) turns the probe up (down), since the peak lies
// inside; before it SG stayed at v_min 0.05 m/s when adhesion rose again (issue 8: 60 %).
#include "control/filters.h"
#include "control/params.h"
#include "control/strategies/search_cadence.h"
#include "control/strategy.h"

namespace matbench::control {

class SteepestGradient final : public Strategy {
 public:
  struct Config {
    double alpha = 0.02;        //!< [(m/s)^2] adaptation constant of eq. (11)
    double update_s = 0.05;     //!< [s] interval of the discrete differences
    double tau_slip_s = 0.02;   //!< [s] low-pass on v_slip before D(z)
    double tau_mu_s = 0.02;     //!< [s] low-pass on mu^ before D(z)
    double eps_dv = 0.004;      //!< [m/s] |dv_slip| below this takes the guard path
    double probe_mps = 0.01;    //!< [m/s] guard-path probing step
    double step_max = 0.05;     //!< [m/s] clamp of |alpha K| per update
    double v_min = 0.05;        //!< [m/s] lowest slip command
    double v_max = 1.5;         //!< [m/s] highest slip command
    double v_start = 0.15;      //!< [m/s] slip command before/at engagement
    double track_band = 0.1;    //!< [m/s] measured slip is eq. (11)'s base within this of the command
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
  };

  explicit SteepestGradient(const Config& cfg);
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override;
  std::string_view id() const override { return "sg"; }
  const Status& status() const { return st_; }

 private:
  Config cfg_;
  Status st_;
  LowPass slip_f_, mu_f_;
  double v_cmd_ = 0;
  double prev_v_ = 0, prev_mu_ = 0;
  SearchCadence cadence_;
};

}  // namespace matbench::control
