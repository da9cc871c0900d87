#pragma once
// Particle Swarm Optimisation maximum adhesion tracking (paper section IV-B, eqs. 15-16,
// Fig. "pso_flowchart"). Four particles over slip velocity, evaluated on the running rig in turn:
//
//   u_i(k+1) = w u_i(k) + c1 r1 (p_best,i - x_i(k)) + c2 r2 (g_best - x_i(k))      (15)
//   x_i(k+1) = x_i(k) + u_i(k+1)                                                     (16)
//
// applied to y = ln v_slip when log_space = 1 (default: a step is a share of the slip, so the
// same swarm serves peaks at 0.05 and 0.8 m/s; |u| <= u_max_rel), to v_slip itself when
// log_space = 0 (the paper; |u| <= u_max). x is clamped to [v_min, v_max] (a clamped move keeps
// only the part taken).
//
// Evaluation of particle i (one window = three sub-windows of settle_s + measure_s): the slip
// command is x_i - delta/2, x_i + delta/2, x_i - delta/2, delta = clamp(delta_rel x_i,
// delta_min_mps, delta_mps) (delta_mps alone when delta_rel = 0); the command moves at most
// rate_max between sub-windows (0: a step), and a sub-window's clock starts when it has arrived.
// In each sub-window the means of T^_eW and v_slip over the last measure_s are taken (T1..T3,
// v1..v3). The local slope
//   s_i = (T2 - (T1 + T3)/2) / (v2 - (v1 + v3)/2)            [N*m/(m/s)]
// is the paper's dT^_e/dv_slip at x_i; the symmetric pattern cancels a linear drift of the
// adhesion during the window (wetting), which a two-point difference would read as slope.
// Fitness (minimised):
//   objective 0 (the paper): f_i = |s_i|
//   objective 1 (default):   f_i = w_slope (|s_i| + k_unstable max(0, -s_i)) x_i - T_i,
//                            T_i = (T1 + T2 + T3)/3
// |s| alone is ambiguous: a flat region far on the unstable side (a plateau table, the dry
// curve's far side) also has |s| ~ 0, and the swarm held there (issue 8: 0.66 m/s on a peak at
// 0.06 m/s). The default ranks by the window's mean torque - the quantity MAT maximises - and
// uses the slope scaled by the slip, |dT/d ln v| [N*m], to sharpen the ranking near the peak
// (there the torque deficit is quadratic in the distance, the slope linear). Both terms are in
// N*m, so the ranking is the same at any adhesion level, normal force and slip scale.
// A window whose slip did not follow the command (|v2 - (v1+v3)/2| < delta/4, e.g. torque-limited
// by T*) is invalid: fitness = inf. Particles are evaluated in position order, alternately
// ascending and descending (serpentine), so the rig steps between neighbours; the first
// sub-window of each particle settles twice as long, since the step into it is the largest.
// With unimodal = 1 (default) a sweep stops early once a particle is worse than the best so far
// and its slope points back (s < 0 ascending, s > 0 descending): on a curve with one peak every
// particle beyond it is worse still, and visiting it would only take the wheel deeper into the
// unstable side (a steep one ran the wheel to overspeed). The skipped particles keep their
// p_best and move by eqs. 15-16 as usual. And a best at the swarm's edge whose relative slope
// d ln T / d ln v points out of the swarm by more than edge_slope moves the swarm beyond that
// edge by reseed_span, keeping g_best (eqs. 15-16 never carry a swarm past its best).
//
// After each sweep p_best and g_best are updated and eqs. 15-16 move the swarm; the search has
// converged when the spread (ln(max/min) < eps_rel in log space, max - min < eps_spread in
// linear) is small or after max_iter sweeps, and v*_slip is then held at g_best.
// Change detection (the paper's reset function): while holding, T^_f and v_slip,f (low-passed,
// tau_monitor_s) are compared with their values one window after convergence; |dT| >
// min(reset_torque_Nm, max(reset_torque_rel |T_held|, reset_torque_min_Nm)) OR |dv| >
// reset_slip_mps starts a new search (OR, because the slip loop holds the slip, so a change of
// adhesion shows mostly in the torque; relative, because a fixed 0.5 N*m is more than a whole
// low-adhesion peak). With search_check = 1 (default) the same torque test also runs during a
// search: the two x - delta/2 sub-windows of a particle (T1, T3) must agree, and the torque held
// one window after convergence must agree with the torque measured at g_best; otherwise the
// curve changed under the swarm and its bests are stale (issue 8: adhesion improved and the
// swarm stayed at its old best).
// A new search after a change forgets every p_best and g_best and, with reseed_span > 0, seeds
// the swarm around the current slip x0, so it searches again from where it is: with unimodal = 1
// one window at x0 comes first and its relative slope picks the side, [x0, x0 span] (rising),
// [x0 / span, x0] (falling) or [x0 / sqrt(span), x0 sqrt(span)] (near the peak); otherwise
// [x0 / span, x0 span]. reseed_span = 0 re-initialises over the whole range as the paper does.
// The probe's torque is not a best (probe_best = 0): it is read while the torque still settles
// after the change. A probe whose two x0 - delta/2 torques disagree (the in-window test) means
// the slip is not under control at x0, and the swarm is seeded on [x0 / span, x0] instead of
// probing x0 again.
// With change_below = 1 (default) a probe without a significant rise seeds [x0 / span, x0] and
// the first sweep runs from x0 down: after a change the rig leaves the old slip downward, and
// goes higher only on a measured rise (the probe's, or the edge shift's later). With slope_z > 0
// (default 2) a slope counts as rising or falling only when |T2 - (T1 + T3)/2| exceeds slope_z
// standard errors, se^2 = se2^2 + (se1^2 + se3^2)/4 from each sub-window's torque sample
// variance / n: a probe's rise, and the unimodal sweep stop, which then also ends a sweep at a
// particle no better than the best whose slope points back significantly and by more than
// edge_slope (a flat falling side, where the torque deficit stays under the threshold).
// Refinement (refine = 1): after a search converges, a pattern search in ln v around c =
// g_best: c is measured afresh (one sub-window; refine_centre = 1: the three-sub-window
// pattern), then c e^(d h), d the sign of the measured slope, h = refine_rel. A neighbour whose
// torque beats the best seen by refine_gain_rel becomes c and h doubles (<= 2 refine_rel); a
// lower-slip neighbour within refine_level_rel of the best seen is taken too (a flat top's crest
// is its low-slip end); otherwise the other side (unless the slope says it is downhill), then
// h halves; below refine_min_rel v*_slip is held. With refine_period_s > 0 it runs again
// periodically while holding.
// The first search is stratified over [v_min, v_max]: x_i from stratum i of
// four (in ln v with log_space = 1). Random numbers come from a std::mt19937_64 seeded by the run
// seed, so runs reproduce.
#include <array>
#include <cstdint>
#include <random>

