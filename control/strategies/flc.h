#pragma once
// Fuzzy Logic Control maximum adhesion tracking (paper section IV-A, Figs. "flc_block",
// "flc_membership"). Every update_s:
//
//   e_T = k_torque * (T^_f(k) - T^_f(k-1))        [N*m]  torque increment, scaled
//   e_v = k_slip   * (v_slip,f(k) - v_slip,f(k-1)) [m/s]  slip increment, scaled
//   d   = out_gain * FLC(e_T, e_v)                 [m/s]
//   v*_slip(k) = clamp(v*_slip(k-1) + d, v_min, v_max),   v*_W = v_R + v*_slip
//
// FLC(): five terms NB NS Z PS PB per variable with peaks at the universe's breakpoints
// (-x2, -x1, 0, x1, x2); the outer input terms are shoulders (membership 1 beyond +-x2); the
// output universe is [-y2, y2]. Mamdani: AND = min, implication = min (clipping), aggregation =
// max, centroid defuzzification integrated exactly (the aggregate is piecewise linear).
//
// Why the scaling gains: the paper's universes (x2 = 15 N*m, 1.0 m/s; y2 = 0.5 m/s) are in raw
// magnitudes, but over one update the increments are ~0.01-0.5 N*m and ~0.01 m/s, so every input
// would sit in Z. k_torque and k_slip map the increments the rig actually produces onto the
// paper's universes (kept as the membership defaults), and out_gain maps the paper's output
// universe onto a per-update step.
//
// Minimum step: with inputs in Z the FLC outputs ~0, so any still operating point would be an
// equilibrium (the paper's FLC ends ~12 % below P3's peak). When |d| < probe_mps the command moves
// by probe_mps in the direction of the sign of the FLC output (kept from the last update when
// the output is exactly 0), so the slope stays observable. probe_mps = 0 gives the pure FLC
// (the sweep: it stalls at 0.94 of the wet peak).
//
// Change detection (issue 8): the probe keeps the torque/slip increments observable, so a change
// of the curve shows as a fired non-Z rule; bound detection turns the probe round when the
// command rests on v_min or v_max (the peak lies inside).
#include <array>
#include <cstdint>
#include <string_view>

#include "control/filters.h"
#include "control/params.h"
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

  //! The built-in default: the paper's breakpoints and the table documented in
  //! docs/strategies.md. control/strategies/flc_default.json holds the same data.
  static FlcRuleBase paper_default();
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

class FuzzyMat final : public Strategy {
 public:
  struct Config {
    double update_s = 0.05;   //!< [s] increment interval
    double tau_s = 0.01;      //!< [s] low-pass on torque estimate and slip before the increments
    double k_torque = 30.0;   //!< [-] gain on the torque increment (raw N*m -> universe N*m)
    double k_slip = 25.0;     //!< [-] gain on the slip increment (raw m/s -> universe m/s)
    double out_gain = 0.1;    //!< [-] gain on the defuzzified output
    double probe_mps = 0.005; //!< [m/s] minimum step (0 = pure FLC)
    double v_min = 0.05;      //!< [m/s] lowest slip command
    double v_max = 1.5;       //!< [m/s] highest slip command
    double v_start = 0.15;    //!< [m/s] slip command at engagement
    static const ParamTable<Config>& table();
    //! The `paper` preset: values that make this strategy the algorithm as literally as the
    //! paper gives it (docs/strategies.md, "Presets"); applied before any `--set`.
    static ParamValues paper_preset();
  };

  struct Status {
    double e_torque = 0, e_slip = 0;  //!< last scaled inputs
    double output = 0;                //!< [m/s] last applied step
    int direction = 1;                //!< sign of the last clear FLC decision
  };

  explicit FuzzyMat(const Config& cfg, const FlcRuleBase& rules = FlcRuleBase::paper_default());
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override;
  std::string_view id() const override { return "flc"; }
  const Status& status() const { return st_; }
  const FlcRuleBase& rules() const { return rules_; }

 private:
  Config cfg_;
  FlcRuleBase rules_;
  Status st_;
  LowPass torque_f_, slip_f_;
  double v_cmd_ = 0, prev_t_ = 0, prev_v_ = 0;
  SearchCadence cadence_;
};

}  // namespace matbench::control
