#pragma once
// Constant slip velocity control (paper section III-A, Fig. "constant_slip"):
//   v*_W = v_R + v*_slip,  v*_slip constant (typically 0.5..1.0 m/s).
// Before the slip controller engages, the reference still follows v_R + v*_slip so that the PI
// sits at its dynamic limit (T*), ready.
#include "control/params.h"
#include "control/strategy.h"

namespace matbench::control {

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
  StrategyOutput step(const StrategyInput& in) override;
  void reset() override {}
  std::string_view id() const override { return "constant"; }

 private:
  Config cfg_;
};

}  // namespace matbench::control
