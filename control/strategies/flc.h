#pragma once
// Fuzzy Logic Control maximum adhesion tracking (paper section IV-A, Figs. "flc_block",
// "flc_membership"; the torque estimate stands for mu through eq. 4). Every update_s:
//
//   e_T = k_torque * (T^_f(k) - T^_f(k-1))        [N*m]  torque increment, scaled
//   e_v = k_slip   * (v_slip,f(k) - v_slip,f(k-1)) [m/s]  slip increment, scaled
//   d   = out_gain * FLC(e_T, e_v)                 [m/s]  the inference sets size and sign
//   v*_slip(k) = clamp(v*_slip(k-1) + d, v_min, v_max),   v*_W = v_R + v*_slip
//
// FLC(): five terms NB NS Z PS PB per variable with peaks at the universe's breakpoints
// (-x2, -x1, 0, x1, x2); the outer input terms are shoulders (membership 1 beyond +-x2); the
// output universe is [-y2, y2]. Mamdani: AND = min, implication = min (clipping), aggregation =
// max, centroid defuzzification integrated exactly (the aggregate is piecewise linear).
// The paper's figure of the shapes and rules is missing: docs/strategies.md says how they were
// inferred from the text.
//
// Why the scaling gains: the paper's universes (x2 = 15 N*m, 1.0 m/s; y2 = 0.5 m/s) are in raw
// magnitudes, but over one update the increments are ~0.01-0.5 N*m and ~0.01 m/s, so every input
// would sit in Z. k_torque and k_slip map the increments the rig actually produces onto the
// paper's universes (kept as the membership defaults), and out_gain maps the paper's output
// universe onto a per-update step.
//
// Two rule tables (rule_table): 0 is the paper's as inferred (a torque increment in Z concludes
// Z); 1, the default, answers a slip increment that brought no torque (dT in Z, dv not) with a
// step back: on a flat top more slip buys nothing, so the FLC itself dithers about the peak and
// the step size stays the inference's. With the paper's table every point where the increments
// vanish is an equilibrium, so the pure FLC stalls below the peak (the paper: ~12 % below P3's).
//
// Dead-zone fallback (probe_mps): when Z is the strongest-fired output term (the inputs sit in
// the zero term: nothing moved enough to carry slope information) the command moves by
// probe_mps in the direction of the FLC output's sign (the last clear decision when it is 0), so
// the slope stays observable and a change of the curve under a still slip is seen. Elsewhere the
// inference alone sets the step. counters() tallies updates and probe steps (the `probe_share`
// metric). probe_mps = 0 with rule_table 0 is the pure FLC (the `paper` preset).
//
// Bound detection (issue 8): the probe direction turns round when the command rests on v_min or
// v_max (the peak lies inside).
//
// Best-point memory (issue 8, drop_rel > 0; control/strategies/best_point.h, as SG but on the
// torque estimate): a torque drop of drop_rel below the best since the last detected change sends
// the command back once to the best point's slip; forget_s below it restarts the memory; a
// sudden rise by scan_rise starts a scan down in slip, back to the best point seen.
#include <array>
#include <cstdint>
#include <string_view>

#include "control/filters.h"
#include "control/params.h"
#include "control/strategies/best_point.h"
#include "control/strategies/runaway_ceiling.h"
#include "control/strategies/search_cadence.h"
#include "control/strategy.h"

namespace matbench::control {

//! Linguistic terms, in universe order.
enum class FlcTerm : std::uint8_t { NB = 0, NS = 1, Z = 2, PS = 3, PB = 4 };
inline constexpr std::array<std::string_view, 5> kFlcTermNames = {"NB", "NS", "Z", "PS", "PB"};

//! The five membership peaks of one variable, strictly increasing: (-x2, -x1, 0, x1, x2) in the
//! paper's symmetric form. Term i rises from breakpoint i-1 to i and falls to i+1.
struct FlcUniverse {
  std::array<double, 5> breakpoints{};
};

//! A complete rule base: membership functions of both inputs and the output, and the 5x5 table
//! rules[torque term][slip term] = output term.
struct FlcRuleBase {
  FlcUniverse torque;  //!< [N*m] scaled torque increment e_T
  FlcUniverse slip;    //!< [m/s] scaled slip increment e_v
  FlcUniverse output;  //!< [m/s] slip command increment (before out_gain)
  std::array<std::array<FlcTerm, 5>, 5> rules{};

