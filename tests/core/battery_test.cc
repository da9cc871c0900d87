// The seeded random battery of issue 8: the generator covers the ranges it promises, and every
// MAT strategy over one seed (200 sequences) keeps the distribution this branch measured
// (README "Random battery"). The floors are regression guards at the measured values, not the
// issue's 0.97 target, which is not met everywhere (README says where and by how much).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <set>
#include <stdexcept>
#include <string>

#include "plant/adhesion.h"
#include "server/core/battery.h"

using namespace matbench;
using namespace matbench::core;

TEST(Battery, CoversTheIssuesRangesWithInstantChangesUpAndDownInTractionAndBraking) {
  const auto cases = make_battery(200, 1);
  ASSERT_EQ(cases.size(), 200u);
  std::set<std::string> families;
  int braking = 0, up = 0;
  for (const auto& c : cases) {
    const Sequence& s = c.sequence;
    EXPECT_GE(s.normal_force_N, 300);
    EXPECT_LE(s.normal_force_N, 900);
    EXPECT_GE(s.roller_speed_rpm, 30);
    EXPECT_LE(s.roller_speed_rpm, 120);
    ASSERT_EQ(s.phases().size(), 2u);
    EXPECT_EQ(s.phases()[1].start_s, c.t_change);
    const auto* change = std::get_if<SetAdhesion>(&s.steps.at(1).action);
    ASSERT_NE(change, nullptr);
    const plant::Peak a = plant::AdhesionCurve(s.dry).peak(), b = plant::AdhesionCurve(change->model).peak();
    for (const plant::Peak& p : {a, b}) {
      EXPECT_GE(p.mu, 0.05 * 0.99);
      EXPECT_LE(p.mu, 0.7 * 1.01);
      EXPECT_GE(p.v_slip, 0.05 * 0.99);
      EXPECT_LE(p.v_slip, 0.8 * 1.01);
    }
    EXPECT_EQ(b.mu > a.mu, c.change_up);
    const double torque = std::get<TorqueRamp>(s.steps.at(0).action).target_Nm;
    EXPECT_EQ(torque < 0, c.braking);
    // The demand exceeds both peaks, so the wheel slips on both curves.
    EXPECT_GT(std::abs(torque), std::max(a.mu, b.mu) * s.normal_force_N * 0.125 / 3.75);
    braking += c.braking;
    up += c.change_up;
    families.insert(c.family_before);
    families.insert(c.family_after);
    // Round trip through JSON: what `matbench run --sequence FILE` would read.
    EXPECT_EQ(to_json(parse_sequence(to_json(s))), to_json(s));
  }
  EXPECT_EQ(braking, 100);
  EXPECT_GT(up, 60);
  EXPECT_LT(up, 140);
  EXPECT_EQ(families, (std::set<std::string>{"double_exponential", "polach", "table"}));
}

TEST(Battery, TheSameSeedGivesTheSameBatteryAndAnotherSeedAnother) {
  const auto a = make_battery(20, 3), b = make_battery(20, 3), c = make_battery(20, 4);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(to_json(a[i].sequence), to_json(b[i].sequence));
  EXPECT_NE(to_json(a[0].sequence)["normal_force_N"], to_json(c[0].sequence)["normal_force_N"]);
}