#include "control/filters.h"
#include "control/params.h"
#include "control/strategy.h"
#include "control/strategies/runaway_ceiling.h"

namespace matbench::control {

class ParticleSwarm final : public Strategy {
 public:
  static constexpr int kParticles = 4;  //!< the paper's N_p

  struct Config {
    double v_min = 0.03;           //!< [m/s] search range, low end
    double v_max = 0.8;            //!< [m/s] search range, high end
    double log_space = 1;          //!< [-] 1: the swarm flies in ln v_slip; 0: in v_slip (paper)
    double delta_mps = 0.04;       //!< [m/s] slip perturbation of one window (upper bound if delta_rel > 0)
    double delta_rel = 0.2;        //!< [-] perturbation as a share of the particle's slip (0: delta_mps)
    double delta_min_mps = 0.012;  //!< [m/s] smallest relative perturbation
    double settle_s = 0.03;        //!< [s] unmeasured start of each sub-window
    double measure_s = 0.045;      //!< [s] averaged end of each sub-window
    double rate_max = 4.0;         //!< [m/s^2] slew of the command between sub-windows (0: step)
    double w = 0.5;                //!< [-] inertia weight of eq. 15
    double c1 = 0.8;               //!< [-] cognitive coefficient
    double c2 = 1.0;               //!< [-] social coefficient
    double u_max = 0.3;            //!< [m/s] velocity clamp per iteration (linear space)
    double u_max_rel = 0.7;        //!< [-] velocity clamp per iteration in ln v (log space)
    double eps_spread = 0.03;      //!< [m/s] convergence: swarm spread below this (linear space)
    double eps_rel = 0.15;         //!< [-] convergence: ln(max/min) below this (log space)
    double max_iter = 3;           //!< [-] convergence: at most this many sweeps
    double max_iter_change = 1;    //!< [-] ... in a search after a detected change
    double objective = 1;          //!< [-] 0: |s| (paper); 1: w_slope |s| x - T (default)
    double w_slope = 0.2;          //!< [-] weight of the slip-scaled slope in objective 1
    double k_unstable = 1.0;       //!< [-] extra cost of a negative slope in objective 1
    double unimodal = 1;           //!< [-] 1: end a sweep at a particle past the peak
    double edge_slope = 0.05;      //!< [-] unimodal: relative slope at an edge best that moves the swarm
    double search_check = 1;       //!< [-] 1: change detection during the search as well
    double search_check_rel = 0.15;  //!< [-] in-search torque disagreement that means a change
    double reseed_span = 3.0;      //!< [-] re-seed around the current slip by this factor (0: whole range)
    double tau_monitor_s = 0.1;    //!< [s] low-pass of torque and slip while holding
    double reset_torque_Nm = 0.5;  //!< [N*m] torque change that re-initialises the swarm (upper bound)
    double reset_torque_rel = 0.05;   //!< [-] ... or this share of the held torque, if smaller
    double reset_torque_min_Nm = 0.03;//!< [N*m] ... but never below this (noise)
    double reset_slip_mps = 0.1;   //!< [m/s] slip change that re-initialises the swarm
    double refine = 1;             //!< [-] 1: pattern search around g_best after converging
    double refine_rel = 0.1;       //!< [-] first refinement step in ln v
    double refine_min_rel = 0.08;  //!< [-] refinement ends below this step
    double refine_gain_rel = 0.005;  //!< [-] torque gain (share) that makes a neighbour better
    double refine_level_rel = 0.001; //!< [-] ... or a lower slip within this share of the best
    double refine_centre = 0;      //!< [-] 1: centre re-measured with slope; 0: one sub-window
    double probe_best = 0;         //!< [-] 1: the after-change probe window may be g_best
    double refine_period_s = 0;    //!< [s] while holding, refine again after this time (0: never)
    double slope_z = 2.0;          //!< [-] a slope verdict needs |s| > slope_z x its standard error (0: off)
    double change_below = 1;       //!< [-] 1: after a change, no significant rise at x0 seeds below x0, swept down
    double probe_both = 1;         //!< [-] 1: a probe's rise needs x0 + delta/2 above both x0 - delta/2 torques
    double v_start = 0.15;         //!< [m/s] slip command before engagement
    double ceiling_hold_s = 10.0;  //!< [s] learned ceiling after a runaway held this long (0 = off)
    double ceiling_margin = 0.1;   //!< [-] ... this fraction below the command where it started
    double ceiling_jump_mps = 0.05;//!< [m/s] ... a runaway: slip this far above the tracked command
    double ceiling_jump_rel = 1.0; //!< [-] ... and this fraction of it
    double ceiling_release_rel = 0.7;  //!< [-] a torque level below this share of the last runaway's releases the cap
    static const ParamTable<Config>& table();
    //! The `paper` preset: values that make this strategy the algorithm as literally as the
    //! paper gives it (docs/strategies.md, PSO); applied before any `--set`.
    static ParamValues paper_preset();
  };

