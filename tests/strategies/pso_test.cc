// PSO: eqs. 18-19 with fixed random numbers, the fitness, and the search/hold/reset cycle on a
// synthetic torque-slip map.
#include <gtest/gtest.h>

#include <cmath>

#include "control/strategies/pso.h"

namespace matbench::control {
namespace {

ParticleSwarm::Config defaults() { return ParticleSwarm::Config::table().defaults(); }

TEST(Pso, VelocityAndPositionUpdateFollowEquations18And19) {
  auto c = defaults();
  c.w = 0.5;
  c.c1 = 0.8;
  c.c2 = 1.0;
  // u = 0.5*0.1 + 0.8*0.25*(0.4 - 0.5) + 1.0*0.5*(0.3 - 0.5) = 0.05 - 0.02 - 0.1 = -0.07
  const auto m = ParticleSwarm::move(c, 0.5, 0.1, 0.4, 0.3, 0.25, 0.5);
  EXPECT_NEAR(m.u, -0.07, 1e-12);
  EXPECT_NEAR(m.x, 0.43, 1e-12);
}

TEST(Pso, VelocityIsClampedAndAPositionAtTheBoundKeepsOnlyTheMoveTaken) {
  auto c = defaults();
  c.w = 0.5;
  c.c1 = 0.8;
  c.c2 = 1.0;
  c.u_max = 0.3;
  c.v_max = 1.0;
  // u = 0.15 + 0.08 + 0.1 = 0.33 -> 0.3; x = 1.2 -> 1.0, so u = 0.1.
  const auto m = ParticleSwarm::move(c, 0.9, 0.3, 1.0, 1.0, 1.0, 1.0);
  EXPECT_NEAR(m.x, 1.0, 1e-12);
  EXPECT_NEAR(m.u, 0.1, 1e-12);
}

TEST(Pso, FitnessIsTheAbsoluteSlopeWithAnExtraCostOnTheUnstableSideLessTheTorqueTieBreak) {
  auto c = defaults();
  c.k_unstable = 1.0;
  c.w_torque = 0.0;
  EXPECT_DOUBLE_EQ(ParticleSwarm::fitness(c, 2.0, 9.0), 2.0);
  EXPECT_DOUBLE_EQ(ParticleSwarm::fitness(c, -2.0, 9.0), 4.0);
  c.w_torque = 5.0;
  // |s| = 2 and 1 N*m more torque (5 units) beats a flat point with 1 N*m less torque.
  EXPECT_DOUBLE_EQ(ParticleSwarm::fitness(c, 2.0, 9.0), 2.0 - 45.0);
  EXPECT_LT(ParticleSwarm::fitness(c, -2.0, 9.0), ParticleSwarm::fitness(c, 0.0, 7.6));
  EXPECT_TRUE(std::isinf(ParticleSwarm::fitness(c, NAN, 9.0)));
}

// A quasi-static rig: the slip follows the command at once and the torque is 15 * mu(v) on a
// double-exponential curve (dry: peak 0.6 at 0.25 m/s).
double mu_dry(double v) { return 0.6511 * (std::exp(-0.2640 * v) - std::exp(-16.901 * v)); }
double mu_wet(double v) { return 0.4465 * (std::exp(-1.0830 * v) - std::exp(-5.951 * v)); }

TEST(Pso, ConvergesNearThePeakOfAQuasiStaticCurveAndReinitialisesWhenItChanges) {
  ParticleSwarm pso(defaults(), 7);
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.571;
  double cmd = 0.15;
  bool wet = false;
  double t = 0;
  for (; t < 30.0; t += 1e-3) {  // 6 sweeps of ~1.7 s each per search
    if (t > 12.0) wet = true;
    in.v_slip = cmd;
    in.v_wheel = in.v_roller + cmd;
    in.torque_est = 15.0 * (wet ? mu_wet(cmd) : mu_dry(cmd));
    cmd = pso.step(in).v_slip_ref;
    ASSERT_TRUE(std::isfinite(cmd));
    if (t > 11.9 && t < 11.901) {
      EXPECT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
      EXPECT_NEAR(mu_dry(cmd), 0.6, 0.6 * 0.02) << "dry g_best " << cmd;
    }
  }
  EXPECT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
  EXPECT_GE(pso.status().searches, 2);
  EXPECT_NEAR(mu_wet(cmd), 0.25, 0.25 * 0.02) << "wet g_best " << cmd;
}

TEST(Pso, SameSeedReproducesTheSameSearch) {
  auto run = [](std::uint64_t seed) {
    ParticleSwarm pso(defaults(), seed);
    StrategyInput in;
    in.active = true;
    double cmd = 0.15, sum = 0;
    for (int k = 0; k < 5000; ++k) {
      in.v_slip = cmd;
      in.torque_est = 15.0 * mu_dry(cmd);
      cmd = pso.step(in).v_slip_ref;
      sum += cmd;
    }
    return sum;
  };
  EXPECT_EQ(run(3), run(3));
  EXPECT_NE(run(3), run(4));
}

}  // namespace
}  // namespace matbench::control
