#pragma once
// Strategy inputs the unit tests build again and again: an engaged slip controller on a roller
// at a fixed surface speed, the wheel at that speed plus the slip.
#include "control/strategy.h"

namespace matbench::control::test {

//! Slip control engaged, roller at v_roller [m/s], wheel at v_roller + v_slip, mu^ = mu.
inline StrategyInput active_input(double v_slip, double mu, double v_roller = 1.5) {
  StrategyInput in;
  in.active = true;
  in.v_roller = v_roller;
  in.v_slip = v_slip;
  in.v_wheel = v_roller + v_slip;
  in.mu_hat = mu;
  return in;
}

}  // namespace matbench::control::test