TEST(Battery, QuantilesInterpolateAndCountNeverAsLast) {
  EXPECT_DOUBLE_EQ(quantile({4, 1, 3, 2}, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(quantile({1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11}, 0.1), 2.0);
  EXPECT_TRUE(std::isinf(quantile({1, INFINITY, INFINITY}, 0.9)));
  EXPECT_TRUE(std::isnan(quantile({}, 0.5)));
}

TEST(Battery, EveryCurveKeepsAShareOfItsPeakAtLargeSlipAsARailDoes) {
  // mu(v_p + 1 m/s) >= 0.3 mu_p: the double exponentials are drawn with 0.35..0.9 there
  // (a little less, 0.3, once the rising exponential's tail is counted); tables keep >= 0.58,
  // Polach's limit ratio A >= 0.2.
  for (const auto& c : make_battery(200, 2)) {
    const plant::AdhesionCurve a(c.sequence.dry);
    const plant::Peak p = a.peak();
    EXPECT_GE(a.mu(p.v_slip + 1.0), 0.3 * p.mu) << to_json(c.sequence).dump();
  }
}

namespace {
struct Floor {
  const char* strategy;
  double p10;     //!< lowest p10 of steady utilisation over the six kinds of phase
  double median;  //!< lowest median
  int faulted;    //!< most runs that may end faulted (of 200)
};
// Measured on seed 1 at stop 11 (README "Random battery": `battery --count 200 --seed 1`; the
// learned runaway ceiling in all five, the scan after a rise in SG and FLC, PSO's slope_z /
// change_below / probe_both in), minus ~0.03 on p10, ~0.006 on the median and two runs on
// faults: a regression guard, below the issue's 0.97 (not met everywhere). Lowest p10 / median /
// faulted runs measured: po 0.981 / 0.996 / 0, sg 0.984 / 0.997 / 0, flc 0.984 / 0.998 / 0, pso
// 0.977 / 0.999 / 0, es 0.985 / 0.997 / 0 (faults over seeds 1-5: 0 of 5000 runs).
constexpr Floor kFloors[] = {
    {"po", 0.95, 0.99, 2},  {"sg", 0.95, 0.99, 2}, {"flc", 0.95, 0.99, 2},
    {"pso", 0.94, 0.99, 2}, {"es", 0.95, 0.99, 2},
};
}  // namespace

TEST(Battery, EveryMatStrategyKeepsItsMeasuredDistributionOnSeedOne) {
  const auto cases = make_battery(200, 1);
  std::vector<std::string> ids;
  for (const auto& f : kFloors) ids.push_back(f.strategy);
  const auto results = run_battery(cases, ids);  // all cores
  const auto rows = summarize(cases, results);
  std::printf("| strategy | phase | n | util min | p10 | median | recovery median | p90 | faulted |\n");
  for (const auto& r : rows)
    std::printf("| %s | %s | %d | %.3f | %.3f | %.3f | %.2f | %.2f | %d |\n", r.strategy.c_str(), r.kind.c_str(),
                r.n, r.util_min, r.util_p10, r.util_median, r.recovery_median, r.recovery_p90, r.faulted);
  for (const auto& f : kFloors) {
    int faulted = 0;
    for (const auto& r : rows) {
      if (r.strategy != f.strategy) continue;
      ASSERT_GT(r.n, 40) << r.kind;
      EXPECT_GE(r.util_p10, f.p10) << f.strategy << " " << r.kind;
      EXPECT_GE(r.util_median, f.median) << f.strategy << " " << r.kind;
      faulted += r.faulted;
    }
    EXPECT_LE(faulted, f.faulted) << f.strategy;
  }
  // A completed run has every steady metric of both phases (a NaN would hide a failure).
  for (const auto& r : results) {
    if (r.state != RunState::completed) continue;
    for (const auto& p : r.phases) {
      EXPECT_TRUE(std::isfinite(p.utilisation)) << r.strategy << " case " << r.case_index << " " << p.name;
      EXPECT_TRUE(std::isfinite(p.tracking)) << r.strategy << " case " << r.case_index << " " << p.name;
    }
  }
}

namespace matbench::core {
namespace {

// One battery case (seed `seed`, index `index`, named `name`) with `strategy` at `run_seed` (as the
// 5-seed battery numbers it), with its defaults and with `off` set: both runs completed, with
// both phases.
struct OnOff {
  BatteryResult on, off;
};
OnOff run_case(std::uint64_t seed, std::size_t index, const std::string& name, const std::string& strategy,
               std::uint64_t run_seed, const control::ParamValues& off) {
  const auto all = make_battery(200, seed);
  EXPECT_EQ(all.at(index).sequence.name, name);
  const std::vector<BatteryCase> one = {all.at(index)};
  OnOff r{run_battery(one, {strategy}, 1, run_seed).at(0), run_battery(one, {strategy}, 1, run_seed, off).at(0)};
  EXPECT_EQ(r.on.state, RunState::completed);
  EXPECT_EQ(r.off.state, RunState::completed);
  EXPECT_EQ(r.on.phases.size(), 2u);
  EXPECT_EQ(r.off.phases.size(), 2u);
  if (r.on.phases.size() != 2 || r.off.phases.size() != 2) throw std::runtime_error(name + ": not two phases");
  return r;
}

// battery-5-32 (seed 5, case 32; run seed 833 as the 5-seed battery numbers it): traction, a sharp
// peak of 0.405 at 0.083 m/s, then up to a table peak of 0.70 at 0.457 m/s. P&O's runaways on the
// first curve cap its command at ~0.08 m/s; at that slip the new curve reads 35 % of its peak, a
// drop of the torque in steps each below the restart's 30 %. Released on such a drop the search
// climbs to the new peak; held, it stays capped until ceiling_hold_s after the last runaway.
TEST(Battery, AnUpChangeThatReadsAsADropAtTheCappedSlipReleasesTheCeiling) {
  const auto [on, off] = run_case(5, 32, "battery-5-32", "po", 833, {{"ceiling_drop_release", 0.0}});
  EXPECT_GE(on.phases[1].utilisation, 0.99);   // measured 0.999
  EXPECT_LT(off.phases[1].utilisation, 0.80);  // measured 0.702
}

// battery-2-125 (seed 2, case 125; run seed 326 as the 5-seed battery numbers it): braking, a flat
// table peak of 0.221 at 0.64 m/s, then up to a table peak of 0.371 at 0.114 m/s whose tail holds
// 0.27 at 0.57 m/s. At the old slip the torque rose by a fifth and the tail barely falls with the
// slip, so P&O's search walked out along it (to 1.1 m/s, 71.5 % of the new peak, over the slip
// bound). The scan after a rise (scan_rise 0.1, P&O's default since session 14) steps down in
// slip from the old peak to the new one.
TEST(Battery, PerturbObserveScansDownAfterARiseToAPeakAtLessSlipBehindAFlatTail) {
  const auto [on, off] = run_case(2, 125, "battery-2-125", "po", 326, {{"scan_rise", 0.0}});
  EXPECT_GE(on.phases[1].utilisation, 0.97);   // measured 0.991
  EXPECT_LT(off.phases[1].utilisation, 0.80);  // measured 0.715
  EXPECT_NEAR(on.slip_limit, 3 * 0.114 + 0.3, 0.005);
  EXPECT_LT(on.slip_max_after, on.slip_limit);    // measured 0.32 m/s: the scan's first step
  EXPECT_GT(off.slip_max_after, off.slip_limit);  // measured 1.32 m/s: out along the tail
}

// battery-3-42 (seed 3, case 42; run seed 443): traction, a Polach curve of peak 0.107 at 0.51
// m/s, then down to a table peak of 0.05 at 0.055 m/s whose tail is flat at 0.036 from 0.28 m/s.
// On the tail the dither sees no slope and the drop's transient walked ES's command up to 0.73
// m/s, then down over seconds, the wheel running away past the sharp peak (90 % of it, over the
// slip bound). The restart after a large drop (restart_drop 0.4, session 14) moves the centre to
// 0.7 of the slip one dither period after the drop.
TEST(Battery, ExtremumSeekingRestartsLowerAfterALargeDropOntoAFlatTail) {
  const auto [on, off] =
      run_case(3, 42, "battery-3-42", "es", 443, {{"restart_drop", 1.0}, {"forget_s", 0.5}});
  EXPECT_GE(on.phases[1].utilisation, 0.97);   // measured 0.981
  EXPECT_LT(off.phases[1].utilisation, 0.92);  // measured 0.900
  EXPECT_NEAR(on.slip_limit, 3 * 0.055 + 0.3, 0.005);
  EXPECT_LT(on.slip_max_after, on.slip_limit);
  EXPECT_GT(off.slip_max_after, off.slip_limit);  // measured 0.589 against 0.466
}

}  // namespace
}  // namespace matbench::core
