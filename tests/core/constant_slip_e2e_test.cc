// End to end: constant slip on paper-dry-wet and paper-sim on the simulated rig.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "plant/adhesion.h"
#include "server/core/run.h"

using namespace matbench;
using namespace matbench::core;

namespace {
RunConfig config(const char* seq) {
  RunConfig c;
  c.sequence = builtin_sequence(seq);
  return c;
}
const PhaseMetrics& phase(const RunResult& r, const std::string& name) {
  for (const auto& p : r.phases)
    if (p.name == name) return p;
  throw std::runtime_error("no phase " + name);
}
}  // namespace

TEST(ConstantSlipEndToEnd, HoldsOneMetrePerSecondAndGivesTheCurvesMuAtThatSlip) {
  const RunResult r = run_simulated(config("paper-dry-wet"));
  ASSERT_EQ(r.state, RunState::completed) << alarm_name(r.alarm);
  const plant::AdhesionCurve dry(plant::profiles::dry()), wet(plant::profiles::wet());
  const auto& d = phase(r, "dry");
  const auto& w = phase(r, "wet");
  // steady error < 0.05 m/s
  EXPECT_NEAR(d.slip_mean, 1.0, 0.05);
  EXPECT_NEAR(w.slip_mean, 1.0, 0.05);
  // true mu = mu(1.0 m/s) of each curve: 0.50 dry, 0.15 wet (domain.md), within 0.02
  EXPECT_NEAR(d.mu_true, dry.mu(1.0), 0.02);
  EXPECT_NEAR(w.mu_true, wet.mu(1.0), 0.02);
  EXPECT_NEAR(d.mu_true, 0.50, 0.02);
  EXPECT_NEAR(w.mu_true, 0.15, 0.02);
  // the estimate agrees with the truth
  EXPECT_NEAR(d.mu_hat, d.mu_true, 0.01);
  EXPECT_NEAR(w.mu_hat, w.mu_true, 0.01);
}

TEST(ConstantSlipEndToEnd, CorrectsProfileChangesOfThePaperSimulationQuickly) {
  // Paper: "deviations from the target slip corrected in about 1 s, and not exceeding about
  // 0.2 m/s". Measured here and reported (docs/results.md); asserted with margin: every deviation
  // after a profile change stays below 0.35 m/s and is back within 0.05 m/s in under 1 s.
  double t_change[] = {7.0, 11.0};
  std::vector<std::pair<double, double>> slip;  // (t, v_slip)
  const RunResult r = run_simulated(config("paper-sim"), [&](const Sample& s) { slip.emplace_back(s.t, s.v_slip); });
  ASSERT_EQ(r.state, RunState::completed);
  for (double tc : t_change) {
    double max_dev = 0, settled_at = NAN;
    for (const auto& [t, v] : slip) {
      if (t < tc || t > tc + 4.0) continue;
      const double dev = std::abs(v - 1.0);
      max_dev = std::max(max_dev, dev);
      if (dev > 0.05) settled_at = NAN;
      else if (std::isnan(settled_at)) settled_at = t;
    }
    std::printf("[ measured ] profile change at %.0f s: max slip deviation %.3f m/s, back within 0.05 m/s after %.3f s\n",
                tc, max_dev, settled_at - tc);
    EXPECT_LT(max_dev, 0.35);
    EXPECT_LT(settled_at - tc, 1.0);
  }
}

TEST(ConstantSlipEndToEnd, IsReproducibleForASeedAndNeverProducesNan) {
  std::size_t nan = 0;
  auto count_nan = [&](const Sample& s) {
    for (const auto& c : kChannels) {
      const double v = s.*(c.member);
      if (std::isnan(v)) ++nan;
    }
  };
  RunConfig c = config("paper-dry-wet");
  c.seed = 7;
  const auto a = run_simulated(c, count_nan);
  const auto b = run_simulated(c);
  EXPECT_EQ(nan, 0u);
  ASSERT_EQ(a.phases.size(), b.phases.size());
  for (std::size_t i = 0; i < a.phases.size(); ++i) EXPECT_EQ(a.phases[i].mu_hat, b.phases[i].mu_hat);
}
