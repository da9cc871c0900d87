#pragma once
// The slip-velocity mode selector of the paper's Fig. "slip_control_all": a strategy turns the
// drive's signals into a wheel-speed reference. Constant slip (section III-A) outputs
// v_R + v*_slip; the MAT strategies adapt v*_slip (SG, FLC, PSO) or integrate a perturbed
// wheel acceleration (P&O, which does not use v_R).
//
// A strategy is a plain class: validated Config, step(), reset(). No I/O, clock, thread or heap
// allocation inside step(). It never sees the plant's true mu or curve.
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "control/params.h"

namespace matbench::control {

//! Signals available to a strategy each control period, in the traction frame: while braking
//! the slip block mirrors them about the roller speed (slip, torques, mu^ and a_wheel change
//! sign, v_wheel = 2 v_R - v_W) and mirrors the returned v_wheel_ref back, so a strategy is
//! written once, for traction (control/slip_controller.h).
struct StrategyInput {
  double dt = 1e-3;          //!< [s] measured control period
  bool active = false;       //!< slip control engaged (slip detected; Min selector may pick PI)
  double v_wheel = 0;        //!< [m/s] measured wheel surface speed
  double v_roller = 0;       //!< [m/s] measured roller surface speed ("train speed")
  double v_slip = 0;         //!< [m/s] v_wheel - v_roller
  double a_wheel = 0;        //!< [m/s^2] filtered wheel surface acceleration
  double torque_est = 0;     //!< [N*m] drive's motor torque estimate T^_eW
  double torque_ref = 0;     //!< [N*m] operator torque reference T*_eW
  double torque_cmd = 0;     //!< [N*m] last torque command sent T''_eW (previous period)
  double mu_hat = 0;         //!< [-] adhesion estimate mu^ (eq. 12) from the disturbance observer (eq. 14)
};

// Non-finite feedback is a fault the run's supervisor acts on; until it does, a strategy must not
// turn it into NaN. These are the fallbacks every strategy uses.
//! x if finite, else fallback.
inline double finite_or(double x, double fallback) { return std::isfinite(x) ? x : fallback; }
//! The period if usable, else 0 (no time passes).
inline double usable_dt(const StrategyInput& in) { return std::isfinite(in.dt) && in.dt > 0 ? in.dt : 0.0; }
//! The roller speed, else the wheel's, else 0: the base of v*_W = v_R + v*_slip.
inline double roller_or_wheel(const StrategyInput& in) {
  return finite_or(in.v_roller, finite_or(in.v_wheel, 0.0));
}

//! What a strategy asks of the slip controller.
struct StrategyOutput {
  double v_slip_ref = 0;   //!< [m/s] slip-velocity reference v*_slip (reported/plotted)
  double v_wheel_ref = 0;  //!< [m/s] wheel surface-speed reference the slip PI tracks
};

//! Named parameter values as given by a user (`--set`, REST `params`).
using ParamValues = std::vector<std::pair<std::string, double>>;

//! A named set of parameter values applied before the user's own (`--preset`, REST `preset`).
//! "default" (no values: the schema defaults, our robust strategy) exists for every strategy;
//! "paper" (the algorithm as literally as the paper gives it) for the paper's five.
struct StrategyPreset {
  std::string name;         //!< "default", "paper"
  std::string description;  //!< one line: what the preset changes and why
  ParamValues values;       //!< overrides of the schema defaults
};

//! Identity and schema of a strategy, as REST `GET /strategies` lists it.
struct StrategyInfo {
  std::string id;                       //!< "constant", "po", "sg", "flc", "pso", "es"
  std::string title;                    //!< human name
  std::vector<ParamSpec> params;        //!< the strategy's own parameters
  std::vector<StrategyPreset> presets;  //!< "default" first, then "paper" where the paper has it
};

//! Search-update tallies since construction; reset() keeps them, so the share over a window is
//! the difference of two readings. `probe_updates` counts the updates in which a fallback probe
//! (a fixed minimum step where the strategy's own law has nothing to act on), not the law, set the
//! step. Both stay 0 for a strategy that does not count (constant slip).
struct StrategyCounters {
  std::uint64_t updates = 0;        //!< search updates made
  std::uint64_t probe_updates = 0;  //!< ... of which the fallback probe set the step
};

class Strategy {
 public:
  virtual ~Strategy() = default;
  //! One control period. Must not allocate, block or throw.
  virtual StrategyOutput step(const StrategyInput& in) = 0;
  //! Forget all search state (new run).
  virtual void reset() = 0;
  //! Strategy id ("constant", ...).
  virtual std::string_view id() const = 0;
  //! Update tallies (see StrategyCounters); read every period by the run, so cheap and const.
  virtual StrategyCounters counters() const { return {}; }
};

struct FlcRuleBase;     // control/strategies/flc.h
struct SlipSpeedTable;  // control/strategies/constant.h
//! Non-numeric strategy data (e.g. an FLC rule base loaded from JSON); null = built-in default.
struct StrategyExtras {
  std::shared_ptr<const FlcRuleBase> flc_rules;             //!< flc: rule base and memberships
  std::shared_ptr<const SlipSpeedTable> v_slip_ref_table;   //!< constant: v*_slip against train speed
};

//! Registry of strategies: the one place that knows every id.
//! Builds the strategy with its schema defaults overridden by `values`; unknown ids or
//! parameter names and out-of-range values throw ParamError naming the field.
std::unique_ptr<Strategy> make_strategy(std::string_view id, const ParamValues& values,
                                        std::uint64_t seed = 1, const StrategyExtras& extras = {});
//! The values of `values` that strategy `id` or the slip block (with its observer) knows, in
//! order: what a value shared by several strategies means to this one. Unknown id: none.
ParamValues params_for(std::string_view id, const ParamValues& values);
//! Every registered strategy, in the paper's order.
const std::vector<StrategyInfo>& strategies();
//! Info of one strategy or nullptr.
const StrategyInfo* find_strategy(std::string_view id);
//! The values of preset `preset` of strategy `id`; throws ParamError (field "preset") naming the
//! presets the strategy has when it has no such preset, or (field "strategy") for an unknown id.
const ParamValues& preset_values(std::string_view id, std::string_view preset);

}  // namespace matbench::control
