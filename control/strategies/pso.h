#pragma once
// Particle Swarm Optimisation maximum adhesion tracking (paper section IV-B, eqs. 18-19,
// Fig. "pso_flowchart"). Four particles over slip velocity, evaluated on the running rig in turn:
//
//   u_i(k+1) = w u_i(k) + c1 r1 (p_best,i - x_i(k)) + c2 r2 (g_best - x_i(k))      (18)
//   x_i(k+1) = x_i(k) + u_i(k+1)                                                     (19)
//   |u| <= u_max, x clamped to [v_min, v_max] (a clamped move keeps only the part taken).
//
// Evaluation of particle i (one window = three sub-windows of settle_s + measure_s): the slip
// command is x_i - delta/2, x_i + delta/2, x_i - delta/2; in each sub-window the means of T^_eW
// and v_slip over the last measure_s are taken (T1..T3, v1..v3). The local slope
//   s_i = (T2 - (T1 + T3)/2) / (v2 - (v1 + v3)/2)            [N*m/(m/s)]
// is the paper's dT^_e/dv_slip at x_i; the symmetric pattern cancels a linear drift of the
// adhesion during the window (wetting), which a two-point difference would read as slope.
// Fitness (minimised, as the paper: the slope is ~0 only at the peak):
//   f_i = |s_i| + k_unstable * max(0, -s_i) - w_torque * T_i,   T_i = (T1 + T2 + T3)/3
// |s| alone is ambiguous: a flat region far on the unstable side also has |s| ~ 0, and the dry
// curve's whole far side has an almost uniform slope (-1.5 .. -2.5 N*m/(m/s) at 450 N) while
// |s| is below that only within ~0.05 m/s of the peak, so with noise the swarm held 1.0 m/s on
// 7 of 20 seeds. Two documented tie-breaks: negative slopes cost more (the stable side wins
// ties), and the window's mean torque - the quantity MAT maximises - separates the flat far side
// (low torque) from the peak. A window whose slip did not follow the command
// (|v2 - (v1+v3)/2| < delta/4, e.g. torque-limited by T*) is invalid: fitness = inf.
// Particles are evaluated in position order, alternately ascending and descending (serpentine),
// so the rig steps between neighbours; the first sub-window of each particle settles twice as
// long, since the step into it is the largest.
//
// After each sweep of the four particles p_best and g_best are updated and eqs. 18-19 move the
// swarm; the search has converged when the spread max(x) - min(x) < eps_spread or after
// max_iter sweeps, and v*_slip is then held at g_best. Reset (a new adhesion condition): while
// holding, T^_f and v_slip,f (low-passed, tau_monitor_s) are compared with their values one
// window after convergence; |dT| > reset_torque_Nm OR |dv| > reset_slip_mps re-initialises
// the swarm (OR, because the slip loop holds the slip, so a change of adhesion shows mostly in
// the torque). The torque threshold is relative: min(reset_torque_Nm, max(reset_torque_rel |T_held|,
// reset_torque_min_Nm)) - a fixed 0.5 N*m is mu 0.033 at 450 N, more than a whole low-adhesion
// peak (mu 0.05 at 300 N is 0.5 N*m), so on such curves a change up or down never re-initialised
// the swarm (issue 8: 53 % of the peak). The same test is applied once against the torque measured at g_best during the
// search: if the held torque differs from it by more than reset_torque_Nm, the adhesion changed
// while the swarm was searching (e.g. during wetting, when the torque tie-break favours whichever
// particle was evaluated first) and the search is repeated. Initial positions are stratified: x_i = v_min + (i + r_i)/4 (v_max - v_min).
// Random numbers come from a std::mt19937_64 seeded by the run seed, so runs reproduce.
#include <array>
#include <cstdint>
#include <random>

#include "control/filters.h"
#include "control/params.h"
#include "control/strategy.h"

namespace matbench::control {

class ParticleSwarm final : public Strategy {
 public:
  static constexpr int kParticles = 4;  //!< the paper's N_p

