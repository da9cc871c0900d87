// End to end on the simulated rig: the four MAT strategies on paper-dry-wet (issue 3). Only
// what the physics makes robust is asserted; the ranking (search time, ripple) is measured and
// shown in docs/results.md, not asserted.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "control/strategy.h"
#include "server/core/run.h"

using namespace matbench;
using namespace matbench::core;
using nlohmann::json;

namespace {

// Slip never above this [m/s] anywhere in a MAT run: 20 % above the constant-slip set point
// (1.0 m/s); MAT strategies search around peaks at 0.25-0.45 m/s and have no business there.
constexpr double kSlipLimit = 1.2;
// "ends each phase within 5 % of the curve's peak mu"
constexpr double kMinUtilisation = 0.95;
// "at least 1.15x the constant-slip mu in both phases"
constexpr double kMinGainOverConstant = 1.15;

const std::vector<std::string>& mat_ids() {
  static const std::vector<std::string> ids = [] {
    std::vector<std::string> v;
    for (const auto& s : control::strategies())
      if (s.id != "constant") v.push_back(s.id);
    return v;
  }();
  return ids;
}

RunConfig config(const std::string& strategy, const Sequence& seq, std::uint64_t seed = 1) {
  RunConfig c;
  c.strategy = strategy;
  c.sequence = seq;
  c.seed = seed;
  return c;
}

const PhaseMetrics& phase(const RunResult& r, const std::string& name) {
  for (const auto& p : r.phases)
    if (p.name == name) return p;
  throw std::runtime_error("no phase " + name);
}

struct Observed {
  RunResult result;
  double slip_max = 0;
  std::size_t nan = 0;
};

Observed observe(const RunConfig& c) {
  Observed o;
  o.result = run_simulated(c, [&](const Sample& s) {
    o.slip_max = std::max(o.slip_max, std::abs(s.v_slip));
    for (const auto& ch : kChannels)
      if (std::isnan(s.*(ch.member))) ++o.nan;
  });
  return o;
}

class MatStrategy : public ::testing::TestWithParam<std::string> {};

}  // namespace

TEST(MatStrategies, AllFourOfThePaperAreRegistered) {
  for (const char* id : {"constant", "po", "sg", "flc", "pso"}) EXPECT_NE(control::find_strategy(id), nullptr) << id;
}

TEST_P(MatStrategy, TracksThePeakOfTheDryAndWetCurvesWithBoundedSlip) {
  const Sequence seq = builtin_sequence("paper-dry-wet");
  const Observed mat = observe(config(GetParam(), seq));
  const Observed cst = observe(config("constant", seq));
  ASSERT_EQ(mat.result.state, RunState::completed) << alarm_name(mat.result.alarm);
  EXPECT_LT(mat.slip_max, kSlipLimit);
  for (const char* name : {"dry", "wet"}) {
    const auto& m = phase(mat.result, name);
    const auto& c = phase(cst.result, name);
    std::printf("[ measured ] %-4s %-3s mu_true %.3f of peak %.3f (%.1f %%), constant %.3f (x%.2f), "
                "search %.2f s, ripple %.3f, slip %.3f (peak %.3f)\n",
                GetParam().c_str(), name, m.mu_true, m.mu_peak, 100 * m.utilisation, c.mu_true,
                m.mu_true / c.mu_true, m.search_time_s, m.ripple_pp, m.slip_mean, m.slip_peak);
    EXPECT_GE(m.utilisation, kMinUtilisation) << name;
    EXPECT_GE(m.mu_true, kMinGainOverConstant * c.mu_true) << name;
  }
}

TEST_P(MatStrategy, ProducesNoNanAndStaysBoundedOverTwentySeeds) {
  const Sequence seq = builtin_sequence("paper-dry-wet");
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const Observed o = observe(config(GetParam(), seq, seed));
    EXPECT_EQ(o.nan, 0u) << "seed " << seed;
    EXPECT_EQ(o.result.state, RunState::completed) << "seed " << seed << " " << alarm_name(o.result.alarm);
    EXPECT_LT(o.slip_max, kSlipLimit) << "seed " << seed;
  }
}

TEST_P(MatStrategy, RecoversFromASuddenDropToALowAdhesionCurveWithoutRunawaySlip) {
  // Dry until 20 s, then an instant drop to the wet curve (peak 0.25 @ 0.35 m/s) with no
  // wetting transition: the worst case for a strategy sitting on the dry peak. The torque the
  // wheel carried (~9 N*m) is suddenly 5 N*m above what the contact can take, so a transient
  // slip excursion is physics (J_W = 0.002 kg*m^2), not a fault. "Recovered without runaway"
  // means: no trip, the excursion stays below kDropExcursionLimit, slip is back below
  // kDropRecoveredSlip within kDropRecoveryTime, afterwards it never exceeds kSlipLimit (a
  // strategy may search, not run away), and the new peak is tracked (utilisation >= 95 % over
  // the phase's last 5 s).
  constexpr double kDropExcursionLimit = 1.8;  // [m/s] measured 1.35-1.43; the trip is 3 m/s
  constexpr double kDropRecoveredSlip = 0.7;   // [m/s] twice the wet curve's peak slip
  constexpr double kDropRecoveryTime = 0.2;    // [s] measured 0.04-0.05 s
  json j = to_json(builtin_sequence("paper-dry-wet"));
  j["name"] = "sudden-drop";
  j["duration_s"] = 45.0;
  j["steps"] = json::array(
      {{{"at_s", 5.0}, {"action", "torque_ramp"}, {"target_Nm", 10.0}, {"rate_Nm_per_s", 5.0}, {"phase", "dry"}},
       {{"at_s", 20.0}, {"action", "set_adhesion"}, {"model", j["adhesion"]["wet"]}, {"phase", "low"}},
       {{"at_s", 40.0}, {"action", "torque_ramp"}, {"target_Nm", 0.0}, {"rate_Nm_per_s", 20.0}, {"phase", "coast"}}});
  double excursion = 0, recovered_at = NAN, after_recovery = 0;
  const auto r = run_simulated(config(GetParam(), parse_sequence(j)), [&](const Sample& s) {
    if (s.t < 20.0 || s.t > 40.0) return;
    const double v = std::abs(s.v_slip);
    if (std::isnan(recovered_at)) {
      excursion = std::max(excursion, v);
      if (s.t > 20.01 && v < kDropRecoveredSlip) recovered_at = s.t;
    } else {
      after_recovery = std::max(after_recovery, v);
    }
  });
  ASSERT_EQ(r.state, RunState::completed) << alarm_name(r.alarm);
  const auto& low = phase(r, "low");
  std::printf("[ measured ] %-4s after the drop: excursion %.3f m/s, back below %.1f m/s after %.2f s, "
              "then at most %.3f m/s; mu_true %.3f of peak %.3f (%.1f %%)\n",
              GetParam().c_str(), excursion, kDropRecoveredSlip, recovered_at - 20.0, after_recovery,
              low.mu_true, low.mu_peak, 100 * low.utilisation);
  EXPECT_LT(excursion, kDropExcursionLimit);
  EXPECT_LT(recovered_at - 20.0, kDropRecoveryTime);
  EXPECT_LT(after_recovery, kSlipLimit);
  EXPECT_GE(low.utilisation, kMinUtilisation);
}

INSTANTIATE_TEST_SUITE_P(PaperDryWet, MatStrategy, ::testing::ValuesIn(mat_ids()),
                         [](const auto& param_info) { return param_info.param; });
