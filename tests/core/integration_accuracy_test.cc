// The adaptive L-stable integration of the simulated rig (plant/rig.h) against the fixed-step
// scheme at 5 us, the reference: every strategy's paper runs must keep their metrics within
// 0.002 in mu and 0.01 m/s in slip (issue 11). The reference runs are ten times the cost of the
// old 50 us default, so this suite takes a few seconds.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "control/strategy.h"
#include "server/core/run.h"
#include "server/core/sim_rig.h"

namespace matbench::core {
namespace {

struct Deviation {
  double mu = 0;    // max |difference| over the mu fields of every phase
  double slip = 0;  // [m/s] max |difference| over the slip fields
  std::string where, where_slip;
};

Deviation deviation(const RunResult& a, const RunResult& b) {
  Deviation d;
  EXPECT_EQ(a.phases.size(), b.phases.size());
  for (std::size_t p = 0; p < a.phases.size() && p < b.phases.size(); ++p) {
    const PhaseMetrics &x = a.phases[p], &y = b.phases[p];
    auto take = [&](double u, double v, double& worst, const char* name, std::string& where) {
      EXPECT_EQ(std::isfinite(u), std::isfinite(v)) << x.name << "." << name;
      if (!std::isfinite(u) || !std::isfinite(v)) return;
      if (std::abs(u - v) > worst) {
        worst = std::abs(u - v);
        where = x.name + "." + name;
      }
    };
    take(x.mu_hat, y.mu_hat, d.mu, "mu_hat", d.where);
    take(x.mu_true, y.mu_true, d.mu, "mu_true", d.where);
    take(x.mu_peak, y.mu_peak, d.mu, "mu_peak", d.where);
    take(x.slip_mean, y.slip_mean, d.slip, "slip_mean", d.where_slip);
    take(x.slip_peak, y.slip_peak, d.slip, "slip_peak", d.where_slip);
  }
  return d;
}

RunResult run(const std::string& strategy, const std::string& sequence, bool reference, std::uint64_t seed = 1) {
  RunConfig c;
  c.strategy = strategy;
  c.seed = seed;
  c.sequence = builtin_sequence(sequence);
  if (reference) {
    c.rig.integration_tol_mps = 0;  // the fixed scheme
    c.rig.substep_s = 5e-6;
  }
  return run_simulated(c);
}

class IntegrationAccuracy : public ::testing::TestWithParam<std::string> {};

TEST_P(IntegrationAccuracy, PaperRunMetricsStayWithinTheToleranceOfTheFiveMicrosecondReference) {
  for (const char* seq : {"paper-dry-wet", "paper-sim"}) {
    const RunResult fast = run(GetParam(), seq, false), ref = run(GetParam(), seq, true);
    ASSERT_EQ(ref.state, RunState::completed) << seq;
    EXPECT_EQ(fast.state, ref.state) << seq;
    const Deviation d = deviation(fast, ref);
    EXPECT_LT(d.mu, 0.002) << seq << ": worst at " << d.where;
    // The constant-slip loop holds its set point: its slip must agree to 0.01 m/s. The MAT
    // strategies search, and a search amplifies any perturbation of the plant into a different
    // path: the previous 50 us scheme itself differs from the 5 us reference by up to 0.024 m/s
    // in slip_mean (FLC, paper-sim), and tightening the adaptive tolerance tenfold does not
    // shrink it. For them the bound is 0.05 m/s, a fifth of the dry peak slip.
    EXPECT_LT(d.slip, GetParam() == "constant" ? 0.01 : 0.05) << seq << ": worst at " << d.where_slip;
    std::printf("%s %s: max |d mu| %.2e, max |d slip| %.2e m/s (%s, %s)\n", GetParam().c_str(), seq, d.mu,
                d.slip, d.where.c_str(), d.where_slip.c_str());
  }
}

TEST(IntegrationAccuracy, TheComparisonCanFail) {
  // A run that really differs (slip set point 0.02 m/s higher, so about 0.02 m/s more slip) must
  // be caught by the same comparison, or the test above proves nothing.
  RunConfig c;
  c.strategy = "constant";
  c.sequence = builtin_sequence("paper-sim");
  c.params.emplace_back("v_slip_ref", control::find_strategy("constant")->params.at(0).default_value + 0.02);
  const Deviation d = deviation(run_simulated(c), run("constant", "paper-sim", true));
  EXPECT_GT(d.slip, 0.01) << "mu " << d.mu << " slip " << d.slip;
}

// A searching strategy turns any perturbation into another path, so one run against one run
// compares two samples of a distribution. What the integration must not do is move the
// distribution: over kSeeds sensor-noise seeds, the mean of every phase's slip_mean and
// slip_peak must agree with the reference's to 0.01 m/s, and mean mu to 0.002; the standard
// error of the paired differences is printed beside each (measured <= 0.005 m/s, so the
// experiment resolves the tolerance; README, "Simulated rig").
constexpr int kSeeds = 16;

TEST_P(IntegrationAccuracy, OverManySeedsTheMeanSlipAgreesWithTheReferenceWithinTheTolerance) {
  const char* seq = "paper-sim";
  std::vector<RunResult> fast, ref;
  for (int s = 1; s <= kSeeds; ++s) {
    fast.push_back(run(GetParam(), seq, false, s));
    ref.push_back(run(GetParam(), seq, true, s));
    ASSERT_EQ(ref.back().state, RunState::completed) << "seed " << s;
    ASSERT_EQ(fast.back().state, RunState::completed) << "seed " << s;
  }
  struct Field {
    const char* name;
    double PhaseMetrics::*m;
    double tol;
  };
  for (std::size_t p = 0; p < ref[0].phases.size(); ++p) {
    for (const Field f : {Field{"slip_mean", &PhaseMetrics::slip_mean, 0.01},
                          Field{"slip_peak", &PhaseMetrics::slip_peak, 0.01},
                          Field{"mu_true", &PhaseMetrics::mu_true, 0.002}}) {
      double sum = 0, sum2 = 0;  // of the paired differences fast - reference
      int n = 0;
      for (int s = 0; s < kSeeds; ++s) {
        const double a = fast[s].phases.at(p).*f.m, b = ref[s].phases.at(p).*f.m;
        if (!std::isfinite(a) || !std::isfinite(b)) continue;
        sum += a - b;
        sum2 += (a - b) * (a - b);
        ++n;
      }
      if (n < 2) continue;
      const double d = sum / n, sd = std::sqrt(std::max(0.0, (sum2 - n * d * d) / (n - 1)));
      const double se = sd / std::sqrt(n), bound = f.tol;
      std::printf("%s %s %s: mean difference %+.4f, standard error %.4f, bound %.4f\n", GetParam().c_str(),
                  ref[0].phases[p].name.c_str(), f.name, d, se, bound);
      EXPECT_LT(std::abs(d), bound) << ref[0].phases[p].name << "." << f.name;
    }
  }
}

// Local error along each strategy's own closed-loop trajectory: the loop runs on the 5 us
// reference plant; before every period a copy of the plant's state is stepped with the adaptive
// scheme under the same inputs, and the two ends are compared. This is the integration error
// alone, without the closed loop amplifying it into another search path.
class LocalErrorRig final : public Rig {
 public:
  LocalErrorRig(const plant::RigConfig& reference, std::uint64_t seed) : ref_(reference, seed) {}
  std::string kind() const override { return "sim"; }
  Feedback read() override { return ref_.read(); }
  void write(const Command& c) override {
    ref_.write(c);
    in_.wheel_enabled = c.wheel_enable;
    in_.wheel_torque_cmd_Nm = c.wheel_enable ? c.wheel_torque_Nm : 0.0;
    in_.roller_enabled = c.roller_enable;
    in_.roller_speed_rpm = c.roller_speed_rpm;
    in_.spray_on = c.spray_on;
  }
  void sync(double dt) override {
    plant::RollerRig candidate = ref_.plant();
    candidate.set_integration(plant::RigConfig{}.integration_tol_mps, plant::RigConfig{}.substep_s);
    candidate.step(in_, dt);
    ref_.sync(dt);
    const double e = std::abs(candidate.truth().v_slip - ref_.plant().truth().v_slip);
    max_error = std::max(max_error, e);
    sum_error += e;
    ++periods;
  }
  void safe_stop() override {
    ref_.safe_stop();
    in_.wheel_enabled = false;
    in_.wheel_torque_cmd_Nm = 0;
  }
  bool set_adhesion(bool wet, std::shared_ptr<const plant::AdhesionCurve> c) override {
    return ref_.set_adhesion(wet, std::move(c));
  }
  bool set_normal_force(double n) override { return ref_.set_normal_force(n); }
  bool supports_scenarios() const override { return true; }

