#pragma once
// Extremum-seeking maximum adhesion tracking (issue 8's sixth strategy; none of the paper's).
// A small sinusoidal slip dither, demodulation of mu^ (the paper's eq. 12, from the disturbance
// observer of eq. 14) to estimate the slope dmu/dv_slip, and an
// integrator that drives the slope to zero, i.e. the slip command to the curve's peak:
//
//   v*_slip(t) = v^(t) + A(t) sin(w t),              A = clamp(a_rel v^, a_min, a_max)
//   mu_h       = HP(mu^)            high-pass, corner tau_hp_s: removes the level of mu^
//   g          = LP(mu_h sin(w t - phi))             ~ (A/2) dmu/dv cos(phase error)
//   s          = 2 g / (A max(LP(mu^), mu_floor))    relative slope [1/(m/s)]
//   dv^/dt     = clamp(k v^^2 s, +-rate_max)          v^ in [v_min, v_max]
//
// Why relative: the same curve shape at mu 0.05 and 0.7, or with its peak at 0.05 and 0.8 m/s,
// gives the same dynamics. The slope divided by mu (s) removes the adhesion level and v^^2 s
// removes the slip scale (near a peak v_p, dmu/dv / mu ~ -(v - v_p) / v_p^2), so the defaults are
// derived from what the strategy measures rather than tuned on one curve. The dither amplitude is
// relative to the slip for the same reason (and bounded below by what the encoder resolves).
// phi compensates the lag of the slip loop and the observer at the dither frequency.
// That is the `demod` = 0 form. The default (`demod` = 1) is a lock-in on the torque estimate:
// g = Re(T conj V) / |V|^2 from the in-phase and quadrature demodulation of HP(T^_e) and of the
// measured HP(v_slip), and s = g / LP(T^_e). The wheel inertia's J a is in quadrature with the
// slip and drops out, where mu^ keeps the observer's 20 ms filter leak of it (a bias on low, flat
// curves); the loop's lag cancels in the ratio. The centre holds while the wheel neither reaches
// nor follows it (torque-limited), and does not climb after engagement before the slip reached it.
//
// Change detection: mostly none is needed as a separate mechanism. The slope is estimated
// continuously from the dither response, so a change of the curve up or down shows as a non-zero
// slope within one LP time constant and the integrator walks to the new peak from where it is
// (schema: "continuous gradient re-estimation"). Engagement starts v^ at v_start; no outside
// reset. A large drop is the exception (the restart below).
// One change the gradient cannot see: a curve that rises to a peak at much less slip behind a
// flat tail, where the slope under the centre is zero. For it ES keeps the best-point memory of
// SG and FLC (best_point.h) on the means of mu^ and the slip over each dither period, for its
// scan after a rise (scan_rise): a sudden rise of the settled memory's level steps the centre
// down in slip (integrator frozen, dither on) while the level holds, and returns it to the best
// point seen, where the gradient walk resumes. And for a restart after a large drop (session 14,
// restart_drop): the level restart_drop below the best for forget_s moves the centre to
// restart_rel of the period's mean slip, the demodulators restarted. On a new curve's flat tail
// the dither sees no slope, and the walk took seconds to come back past a sharp low-slip peak,
// running the wheel away at each crossing. The memory's go-backs are not used (the gradient
// walk follows small drops).
// Off by default: each scan step needs a dither period, so the scan costs ~0.5 s of recovery after
// every rise whose peak did not move to less slip (battery seeds 1-5: recovery after a rise
// 0.92 -> 1.45 s at scan_rise 0.1; phases < 0.97 13 -> 12; docs/strategies.md).
#include "control/filters.h"
#include "control/params.h"
#include "control/strategies/best_point.h"
#include "control/strategies/runaway_ceiling.h"
#include "control/strategy.h"