  //! The paper's breakpoints and rule table as inferred from its text (rule_table 0, docs/
  //! strategies.md). control/strategies/flc_default.json holds the same data.
  static FlcRuleBase paper_default();
  //! matbench's default (rule_table 1): the paper's with the dT = Z row answering a slip
  //! increment by a step back (Z,NB -> PS, Z,NS -> PS, Z,PS -> NS, Z,PB -> NS).
  static FlcRuleBase matbench_default();
  //! Throws ParamError naming the field ("torque.breakpoints[2]") when breakpoints are not
  //! finite and strictly increasing.
  void validate() const;
};

//! Membership degree of term `t` of universe `u` at x (outer terms are shoulders).
double flc_membership(const FlcUniverse& u, FlcTerm t, double x);
//! Firing strength of each output term for inputs (e_T, e_v): max over rules of min(mu_T, mu_v).
std::array<double, 5> flc_fire(const FlcRuleBase& rb, double e_torque, double e_slip);
//! Centroid of max_i min(alpha_i, mu_i(y)) over the output universe [b0, b4], integrated exactly.
//! Returns 0 when nothing fires.
double flc_centroid(const FlcUniverse& out, const std::array<double, 5>& alpha);
//! The whole inference: centroid of the fired rule base.
double flc_infer(const FlcRuleBase& rb, double e_torque, double e_slip);
//! True when Z is the strongest-fired output term (ties count as Z): the dead zone.
bool flc_in_dead_zone(const std::array<double, 5>& alpha);

class FuzzyMat final : public Strategy {
 public:
  struct Config {
    double update_s = 0.05;   //!< [s] increment interval
    double tau_s = 0.01;      //!< [s] low-pass on torque estimate and slip before the increments
    double k_torque = 300.0;  //!< [-] gain on the torque increment (raw N*m -> universe N*m)
    double k_slip = 120.0;    //!< [-] gain on the slip increment (raw m/s -> universe m/s)
    double out_gain = 0.05;   //!< [-] gain on the defuzzified output
    double probe_mps = 0.005; //!< [m/s] dead-zone step: where the output's strongest term is Z
    double rule_table = 1;    //!< [-] built-in rules: 0 the paper's, 1 matbench's (step back on flat)
    double v_min = 0.05;      //!< [m/s] lowest slip command
    double v_max = 1.5;       //!< [m/s] highest slip command
    double v_start = 0.15;    //!< [m/s] slip command at engagement
    double drop_rel = 0.1;    //!< [-] > 0: T^_f below (1 - drop_rel) x the best since the last change returns to its slip
    double forget_s = 0.25;   //!< [s] T^_f that long below that: the curve changed, the best point is forgotten
    double restart_rel = 0.5; //!< [-] after that detected drop the command restarts at restart_rel x v_slip,f
    double restart_drop = 0.3; //!< [-] ... only when that drop is at least this fraction of the best
    double verify = 0;         //!< [-] 1 = a go-back that finds verify_tol less than where the search was is undone
    double verify_tol = 0.08;  //!< [N*m] ... by this much lower torque
    double verify_restart = 0; //!< [-] 1 = restarts are verified too
    double scan_rise = 0.2;    //!< [-] > 0: |mu^| this far above the best, settled, scans down (a rise of the curve)
    double scan_rel = 0.5;     //!< [-] ... each scan step commands this fraction of the last
    double scan_settle_s = 1.0; //!< [s] ... the best point settled this long before a rise counts
    double ceiling_hold_s = 5.0;  //!< [s] learned ceiling after a runaway held this long (0 = off)
    double ceiling_margin = 0.1;  //!< [-] ... this fraction below the command where it started
    double ceiling_jump_mps = 0.05; //!< [m/s] ... a runaway: slip this far above the tracked command
    double ceiling_jump_rel = 0.25; //!< [-] ... and this fraction of it
    double ceiling_drop_release = 1;  //!< [-] 1 = a forget far below the last runaway's level releases it
    double ceiling_drop_rel = 0.3;    //!< [-] ... far below: the level this fraction below it
    static const ParamTable<Config>& table();
    //! The `paper` preset: values that make this strategy the algorithm as literally as the
    //! paper gives it (docs/strategies.md, "Presets"); applied before any `--set`.
    static ParamValues paper_preset();
  };

  struct Status {
    double e_torque = 0, e_slip = 0;  //!< last scaled inputs
    double output = 0;                //!< [m/s] last applied step
    int direction = 1;                //!< sign of the last clear FLC decision
    bool probe = false;               //!< the last step was the dead-zone probe
    BestPoint best;                   //!< best-point memory on (v_slip,f, |T^_f|) (drop_rel > 0)
  };

  //! With the built-in rule table `cfg.rule_table` selects.
  explicit FuzzyMat(const Config& cfg);
  //! With a given rule base (e.g. `flc_rules` JSON); `cfg.rule_table` is then not used.
  FuzzyMat(const Config& cfg, const FlcRuleBase& rules);
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override;
  std::string_view id() const override { return "flc"; }
  StrategyCounters counters() const override { return counts_; }
  const Status& status() const { return st_; }
  const FlcRuleBase& rules() const { return rules_; }

 private:
  BestPoint::Verify verify() const;  // the memory's verification from the Config
  BestPoint::Scan scan() const;      // its scan after a rise from the Config
  Config cfg_;
  FlcRuleBase rules_;
  Status st_;
  LowPass torque_f_, slip_f_;
  double v_cmd_ = 0, prev_t_ = 0, prev_v_ = 0;
  SearchCadence cadence_;
  RunawayCeiling ceiling_;  // learned slip ceiling after a runaway (ceiling_hold_s > 0)
  StrategyCounters counts_;
};

}  // namespace matbench::control
