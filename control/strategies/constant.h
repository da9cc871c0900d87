#pragma once
// Constant slip velocity control (paper section III-A, Fig. "constant_slip"):
//   v*_W = v_R + v*_slip,  v*_slip constant (typically 0.5..1.0 m/s),
// or, the paper's second slip mode ("variable slip based on train speed", Fig. "slip_mode"),
// v*_slip = f(v_R) from a table of (train speed, slip reference) knots, interpolated linearly
// and held at the end values outside the table (SlipSpeedTable).
// Before the slip controller engages, the reference still follows v_R + v*_slip so that the PI
// sits at its dynamic limit (T*), ready.
#include <cstddef>
#include <memory>
#include <vector>

#include "control/params.h"
#include "control/strategy.h"

namespace matbench::control {

//! v*_slip against train speed: the knots of a piecewise-linear function.
struct SlipSpeedTable {
  static constexpr std::size_t kMaxKnots = 64;  //!< size cap of a table
  std::vector<double> train_speed_mps;          //!< [m/s] roller surface speed v_R, strictly increasing, >= 0
  std::vector<double> v_slip_ref_mps;           //!< [m/s] slip reference at each speed, in v_slip_ref's range

  //! Throws ParamError naming the field ("train_speed_mps[2]", "v_slip_ref_mps") unless both
  //! lists have the same length of 2..kMaxKnots finite values, the speeds are >= 0 and
  //! strictly increasing and every slip value lies in v_slip_ref's schema range.
  void validate() const;
  //! The slip reference at |v_R| [m/s]: linear between knots, the end value beyond them.
  //! No allocation; validate() first.
  double at(double v_roller) const;
};

class ConstantSlip final : public Strategy {
 public:
  struct Config {
    double v_slip_ref = 1.0;  //!< [m/s] slip-velocity set point
    static const ParamTable<Config>& table();
    //! The `paper` preset: values that make this strategy the algorithm as literally as the
    //! paper gives it (docs/strategies.md, "Presets"); applied before any `--set`.
    static ParamValues paper_preset();
  };
  explicit ConstantSlip(const Config& cfg);
  //! With a slip reference against train speed: `table` replaces v_slip_ref (validated here).
  ConstantSlip(const Config& cfg, std::shared_ptr<const SlipSpeedTable> table);
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override {}
  std::string_view id() const override { return "constant"; }

 private:
  Config cfg_;
  std::shared_ptr<const SlipSpeedTable> table_;  // null: the constant v_slip_ref
};

}  // namespace matbench::control