  enum class Phase : int { idle = 0, searching = 1, holding = 2, refining = 3 };
  struct Status {
    Phase phase = Phase::idle;
    int iteration = 0;   //!< completed sweeps of the current search
    int particle = 0;    //!< position in this sweep's evaluation order
    std::array<int, kParticles> order{};  //!< evaluation order (serpentine by position)
    int searches = 0;    //!< searches started since reset() (1 + number of re-initialisations)
    int changes = 0;     //!< of which started by change detection
    double g_best = 0;   //!< [m/s]
    double g_fit = 0;    //!< [N*m/(m/s)]
    double g_torque = 0; //!< [N*m] mean torque measured at g_best
    double g_slope = 0;  //!< [N*m/(m/s)] local slope measured at g_best
    int refinements = 0; //!< refinement moves to a better neighbour since reset()
    int shifts = 0;      //!< swarm moved beyond its edge (unimodal) since reset()
    std::array<double, kParticles> x{}, u{}, p_best{}, p_fit{};
  };

  ParticleSwarm(const Config& cfg, std::uint64_t seed);
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override;
  std::string_view id() const override { return "pso"; }
  const Status& status() const { return st_; }

  //! Eqs. 15-16 for one particle with given random numbers r1, r2 in [0, 1]; positions x,
  //! p_best, g_best in m/s. In log space (log_space = 1) the update runs on ln x and u is in ln
  //! units, clamped to +-u_max_rel; else on x, clamped to +-u_max [m/s]. The position is clamped
  //! to [v_min, v_max] and the returned velocity is the move actually made.
  struct Move {
    double x = 0, u = 0;
  };
  static Move move(const Config& c, double x, double u, double p_best, double g_best, double r1,
                   double r2);
  //! Fitness of a window at slip x [m/s] with local slope s [N*m/(m/s)] and mean torque T [N*m]:
  //! objective 0: |s|; objective 1: w_slope (|s| + k_unstable max(0, -s)) x - T.
  static double fitness(const Config& c, double x, double slope, double torque);
  //! The perturbation delta [m/s] of a window at slip x.
  static double delta_at(const Config& c, double x);

