#include "control/strategies/constant.h"

#include <cmath>
#include <string>

namespace matbench::control {

const ParamTable<ConstantSlip::Config>& ConstantSlip::Config::table() {
  static const ParamTable<Config> t({
      {{"v_slip_ref", "m/s", 1.0, 0.0, 3.0,
        "constant slip set point; 1.0 m/s is the paper's value (field range 0.5..1.0); replaced by "
        "v_slip_ref_table (slip against train speed) when one is given"},
       &Config::v_slip_ref},
  });
  return t;
}

namespace {
std::string at_index(const char* name, std::size_t i) { return std::string(name) + "[" + std::to_string(i) + "]"; }
}  // namespace

void SlipSpeedTable::validate() const {
  const std::size_t n = train_speed_mps.size();
  if (n < 2 || n > kMaxKnots)
    throw ParamError("train_speed_mps", "train_speed_mps: " + std::to_string(n) + " knots, must be 2.." +
                                            std::to_string(kMaxKnots));
  if (v_slip_ref_mps.size() != n)
    throw ParamError("v_slip_ref_mps", "v_slip_ref_mps: " + std::to_string(v_slip_ref_mps.size()) +
                                           " values, must be one per speed (" + std::to_string(n) + ")");
  const ParamSpec& range = ConstantSlip::Config::table().find("v_slip_ref")->spec;
  for (std::size_t i = 0; i < n; ++i) {
    const std::string f = at_index("train_speed_mps", i);
    const double v = train_speed_mps[i];
    if (!std::isfinite(v)) throw ParamError(f, f + " = " + format_number(v) + " is not a finite number");
    if (v < 0) throw ParamError(f, f + " = " + format_number(v) + " is below the minimum 0 m/s");
    if (i > 0 && !(v > train_speed_mps[i - 1]))
      throw ParamError(f, f + " = " + format_number(v) + " must be greater than " + at_index("train_speed_mps", i - 1) +
                              " = " + format_number(train_speed_mps[i - 1]) + " (speeds must be strictly increasing)");
    // The slip values obey v_slip_ref's own limits (name, unit, min, max of the schema).
    const std::string g = at_index("v_slip_ref_mps", i);
    const ParamSpec s{"", range.unit, range.default_value, range.min, range.max, range.description};
    check_param(s, v_slip_ref_mps[i], g);
  }
}

double SlipSpeedTable::at(double v_roller) const {
  const double v = std::abs(v_roller);
  const auto& x = train_speed_mps;
  const auto& y = v_slip_ref_mps;
  if (!(v > x.front())) return y.front();  // also NaN: the first knot
  if (v >= x.back()) return y.back();
  std::size_t k = 1;
  while (x[k] < v) ++k;  // x[k-1] < v <= x[k]; at most kMaxKnots steps
  return y[k - 1] + (y[k] - y[k - 1]) * (v - x[k - 1]) / (x[k] - x[k - 1]);
}

ConstantSlip::ConstantSlip(const Config& cfg) : cfg_(cfg) { Config::table().validate(cfg_); }

ConstantSlip::ConstantSlip(const Config& cfg, std::shared_ptr<const SlipSpeedTable> table)
    : ConstantSlip(cfg) {
  if (table) table->validate();
  table_ = std::move(table);
}

StrategyOutput ConstantSlip::step(const StrategyInput& in) {
  const double v_r = roller_or_wheel(in);
  const double ref = table_ ? table_->at(v_r) : cfg_.v_slip_ref;
  return {ref, v_r + ref};
}

// Constant slip (paper section III-A) has nothing added to it: its paper preset is its default.
ParamValues ConstantSlip::Config::paper_preset() { return {}; }

}  // namespace matbench::control
