// PSO: eqs. 15-16 with fixed random numbers (linear, as the paper, and in ln v), the fitness,
// the search/hold/change-detection cycle on a synthetic torque-slip map, and the paper preset.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>

#include "control/strategies/pso.h"
#include "control/strategy.h"

namespace matbench::control {
namespace {

ParticleSwarm::Config defaults() { return ParticleSwarm::Config::table().defaults(); }

TEST(Pso, VelocityAndPositionUpdateFollowEquations15And16InLinearSpace) {
  auto c = defaults();
  c.log_space = 0;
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
  c.log_space = 0;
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

TEST(Pso, InLogSpaceTheSameEquationsMoveTheLogarithmOfTheSlip) {
  auto c = defaults();  // log_space = 1
  c.w = 0.5;
  c.c1 = 0.8;
  c.c2 = 1.0;
  c.u_max_rel = 0.7;
  // x = 0.1, p_best = 0.2, g_best = 0.4, u = 0.1 (ln units), r1 = 0.5, r2 = 0.25:
  // u' = 0.05 + 0.8*0.5*ln 2 + 1.0*0.25*ln 4 = 0.05 + 0.4 ln 2 + 0.5 ln 2 = 0.05 + 0.9 ln 2
  //    = 0.673832 (below u_max_rel); x' = 0.1 exp(u') = 0.196177.
  const auto m = ParticleSwarm::move(c, 0.1, 0.1, 0.2, 0.4, 0.5, 0.25);
  EXPECT_NEAR(m.u, 0.05 + 0.9 * std::log(2.0), 1e-12);
  EXPECT_NEAR(m.x, 0.1 * std::exp(0.05 + 0.9 * std::log(2.0)), 1e-12);
  // The same pull at half the slip: the same share of it (a relative step).
  const auto m10 = ParticleSwarm::move(c, 0.05, 0.1, 0.1, 0.2, 0.5, 0.25);
  EXPECT_NEAR(m10.u, m.u, 1e-12);
  // Clamped to +-u_max_rel = 0.7: x = 0.1 pulled to g_best 0.8 by r2 = 1 (u = ln 8 = 2.08).
  const auto mc = ParticleSwarm::move(c, 0.1, 0.0, 0.1, 0.8, 0.0, 1.0);
  EXPECT_NEAR(mc.u, 0.7, 1e-12);
  EXPECT_NEAR(mc.x, 0.1 * std::exp(0.7), 1e-12);
}

TEST(Pso, PaperObjectiveIsTheAbsoluteSlopeAndTheDefaultRanksTheTorqueFirst) {
  auto c = defaults();
  c.objective = 0;
  EXPECT_DOUBLE_EQ(ParticleSwarm::fitness(c, 0.3, 2.0, 9.0), 2.0);
  EXPECT_DOUBLE_EQ(ParticleSwarm::fitness(c, 0.3, -2.0, 9.0), 2.0);
  c.objective = 1;
  c.w_slope = 0.5;
  c.k_unstable = 1.0;
  // 0.5 * 2 * 0.3 - 9 = -8.7; negative slope costs double: 0.5 * 4 * 0.3 - 9 = -8.4.
  EXPECT_DOUBLE_EQ(ParticleSwarm::fitness(c, 0.3, 2.0, 9.0), 0.5 * 2.0 * 0.3 - 9.0);
  EXPECT_DOUBLE_EQ(ParticleSwarm::fitness(c, 0.3, -2.0, 9.0), 0.5 * 4.0 * 0.3 - 9.0);
  // A flat plateau (s = 0) 1 N*m below the peak loses to a point near the peak with some slope.
  EXPECT_LT(ParticleSwarm::fitness(c, 0.2, 1.0, 9.0), ParticleSwarm::fitness(c, 0.6, 0.0, 8.0));
  // Scale-free: the same curve at 10x the torque and 10x the slip (the same slope) scales the
  // fitness by 10, so it ranks the same way.
  EXPECT_DOUBLE_EQ(10 * ParticleSwarm::fitness(c, 0.3, 2.0, 9.0), ParticleSwarm::fitness(c, 3.0, 2.0, 90.0));
  EXPECT_TRUE(std::isinf(ParticleSwarm::fitness(c, 0.3, NAN, 9.0)));
}

TEST(Pso, ThePerturbationIsAShareOfTheSlipBetweenItsBounds) {
  auto c = defaults();
  c.delta_rel = 0.2;
  c.delta_min_mps = 0.012;
  c.delta_mps = 0.04;
  EXPECT_DOUBLE_EQ(ParticleSwarm::delta_at(c, 0.1), 0.02);
  EXPECT_DOUBLE_EQ(ParticleSwarm::delta_at(c, 0.03), 0.012);
  EXPECT_DOUBLE_EQ(ParticleSwarm::delta_at(c, 0.5), 0.04);
  c.delta_rel = 0;  // the paper preset: fixed
  EXPECT_DOUBLE_EQ(ParticleSwarm::delta_at(c, 0.03), 0.04);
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
  in.torque_ref = 30;  // T* well above the curve: the slip loop, not T*, sets the torque
  double cmd = 0.15;
  bool wet = false;
  double t = 0;
  for (; t < 30.0; t += 1e-3) {  // at most 4 sweeps of ~1.1 s each per search
    if (t > 12.0) wet = true;
    in.v_slip = cmd;
    in.v_wheel = in.v_roller + cmd;
    in.torque_est = 15.0 * (wet ? mu_wet(cmd) : mu_dry(cmd));
    in.torque_cmd = in.torque_est;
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

// Runs the strategy on a quasi-static rig (the slip follows the command at once, torque =
// 15 mu(v)) for `seconds`; `mu` may switch curves by time. Returns the last command.
template <class Mu>
double run_quasi_static(Strategy& s, Mu mu, double t0, double seconds, double cmd = 0.15) {
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.571;
  in.torque_ref = 30;
  for (double t = t0; t < t0 + seconds; t += 1e-3) {
    in.v_slip = cmd;
    in.v_wheel = in.v_roller + cmd;
    in.torque_est = 15.0 * mu(t, cmd);
    in.torque_cmd = in.torque_est;
    cmd = s.step(in).v_slip_ref;
    if (!std::isfinite(cmd)) return NAN;
  }
  return cmd;
}

// A table-like curve: a sharp peak of 0.4 at 0.1 m/s, then a plateau at 0.3 from 0.3 m/s on.
double mu_plateau(double v) {
  if (v < 0.1) return 0.4 * v / 0.1;
  if (v < 0.3) return 0.4 - 0.1 * (v - 0.1) / 0.2;
  return 0.3;
}

TEST(Pso, TheDefaultFindsASharpPeakBeforeAPlateauWhereThePaperObjectiveHoldsTheFlat) {
  // The paper's |dT/dv| is ~0 on the whole plateau as at the peak (issue 8: 0.66 m/s held on a
  // peak at 0.06 m/s); the default ranks by torque first.
  ParticleSwarm def(defaults(), 5);
  const double v_def = run_quasi_static(def, [](double, double v) { return mu_plateau(v); }, 0, 12);
  EXPECT_EQ(def.status().phase, ParticleSwarm::Phase::holding);
  EXPECT_GT(mu_plateau(v_def), 0.97 * 0.4) << "default held " << v_def;
  int on_plateau = 0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    auto paper = make_strategy("pso", preset_values("pso", "paper"), seed);
    const double v = run_quasi_static(*paper, [](double, double v) { return mu_plateau(v); }, 0, 30);
    on_plateau += v > 0.3 ? 1 : 0;
  }
  EXPECT_GE(on_plateau, 3) << "the plain objective should prefer the flat plateau on most seeds";
}

TEST(Pso, PaperPresetIsTheLinearUpdateWithThePlainObjectiveAndWholeRangeResets) {
  const ParamValues& p = preset_values("pso", "paper");
  auto value = [&](const std::string& name) {
    for (const auto& [n, v] : p)
      if (n == name) return v;
    return static_cast<double>(NAN);
  };
  EXPECT_EQ(value("log_space"), 0);
  EXPECT_EQ(value("objective"), 0);
  EXPECT_EQ(value("reseed_span"), 0);
  EXPECT_EQ(value("search_check"), 0);
  EXPECT_EQ(value("unimodal"), 0);
  EXPECT_EQ(value("rate_max"), 0);
  EXPECT_EQ(value("delta_rel"), 0);
  EXPECT_EQ(value("u_max"), 3.0);  // the schema's maximum: no clamp inside the range
  EXPECT_EQ(value("refine"), 0);  // the paper holds g_best
  const auto d = defaults();
  EXPECT_NE(d.log_space, 0);
  EXPECT_NE(d.objective, 0);
  EXPECT_GT(d.reseed_span, 0);
  EXPECT_NE(d.refine, 0);
  EXPECT_NO_THROW(make_strategy("pso", p, 1));
}

TEST(Pso, AChangeWhileHoldingReseedsAroundTheHeldSlipAndForgetsTheOldBests) {
  auto c = defaults();
  ParticleSwarm pso(c, 3);
  auto mu = [](double t, double v) { return t < 10 ? mu_dry(v) : 2.0 * mu_wet(v); };
  double cmd = run_quasi_static(pso, mu, 0, 9.99);
  ASSERT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
  const double held = cmd;
  EXPECT_EQ(pso.status().changes, 0);
  // Adhesion up (wet x2: peak 0.5 at 0.35 m/s): the torque at the held slip rises, a search
  // starts around the held slip with every best forgotten.
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.571;
  in.torque_ref = 30;
  bool seen = false;
  for (double t = 10; t < 11 && !seen; t += 1e-3) {
    in.v_slip = cmd;
    in.torque_est = 15.0 * mu(t, cmd);
    in.torque_cmd = in.torque_est;
    cmd = pso.step(in).v_slip_ref;
    if (pso.status().changes == 1) {
      seen = true;
      const auto& st = pso.status();
      EXPECT_EQ(st.phase, ParticleSwarm::Phase::searching);
      for (int i = 0; i < ParticleSwarm::kParticles; ++i) {
        EXPECT_GE(st.x[i], held / c.reseed_span - 1e-12) << i;
        EXPECT_LE(st.x[i], held * c.reseed_span + 1e-12) << i;
        EXPECT_TRUE(std::isinf(st.p_fit[i])) << "stale p_best of particle " << i;
      }
      EXPECT_TRUE(std::isinf(st.g_fit)) << "stale g_best";
    }
  }
  ASSERT_TRUE(seen) << "the change was not detected within 1 s";
  cmd = run_quasi_static(pso, mu, 11, 8, cmd);
  EXPECT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
  EXPECT_GT(2.0 * mu_wet(cmd), 0.97 * 0.5) << "new peak 0.5 at 0.35 m/s; held " << cmd;
}

TEST(Pso, AfterAChangeOneWindowAtTheCurrentSlipPicksTheSideTheSwarmIsSeededOn) {
  // Dry peak (0.25 m/s) held; then a curve rising through the held slip with its peak at
  // 0.6 m/s: mu = 0.5 (v/0.6) exp(1 - v/0.6), relative slope d ln mu / d ln v = 1 - v/0.6 =
  // 0.58 at 0.25 m/s (> edge_slope), so the swarm is seeded on [x0, x0 span].
  auto c = defaults();
  ParticleSwarm pso(c, 11);
  auto far = [](double v) { return 0.5 * (v / 0.6) * std::exp(1 - v / 0.6); };
  auto mu = [&](double t, double v) { return t < 10 ? mu_dry(v) : far(v); };
  double cmd = run_quasi_static(pso, mu, 0, 9.99);
  ASSERT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
  const double x0 = cmd;
  cmd = run_quasi_static(pso, mu, 10, 1.0, cmd);  // detection (~0.1 s) + probe window (~0.3 s)
  ASSERT_EQ(pso.status().changes, 1);
  for (int i = 0; i < ParticleSwarm::kParticles; ++i) {
    EXPECT_GE(pso.status().x[i], x0 - 1e-9) << i;
    EXPECT_LE(pso.status().x[i], x0 * c.reseed_span + 1e-9) << i;
  }
  EXPECT_GE(pso.status().g_best, x0 - 1e-9) << "the best so far lies on the rising side";
  cmd = run_quasi_static(pso, mu, 11, 8, cmd);
  EXPECT_GT(far(cmd), 0.97 * 0.5) << "new peak 0.5 at 0.6 m/s; held " << cmd;
}

TEST(Pso, RejectsASwitchThatIsNotZeroOrOneAndASpanBelowOnePointOne) {
  auto c = defaults();
  c.objective = 0.5;
  try {
    ParticleSwarm p(c, 1);
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "objective");
    EXPECT_NE(std::string(e.what()).find("(0 or 1)"), std::string::npos) << e.what();
  }
  c = defaults();
  c.reseed_span = 1.05;
  try {
    ParticleSwarm p(c, 1);
    FAIL();
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "reseed_span");
    EXPECT_NE(std::string(e.what()).find("at least 1.1"), std::string::npos) << e.what();
  }
}

// A flat top: rising linearly to 0.5 at 0.3 m/s, then falling by only 0.02 per m/s (a Polach
// plateau). Crest 0.5 at 0.3 m/s; 0.5 % below it lies anywhere in [0.297, 0.425] m/s.
double mu_flat(double v) { return v < 0.3 ? 0.5 * v / 0.3 : 0.5 - 0.02 * (v - 0.3); }

TEST(Pso, RefinementSettlesOnTheCrestOfAFlatTopAndEndsHolding) {
  auto c = defaults();
  c.refine = 1;
  ParticleSwarm pso(c, 5);
  const double v = run_quasi_static(pso, [](double, double x) { return mu_flat(x); }, 0, 12);
  EXPECT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
  // The pattern search takes a lower slip while its torque stays within refine_level_rel (0.1 %)
  // of the best seen, and a higher one only for a gain of refine_gain_rel (0.5 %), so it ends
  // near the crest's low-slip end: mu >= 0.998 * 0.5 means v in [0.2994, 0.35] m/s (measured:
  // 0.308). Without refinement (seed 5) the swarm held 0.416 m/s (mu 0.4977).
  EXPECT_GT(mu_flat(v), 0.998 * 0.5) << "held " << v;
  EXPECT_LT(v, 0.36) << "a level lower slip is preferred on a flat top";
  auto off = defaults();
  off.refine = 0;
  ParticleSwarm plain(off, 5);
  const double v0 = run_quasi_static(plain, [](double, double x) { return mu_flat(x); }, 0, 12);
  EXPECT_GT(v0, 0.36) << "the case no longer shows what refinement adds";
}

TEST(Pso, RefinementForgetsABestMeasuredOnAStaleCurve) {
  // The search converges on the dry curve; while it refines, the curve drops to 0.5x the wet
  // one (peak 0.125 at 0.35 m/s). The refinement re-measures its centre before it compares, so it
  // climbs the new curve instead of holding the dry best (whose torque is 2.6x too high).
  auto c = defaults();
  c.refine = 1;
  ParticleSwarm pso(c, 3);
  double t_refine = -1;
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.571;
  in.torque_ref = 30;
  double cmd = 0.15;
  for (double t = 0; t < 20 && t_refine < 0; t += 1e-3) {
    in.v_slip = cmd;
    in.torque_est = 15.0 * mu_dry(cmd);
    in.torque_cmd = in.torque_est;
    cmd = pso.step(in).v_slip_ref;
    if (pso.status().phase == ParticleSwarm::Phase::refining) t_refine = t;
  }
  ASSERT_GT(t_refine, 0) << "never refined";
  const int changes = pso.status().changes;
  auto low = [](double, double v) { return 0.5 * mu_wet(v); };
  cmd = run_quasi_static(pso, low, 0, 10, cmd);
  (void)changes;
  // The centre was measured again on the new curve: the best's torque is the new curve's at the
  // best (within the +-10 % window dither: dmu/dv ~ 0 at the peak, <= 2 % here), not the dry one.
  EXPECT_NEAR(pso.status().g_torque, 15.0 * 0.5 * mu_wet(pso.status().g_best),
              0.02 * 15.0 * 0.125);
  EXPECT_GT(0.5 * mu_wet(cmd), 0.97 * 0.125) << "held " << cmd;
}

TEST(Pso, ChangeDetectionWhileHoldingSeesAdhesionFallAsWellAsRise) {
  // Dry peak (0.6 at 0.25 m/s) held, then the curve halves: at the held slip the torque falls
  // by 50 %, far beyond max(5 % T, 0.03 N*m); a search starts and ends on the new peak.
  ParticleSwarm pso(defaults(), 3);
  auto mu = [](double t, double v) { return t < 10 ? mu_dry(v) : 0.5 * mu_dry(v); };
  double cmd = run_quasi_static(pso, mu, 0, 9.99);
  ASSERT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
  ASSERT_EQ(pso.status().changes, 0);
  cmd = run_quasi_static(pso, mu, 10, 0.3, cmd);
  EXPECT_EQ(pso.status().changes, 1) << "a fall of adhesion was not detected within 0.3 s";
  cmd = run_quasi_static(pso, mu, 10.3, 8, cmd);
  EXPECT_GT(0.5 * mu_dry(cmd), 0.97 * 0.3) << "held " << cmd;
}

TEST(Pso, AProbeThatDisagreesWithItselfSeedsTheSwarmBelowInsteadOfProbingAgain) {
  // Dry peak held, then the torque drifts up by 200 %/s at any slip (the slip loop losing hold
  // of a steep falling side looks like this to the strategy). The probe's two x0 - delta/2
  // torques, ~0.15 s apart, differ by ~30 % (> search_check_rel 15 %): the probe fails and the
  // four particles are seeded on [x0 / reseed_span, x0], the side where the slip loop holds.
  // (Before, the failed probe started a new search at x0, whose probe failed the same way.)
  auto c = defaults();
  ParticleSwarm pso(c, 3);
  auto mu = [](double t, double v) { return mu_dry(v) * (t < 10 ? 1.0 : 1.0 + 2.0 * (t - 10)); };
  double cmd = run_quasi_static(pso, mu, 0, 9.99);
  ASSERT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
  const double x0 = pso.status().g_best;
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.571;
  in.torque_ref = 1e3;
  bool below = false;
  for (double t = 10; t < 11 && !below; t += 1e-3) {
    in.v_slip = cmd;
    in.torque_est = 15.0 * mu(t, cmd);
    in.torque_cmd = in.torque_est;
    cmd = pso.step(in).v_slip_ref;
    const auto& st = pso.status();
    if (st.changes != 1) continue;
    below = true;
    for (int i = 0; i < ParticleSwarm::kParticles; ++i)
      below = below && st.x[i] <= x0 + 1e-9 && st.x[i] >= x0 / c.reseed_span - 1e-9;
  }
  EXPECT_TRUE(below) << "the swarm was never seeded on [x0/3, x0] after the failed probe";
  EXPECT_EQ(pso.status().changes, 1) << "the failed probe started another search";
}

// Runs `pso` from t0 on the quasi-static rig until a change has been detected and the probe
// has re-seeded the swarm (the positions differ from those start_search set); returns whether
// that happened within `seconds`. `noise(k)` is added to the torque of sample k.
template <class Mu, class Noise>
bool run_until_probe_seeded(ParticleSwarm& pso, Mu mu, Noise noise, double t0, double seconds,
                            double& cmd) {
  StrategyInput in;
  in.active = true;
  in.v_roller = 1.571;
  in.torque_ref = 30;
  std::array<double, ParticleSwarm::kParticles> at_start{};
  bool started = false;
  int k = 0;
  for (double t = t0; t < t0 + seconds; t += 1e-3, ++k) {
    in.v_slip = cmd;
    in.torque_est = 15.0 * mu(t, cmd) + noise(k);
    in.torque_cmd = in.torque_est;
    cmd = pso.step(in).v_slip_ref;
    const auto& st = pso.status();
    if (!started && st.changes == 1) {
      started = true;
      at_start = st.x;
    } else if (started && st.x != at_start) {
      return true;
    }
  }
  return false;
}

// After the dry peak (0.25 m/s) is held, the curve becomes a sharp peak of 0.2 at 0.05 m/s with
// a flat tail of 0.15 from 0.1 m/s on (a table plateau): the probe at the held x0 reads slope 0.
double mu_low_peak_flat_tail(double v) {
  if (v < 0.05) return 0.2 * v / 0.05;
  if (v < 0.1) return 0.2 - 0.05 * (v - 0.05) / 0.05;
  return 0.15;
}

TEST(Pso, AFlatProbeAfterAChangeSeedsTheSwarmBelowTheHeldSlipAndSweepsItDownward) {
  // change_below = 1: no measured rise at x0, so the four particles are seeded on
  // [x0 / reseed_span, x0] = [x0/3, x0] and the sweep starts at the highest of them (the rig is
  // at x0). Before (change_below = 0) the "near the peak" seeding was [x0/sqrt 3, x0 sqrt 3],
  // i.e. up to 1.73 x0 = 0.43 m/s on a curve whose peak is at 0.05 m/s.
  for (double below : {1.0, 0.0}) {
    auto c = defaults();
    c.change_below = below;
    ParticleSwarm pso(c, 3);
    auto mu = [](double t, double v) { return t < 10 ? mu_dry(v) : mu_low_peak_flat_tail(v); };
    double cmd = run_quasi_static(pso, mu, 0, 9.99);
    ASSERT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
    const double x0 = pso.status().g_best;
    ASSERT_GT(x0, 0.15) << "the held slip must lie on the new curve's flat tail";
    ASSERT_TRUE(run_until_probe_seeded(pso, mu, [](int) { return 0.0; }, 10, 1.0, cmd));
    const auto& st = pso.status();
    const auto [lo, hi] = std::minmax_element(st.x.begin(), st.x.end());
    if (below != 0) {
      EXPECT_GE(*lo, x0 / c.reseed_span - 1e-9);
      EXPECT_LE(*hi, x0 + 1e-9);
      EXPECT_EQ(st.x[st.order[0]], *hi) << "the first sweep runs from x0 down";
      EXPECT_EQ(st.x[st.order[ParticleSwarm::kParticles - 1]], *lo);
    } else {
      EXPECT_GE(*lo, x0 / std::sqrt(c.reseed_span) - 1e-9);
      EXPECT_LE(*hi, x0 * std::sqrt(c.reseed_span) + 1e-9);
      EXPECT_GT(*hi, x0) << "before, the symmetric seeding put particles above x0 (seed 3)";
    }
  }
}

TEST(Pso, AProbeRiseWithinTheTorqueNoiseDoesNotSendTheSwarmUp) {
  // The held dry peak x0 ~ 0.25 m/s; the new curve rises through x0 with a relative slope
  // d ln mu / d ln v = 0.1 (> edge_slope 0.05): mu = 0.3 (v / 0.25)^0.1, T = 15 mu ~ 4.5 N*m.
  // delta = clamp(0.2 x0, 0.012, 0.04) = 0.04 m/s, so T2 - (T1 + T3)/2 ~ 4.5 * 0.1 *
  // ln(0.27 / 0.23) = 0.072 N*m. Torque noise +-a alternating each sample: each sub-window mean
  // (45 samples) has se ~ a / sqrt(44) and the difference se_dT = sqrt(1 + 2/4) a / sqrt(44) =
  // 0.185 a. With a = 0.5 N*m, se_dT = 0.092 and slope_z 2 asks for 0.18 > 0.072: the rise is
  // not significant, and the swarm is seeded below x0. Without the noise (se = 0) it is, and the
  // swarm is seeded on [x0, 3 x0] as before; with slope_z = 0 even the noisy rise counts.
  auto rising = [](double v) { return 0.3 * std::pow(v / 0.25, 0.1); };
  auto mu = [&](double t, double v) { return t < 10 ? mu_dry(v) : rising(v); };
  struct Case {
    double a, z;
    bool up;
  };
  for (const Case k : {Case{0.5, 2.0, false}, Case{0.0, 2.0, true}, Case{0.5, 0.0, true}}) {
    auto c = defaults();
    c.slope_z = k.z;
    ParticleSwarm pso(c, 3);
    double cmd = run_quasi_static(pso, mu, 0, 9.99);
    ASSERT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
    const double x0 = pso.status().g_best;
    auto noise = [&](int n) { return n % 2 == 0 ? k.a : -k.a; };
    ASSERT_TRUE(run_until_probe_seeded(pso, mu, noise, 10, 1.0, cmd)) << "a " << k.a << " z " << k.z;
    const auto& st = pso.status();
    const auto [lo, hi] = std::minmax_element(st.x.begin(), st.x.end());
    if (k.up) {
      EXPECT_GE(*lo, x0 - 1e-9) << "a " << k.a << " z " << k.z;
      EXPECT_LE(*hi, x0 * c.reseed_span + 1e-9);
    } else {
      EXPECT_GE(*lo, x0 / c.reseed_span - 1e-9) << "a " << k.a << " z " << k.z;
      EXPECT_LE(*hi, x0 + 1e-9) << "a " << k.a << " z " << k.z;
    }
  }
}

TEST(Pso, TheTorqueSettlingAfterAChangeIsNotReadAsARiseOnAFlatTail) {
  // The held dry peak x0 ~ 0.25 m/s; the new curve has a flat tail (0.15) there, and the torque
  // settles to it as T = 15 (0.15) - D e^(-(t - 10)/tau), D = 0.8 N*m, tau = 0.15 s. The three
  // sub-windows of the probe, h ~ 0.08 s apart from t1 ~ 0.11 s, see T1 < T2 < T3 with
  // T2 - (T1 + T3)/2 = D e^(-t1/tau) (1 - q)^2 / 2 ~ 0.03 N*m, q = e^(-h/tau) ~ 0.59: without
  // noise a significant rise of relative slope 0.03 / 0.04 * 0.25 / 1.9 ~ 0.1 > edge_slope 0.05
  // (T3 - T1 ~ 0.25 N*m stays under the in-window change test's 15 % of 1.9 N*m), and
  // probe_both = 0 seeds the swarm on [x0, 3 x0] (up to 0.75 m/s on a curve whose peak is at
  // 0.05). probe_both = 1 asks for T2 above T3 as well, which a monotonic settling never gives
  // (T3 > T2): no rise, seeded on [x0/3, x0].
  auto mu = [](double t, double v) {
    return t < 10 ? mu_dry(v) : mu_low_peak_flat_tail(v) - 0.8 * std::exp(-(t - 10) / 0.15) / 15.0;
  };
  for (double both : {1.0, 0.0}) {
    auto c = defaults();
    c.probe_both = both;
    ParticleSwarm pso(c, 3);
    double cmd = run_quasi_static(pso, mu, 0, 9.99);
    ASSERT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
    const double x0 = pso.status().g_best;
    ASSERT_GT(x0, 0.15) << "the held slip must lie on the new curve's flat tail";
    ASSERT_TRUE(run_until_probe_seeded(pso, mu, [](int) { return 0.0; }, 10, 1.0, cmd));
    const auto& st = pso.status();
    const auto [lo, hi] = std::minmax_element(st.x.begin(), st.x.end());
    if (both != 0) {
      EXPECT_GE(*lo, x0 / c.reseed_span - 1e-9);
      EXPECT_LE(*hi, x0 + 1e-9) << "the settling was read as a rise";
    } else {
      EXPECT_GE(*lo, x0 - 1e-9) << "before, the settling read as a rise (seeded [x0, 3 x0])";
      EXPECT_LE(*hi, x0 * c.reseed_span + 1e-9);
    }
  }
}

TEST(Pso, TheNewSwitchesAreOffInThePaperPreset) {
  const ParamValues& p = preset_values("pso", "paper");
  auto value = [&](const std::string& name) {
    for (const auto& [n, v] : p)
      if (n == name) return v;
    return static_cast<double>(NAN);
  };
  EXPECT_EQ(value("slope_z"), 0);
  EXPECT_EQ(value("change_below"), 0);
  EXPECT_EQ(value("probe_both"), 0);
  auto c = defaults();
  c.change_below = 0.5;
  EXPECT_THROW(ParticleSwarm(c, 1), ParamError);
}

TEST(Pso, SameSeedReproducesTheSameSearch) {
  auto run = [](std::uint64_t seed) {
    ParticleSwarm pso(defaults(), seed);
    StrategyInput in;
    in.active = true;
    in.torque_ref = 30;
    double cmd = 0.15, sum = 0;
    for (int k = 0; k < 5000; ++k) {
      in.v_slip = cmd;
      in.torque_est = 15.0 * mu_dry(cmd);
      in.torque_cmd = in.torque_est;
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

namespace matbench::control {

// The learned ceiling (runaway_ceiling.h) on PSO's command: held at g_best on the dry curve, the
// wheel runs away twice (one period at g_best + 1 m/s: more than max(0.05, 1.0 x g_best) above
// it, too short for the 0.1 s monitor filter to read as a change); the command is then capped at
// (1 - 0.1) x g_best while g_best itself is kept. With ceiling_hold_s 0 nothing changes.
TEST(Pso, TwoRunawaysWhileHoldingCapTheCommandAtNinetyPercentOfGBest) {
  for (double hold : {10.0, 0.0}) {
    auto c = ParticleSwarm::Config::table().defaults();
    c.ceiling_hold_s = hold;
    ParticleSwarm pso(c, 7);
    double cmd = run_quasi_static(pso, [](double, double v) { return mu_dry(v); }, 0, 11.9);
    ASSERT_EQ(pso.status().phase, ParticleSwarm::Phase::holding);
    const double g = pso.status().g_best;
    ASSERT_NEAR(cmd, g, 1e-9);
    StrategyInput in;
    in.active = true;
    in.v_roller = 1.571;
    in.torque_ref = 30;
    auto period = [&](double v_slip) {
      in.v_slip = v_slip;
      in.v_wheel = in.v_roller + v_slip;
      in.torque_est = in.torque_cmd = 15.0 * mu_dry(g);
      return pso.step(in).v_slip_ref;
    };
    for (int k = 0; k < 2; ++k) {
      for (int i = 0; i < 200; ++i) cmd = period(cmd);  // tracking
      cmd = period(g + 1.0);                             // a runaway
    }
    for (int i = 0; i < 10; ++i) cmd = period(cmd);
    EXPECT_EQ(pso.status().phase, ParticleSwarm::Phase::holding) << "hold " << hold;
    EXPECT_NEAR(pso.status().g_best, g, 1e-12);
    EXPECT_NEAR(cmd, hold > 0 ? 0.9 * g : g, 1e-9) << "hold " << hold;
  }
}

TEST(Pso, TheLearnedCeilingIsOffInThePaperPreset) {
  int found = 0;
  for (const auto& [n, v] : preset_values("pso", "paper"))
    if (n == "ceiling_hold_s") {
      EXPECT_EQ(v, 0);
      ++found;
    }
  EXPECT_EQ(found, 1);
}

}  // namespace matbench::control