namespace matbench::control {

class ExtremumSeeking final : public Strategy {
 public:
  struct Config {
    double freq_hz = 4.0;      //!< [Hz] dither frequency
    double a_rel = 0.1;        //!< [-] dither amplitude relative to v^
    double a_min = 0.012;      //!< [m/s] smallest dither amplitude
    double a_max = 0.08;       //!< [m/s] largest dither amplitude
    double phase_rad = 0.0;    //!< [rad] demodulation phase phi (loop + observer lag)
    double demod = 1.0;        //!< [-] 1 = torque estimate against the measured slip, 0 = mu^ against the command
    double tau_hp_s = 0.15;    //!< [s] high-pass time constant on mu^
    double tau_lp_s = 0.15;    //!< [s] low-pass time constant on the demodulated product
    double gain = 4.0;         //!< [1/s] integrator gain k on v^^2 s
    double rate_max = 1.5;     //!< [m/s^2] bound on |dv^/dt|
    double mu_floor = 0.02;    //!< [-] smallest mu level the slope is divided by
    double v_min = 0.03;       //!< [m/s] lowest slip command centre
    double v_max = 1.5;        //!< [m/s] highest slip command centre
    double v_start = 0.15;     //!< [m/s] centre at engagement
    double ceiling_hold_s = 5.0;    //!< [s] learned ceiling after a runaway held this long (0 = off)
    double ceiling_margin = 0.1;    //!< [-] ... this fraction below the command where it started
    double ceiling_jump_mps = 0.05; //!< [m/s] ... a runaway: slip this far above the tracked command
    double ceiling_jump_rel = 0.5;  //!< [-] ... and this fraction of it
    double ceiling_release_rel = 0.7;  //!< [-] a mu level below this share of the last runaway's releases the cap
    double scan_rise = 0;       //!< [-] rise of the period-mean |mu^| over the settled best that starts a scan (0 = off, default)
    double scan_rel = 0.5;      //!< [-] each scan step commands this fraction of the last centre
    double scan_settle_s = 1.0; //!< [s] the best point settled this long before a rise counts
    double drop_rel = 0.05;     //!< [-] the scan goes on while the level stays within this of the best
    double forget_s = 0.25;     //!< [s] a level below the best by drop_rel this long restarts the memory
    double restart_drop = 0.4;  //!< [-] ... and a drop of at least this restarts the centre lower (1 = off)
    double restart_rel = 0.7;   //!< [-] ... at this fraction of the period-mean slip
    static const ParamTable<Config>& table();
  };

  struct Status {
    double v_centre = 0;   //!< [m/s] v^
    double amplitude = 0;  //!< [m/s] A
    double gradient = 0;   //!< g: [-] the demodulated mu^ product (demod 0), [N*m/(m/s)] dT_l/dv (demod 1)
    double slope = 0;      //!< [1/(m/s)] s, the relative slope estimate
    double phase = 0;      //!< [rad] w t modulo 2 pi
    BestPoint best;        //!< best-point memory over dither periods (scan after a rise, restart after a drop)
  };

  explicit ExtremumSeeking(const Config& cfg);
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override;
  std::string_view id() const override { return "es"; }
  const Status& status() const { return st_; }

 private:
  Config cfg_;
  Status st_;
  LowPass hp_base_;  // high-pass as x - LP(x)
  LowPass grad_f_, level_f_;
  LowPass t_hp_, v_hp_;             // high-pass bases of T^_e and v_slip (lock-in form)
  LowPass ti_, tq_, vi_, vq_;       // their in-phase and quadrature demodulators
  LowPass t_level_;                 // torque level the slope is divided by
  double command_slope(double mu, double level, double dt);
  double lock_in_slope(const StrategyInput& in, double mu_level, double dt);
  RunawayCeiling ceiling_;  // learned slip ceiling after a runaway (ceiling_hold_s > 0)
  bool engaged_ = false;
  bool reached_ = false;  // the slip has reached v^ since engagement (lock-in form)
  // Means over the present dither period for the memory (scan after a rise, restart after a drop).
  double period_s_ = 0, sum_mu_ = 0, sum_v_ = 0;
  double jump_hold_s_ = 0;  // [s] the integrator holds after a jump of the centre by the memory
  bool memory_update(const StrategyInput& in, double mu, double dt);
};

}  // namespace matbench::control