  struct Config {
    double v_min = 0.05;           //!< [m/s] search range, low end
    double v_max = 0.8;            //!< [m/s] search range, high end
    double delta_mps = 0.04;       //!< [m/s] slip perturbation of one evaluation window
    double settle_s = 0.06;        //!< [s] unmeasured start of each sub-window
    double measure_s = 0.06;       //!< [s] averaged end of each sub-window
    double w = 0.5;                //!< [-] inertia weight of eq. 18
    double c1 = 0.8;               //!< [-] cognitive coefficient
    double c2 = 1.0;               //!< [-] social coefficient
    double u_max = 0.3;            //!< [m/s] velocity clamp per iteration
    double eps_spread = 0.03;      //!< [m/s] convergence: swarm spread below this
    double max_iter = 6;           //!< [-] convergence: at most this many sweeps
    double k_unstable = 1.0;       //!< [-] extra cost of a negative slope (tie-break)
    double w_torque = 5.0;         //!< [1/(m/s)] weight of the window's mean torque (tie-break)
    double tau_monitor_s = 0.1;    //!< [s] low-pass of torque and slip while holding
    double reset_torque_Nm = 0.5;  //!< [N*m] torque change that re-initialises the swarm (upper bound)
    double reset_torque_rel = 0.05;   //!< [-] ... or this share of the held torque, if smaller
    double reset_torque_min_Nm = 0.03;//!< [N*m] ... but never below this (noise)
    double reset_slip_mps = 0.1;   //!< [m/s] slip change that re-initialises the swarm
    double v_start = 0.15;         //!< [m/s] slip command before engagement
    static const ParamTable<Config>& table();
    //! The `paper` preset: values that make this strategy the algorithm as literally as the
    //! paper gives it (docs/strategies.md, "Presets"); applied before any `--set`.
    static ParamValues paper_preset();
  };

  enum class Phase : int { idle = 0, searching = 1, holding = 2 };
  struct Status {
    Phase phase = Phase::idle;
    int iteration = 0;   //!< completed sweeps of the current search
    int particle = 0;    //!< position in this sweep's evaluation order
    std::array<int, kParticles> order{};  //!< evaluation order (serpentine by position)
    int searches = 0;    //!< searches started since reset() (1 + number of re-initialisations)
    double g_best = 0;   //!< [m/s]
    double g_fit = 0;    //!< [N*m/(m/s)]
    double g_torque = 0; //!< [N*m] mean torque measured at g_best
    std::array<double, kParticles> x{}, u{}, p_best{}, p_fit{};
  };

  ParticleSwarm(const Config& cfg, std::uint64_t seed);
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override;
  std::string_view id() const override { return "pso"; }
  const Status& status() const { return st_; }

  //! Eqs. 18-19 for one particle with given random numbers r1, r2 in [0, 1]; velocity clamped
  //! to +-u_max, position to [v_min, v_max] (the returned velocity is the move actually made).
  struct Move {
    double x = 0, u = 0;
  };
  static Move move(const Config& c, double x, double u, double p_best, double g_best, double r1,
                   double r2);
  //! Fitness of a window with local slope s [N*m/(m/s)] and mean torque T [N*m]:
  //! |s| + k_unstable max(0, -s) - w_torque T.
  static double fitness(const Config& c, double slope, double torque);

 private:
  double uniform();  // [0, 1) from rng_
  void start_search();
  double reset_threshold() const;  // [N*m] relative torque change threshold (header)
  void finish_particle();
  Config cfg_;
  std::uint64_t seed_;
  std::mt19937_64 rng_;
  Status st_;
  // evaluation window
  int sub_ = 0;
  double sub_t_ = 0, sum_t_ = 0, sum_v_ = 0;
  int n_ = 0;
  std::array<double, 3> mt_{}, mv_{};
  // holding
  LowPass torque_f_, slip_f_;
  double hold_t_ = 0, ref_t_ = 0, ref_v_ = 0;
  bool ref_set_ = false;
};

}  // namespace matbench::control
