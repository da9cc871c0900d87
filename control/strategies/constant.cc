#include "control/strategies/constant.h"

namespace matbench::control {

const ParamTable<ConstantSlip::Config>& ConstantSlip::Config::table() {
  static const ParamTable<Config> t({
      {{"v_slip_ref", "m/s", 1.0, 0.0, 3.0,
        "constant slip set point; 1.0 m/s is the paper's value (field range 0.5..1.0)"},
       &Config::v_slip_ref},
  });
  return t;
}

ConstantSlip::ConstantSlip(const Config& cfg) : cfg_(cfg) { Config::table().validate(cfg_); }

StrategyOutput ConstantSlip::step(const StrategyInput& in) {
  return {cfg_.v_slip_ref, roller_or_wheel(in) + cfg_.v_slip_ref};
}

// Constant slip (paper section III-A) has nothing added to it: its paper preset is its default.
ParamValues ConstantSlip::Config::paper_preset() { return {}; }

}  // namespace matbench::control