 private:
  double uniform();  // [0, 1) from rng_
  void start_search(bool after_change, double around);
  double reset_threshold(double torque) const;  // [N*m] change threshold at this torque (header)
  void begin_particle();
  // Stratified positions in [lo, hi], bests of the particles forgotten; descending: the first
  // sweep runs from hi down (the rig is at hi).
  void seed(double lo, double hi, bool descending = false);
  // Directional re-seed after the probe window at x0; unsteady: its two x0 - delta/2 torques
  // disagreed (the slip is not under control there), so the swarm is seeded below x0.
  void probe_done(double x0, double f, double slope, double torque, bool unsteady = false,
                  bool significant = true);
  bool shift_range(double lo, double hi);  // unimodal edge rule; true if the swarm was re-seeded
  //! The three-sub-window pattern just measured around x: slope, mean torque, whether it says
  //! anything (valid) and whether the curve changed under it (its two x - delta/2 torques
  //! disagree by more than the slope explains).
  struct Window {
    double slope, t_mean;
    bool valid, changed;
    bool significant;  // |slope| > slope_z x its standard error (always true with slope_z = 0)
  };
  Window read_window(double x) const;
  void finish_particle();
  void start_refine();
  void refine_go(int stage, double dir);  // evaluate rc_ e^(dir h) next (stage 1: first side, 2: other)
  void finish_refine();
  double search_step(double dt, double tq, double vs, bool at_limit);  // returns the command [m/s]
  void hold_step(double dt, double tf, double vf);
  Config cfg_;
  std::uint64_t seed_;
  std::mt19937_64 rng_;
  Status st_;
  // evaluation window
  int sub_ = 0;
  double sub_t_ = 0, sum_t_ = 0, sum_v_ = 0, sum_t2_ = 0;
  int sweep_offset_ = 0;  // 1: this search's first sweep runs descending (serpentine from there)
  RateLimiter cmd_;  // the slip command, slewed between sub-windows
  RunawayCeiling ceiling_;     // learned slip ceiling after a runaway (ceiling_hold_s > 0)
  bool arrived_ = false;
  bool limited_ = false;  // the window's torque was held by T* at some measured sample
  bool stop_sweep_ = false;
  bool probing_ = false;
  int iter_limit_ = 3;  // sweeps allowed in this search (max_iter or max_iter_change)     // evaluating the one window at the current slip after a change  // unimodal: the rest of this sweep lies beyond the peak
  int n_ = 0;
  // refinement (pattern search in ln v around g_best)
  double rc_ = 0, rx_ = 0, rh_ = 0, rdir_ = 1, rbest_ = 0;  // rbest_: best torque seen [N*m]
  int rstage_ = 0;
  bool rising_ = false;  // the swarm measured a rising slope at g_best
  std::array<double, 3> mt_{}, mv_{}, se_t_{};  // se_t_: standard error of each mt_ [N*m]
  // holding
  LowPass torque_f_, slip_f_;
  double hold_t_ = 0, ref_t_ = 0, ref_v_ = 0;
  bool ref_set_ = false;
};

}  // namespace matbench::control