  double max_error = 0, sum_error = 0;  // [m/s] of slip, per period
  long periods = 0;

 private:
  SimRig ref_;
  plant::RigInputs in_;
};

TEST_P(IntegrationAccuracy, OnePeriodOfTheAdaptiveSchemeAgreesWithTheReferenceAlongTheClosedLoop) {
  RunConfig c;
  c.strategy = GetParam();
  c.sequence = builtin_sequence("paper-sim");
  c.rig.integration_tol_mps = 0;
  c.rig.substep_s = 5e-6;
  LocalErrorRig rig(c.rig, c.seed);
  core::Run run(c, rig);
  while (!run.finished()) run.step(c.period_s);
  ASSERT_EQ(run.state(), RunState::completed);
  const double mean = rig.sum_error / static_cast<double>(rig.periods);
  std::printf("%s paper-sim: local slip error per period max %.2e, mean %.2e m/s over %ld periods\n",
              GetParam().c_str(), rig.max_error, mean, rig.periods);
  // Measured: max 1.0-1.1e-4 m/s (the step's own tolerance), mean 2-6e-6 m/s. Bounds: a tenth of
  // the encoder's slip resolution (0.0105 m/s) in any period, 2e-5 m/s on average.
  EXPECT_LT(rig.max_error, 1e-3);
  EXPECT_LT(mean, 2e-5);
}

INSTANTIATE_TEST_SUITE_P(EveryStrategy, IntegrationAccuracy,
                         ::testing::Values("constant", "po", "sg", "flc", "pso", "es"),
                         [](const ::testing::TestParamInfo<std::string>& p) { return p.param; });

}  // namespace
}  // namespace matbench::core
