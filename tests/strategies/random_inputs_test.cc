// Seeded random inputs (including non-finite feedback) never produce a non-finite output.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "control/strategy.h"

namespace matbench::control {
namespace {

TEST(RandomInputs, NoStrategyEverOutputsNaNOrInfinity) {
  for (const auto& info : strategies()) {
    for (std::uint64_t seed = 1; seed <= 20; ++seed) {
      auto s = make_strategy(info.id, {}, seed);
      std::mt19937_64 rng(seed);
      std::uniform_real_distribution<double> u(0.0, 1.0);
      StrategyInput in;
      for (int k = 0; k < 20000; ++k) {
        in.dt = u(rng) < 0.01 ? 0.0 : 1e-3 * (0.5 + u(rng));
        if (k % 3000 == 0) in.active = u(rng) < 0.8;
        in.v_roller = 1.571 + 0.01 * (u(rng) - 0.5);
        in.v_slip = 2.0 * u(rng) - 0.2;
        in.v_wheel = in.v_roller + in.v_slip;
        in.a_wheel = 20.0 * (u(rng) - 0.5);
        in.torque_est = 12.0 * u(rng) - 1.0;
        in.torque_ref = 10.0;
        in.torque_cmd = in.torque_est;
        in.mu_hat = u(rng) * 0.8 - 0.05;
        if (u(rng) < 0.002) {
          const double bad = u(rng) < 0.5 ? std::numeric_limits<double>::quiet_NaN()
                                           : std::numeric_limits<double>::infinity();
          switch (static_cast<int>(u(rng) * 6)) {
            case 0: in.v_slip = bad; break;
            case 1: in.mu_hat = bad; break;
            case 2: in.torque_est = bad; break;
            case 3: in.a_wheel = bad; break;
            case 4: in.v_wheel = bad; break;
            default: in.v_roller = bad; break;
          }
        }
        const auto out = s->step(in);
        ASSERT_TRUE(std::isfinite(out.v_slip_ref)) << info.id << " seed " << seed << " k " << k;
        ASSERT_TRUE(std::isfinite(out.v_wheel_ref)) << info.id << " seed " << seed << " k " << k;
      }
    }
  }
}

}  // namespace
}  // namespace matbench::control
