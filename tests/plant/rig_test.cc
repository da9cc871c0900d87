// The simulated roller rig: dynamics against closed-form solutions, drives, sensors, wetting,
// robustness and the convergence of the sub-step integration.
#include "plant/rig.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <tuple>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <set>
#include <string>
#include <vector>

namespace matbench::plant {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDt = 1e-3;  // [s] the control period the rig runs under

double roller_rpm(const RigTruth& t, const RigConfig& c) {
  return t.omega_R / c.Rg_R * 60.0 / (2 * kPi);
}

TEST(RigConfig, SchemaBindsEveryFieldWithItsInitialiserAsDefault) {
  const auto& table = RigConfig::table();
  // RigConfig holds only doubles: a binding per field means the sizes agree.
  EXPECT_EQ(table.bindings().size() * sizeof(double), sizeof(RigConfig));
  std::set<std::string> names;
  const RigConfig defaults{};
  for (const auto& b : table.bindings()) {
    EXPECT_TRUE(names.insert(std::string(b.spec.name)).second) << "duplicate " << b.spec.name;
    EXPECT_EQ(b.spec.default_value, defaults.*(b.member)) << b.spec.name;
    EXPECT_LE(b.spec.min, b.spec.default_value) << b.spec.name;
    EXPECT_GE(b.spec.max, b.spec.default_value) << b.spec.name;
    EXPECT_FALSE(b.spec.unit.empty()) << b.spec.name;
    EXPECT_FALSE(b.spec.description.empty()) << b.spec.name;
  }
  EXPECT_NE(table.find("J_W"), nullptr);
  EXPECT_NE(table.find("substep_s"), nullptr);
  EXPECT_NO_THROW(defaults.validate());
}

TEST(RigConfig, RejectsAnOutOfRangeFieldNamingItsValueAndLimit) {
  RigConfig c;
  c.J_W = -1;
  try {
    c.validate();
    FAIL() << "accepted J_W = -1";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "rig.J_W");
    EXPECT_EQ(std::string(e.what()), "rig.J_W = -1 is below the minimum 1e-05 kg*m^2");
  }
  EXPECT_THROW(RollerRig{c}, ParamError);
}

TEST(RollerRig, SetRollingGivesBothShaftsTheRollerSurfaceSpeedWithZeroSlip) {
  RollerRig rig;
  rig.set_rolling(60.0);
  const RigTruth t = rig.truth();
  EXPECT_NEAR(t.v_R, 2 * kPi * 0.25, 1e-12);  // 60 rpm at the roller: 1.571 m/s
  EXPECT_NEAR(t.v_W, t.v_R, 1e-12);
  EXPECT_NEAR(t.v_slip, 0.0, 1e-12);
  EXPECT_EQ(t.mu, 0.0);
  EXPECT_NEAR(roller_rpm(t, rig.config()), 60.0, 1e-9);
}

TEST(RollerRig, FreeRunningWheelDecaysWithItsViscousTimeConstant) {
  // No contact (F_N = 0) and both drives off: J_W dw/dt = -beta_W w, so
  // w(t) = w0 exp(-beta_W t / J_W) = w0 exp(-0.5 t) with the defaults.
  RollerRig rig;
  rig.set_normal_force(0.0);
  rig.set_rolling(60.0);
  const double w0 = rig.truth().omega_W;
  const double wR0 = rig.truth().omega_R;
  const RigInputs off{};
  for (int k = 1; k <= 4000; ++k) {
    rig.step(off, kDt);
    if (k % 500 == 0) {
      const double t = k * kDt;
      EXPECT_NEAR(rig.truth().omega_W, w0 * std::exp(-0.001 / 0.002 * t),
                  0.005 * w0 * std::exp(-0.5 * t))
          << "t=" << t;
      EXPECT_NEAR(rig.truth().omega_R, wR0 * std::exp(-0.002 / 0.007 * t),
                  0.005 * wR0 * std::exp(-0.002 / 0.007 * t))
          << "t=" << t;
    }
  }
}

TEST(RollerRig, WheelTorqueFollowsAFirstOrderLagReaching63PercentAtTau) {
  RollerRig rig;
  RigInputs in;
  in.wheel_enabled = true;
  in.wheel_torque_cmd_Nm = 10.0;
  rig.step(in, rig.config().torque_lag_s);  // one period of exactly tau
  // The lag is integrated exactly, so 10 (1 - e^-1) holds to rounding; the brief asks 2 %.
  EXPECT_NEAR(rig.truth().torque_W, 10.0 * (1 - std::exp(-1.0)), 1e-9);
  rig.step(in, 10 * rig.config().torque_lag_s);
  EXPECT_NEAR(rig.truth().torque_W, 10.0 * (1 - std::exp(-11.0)), 1e-9);
}

TEST(RollerRig, WheelTorqueIsLimitedToRatedTorqueInBothDirections) {
  RollerRig rig;
  RigInputs in;
  in.wheel_enabled = true;
  in.wheel_torque_cmd_Nm = 100.0;
  rig.step(in, 0.05);  // 33 time constants: settled to 28.1 (1 - e^-33)
  EXPECT_NEAR(rig.truth().torque_W, 28.1, 1e-9);
  in.wheel_torque_cmd_Nm = -100.0;
  rig.step(in, 0.05);
  EXPECT_NEAR(rig.truth().torque_W, -28.1, 1e-9);
}

TEST(RollerRig, TheDrivesSpeedBandTakesOverAtItsEdgesInEveryIntegrationScheme) {
  // No contact (F_N = 0): at the band's top the drive's speed loop balances the bearing loss,
  // gain (w_max - w) = beta_W w, so w = w_max gain / (gain + beta_W) = 100 / 1.001 = 99.900 rad/s
  // with gain 1 N*m*s/rad; at the bottom under a braking command w = 20 / 1.001 = 19.980 rad/s.
  // Inside the band the command passes unchanged and the flag stays down.
  for (int scheme = 0; scheme < 3; ++scheme) {
    RigConfig c;
    if (scheme == 1) c.integration_tol_mps = 0;  // fixed sub-steps
    if (scheme == 2) c.drivetrain_compliant = 1;
    RollerRig rig(c);
    rig.set_normal_force(0.0);
    RigInputs in;
    in.wheel_enabled = true;
    in.wheel_torque_cmd_Nm = 10.0;
    in.wheel_speed_min_rad_s = 20.0;
    in.wheel_speed_max_rad_s = 100.0;
    rig.set_rolling(60.0);  // the wheel at 47.1 rad/s: inside the band
    rig.step(in, kDt);
    EXPECT_FALSE(rig.sample(kDt).speed_limit_active) << scheme;
    EXPECT_NEAR(rig.truth().torque_W, 10.0 * (1 - std::exp(-kDt / c.torque_lag_s)), 1e-6) << scheme;
    for (int k = 0; k < 1000; ++k) rig.step(in, kDt);
    EXPECT_NEAR(rig.truth().omega_W, 100.0 / 1.001, 0.01) << scheme;
    EXPECT_NEAR(rig.truth().torque_W, 0.001 * 100.0 / 1.001, 0.01) << scheme;
    EXPECT_TRUE(rig.sample(kDt).speed_limit_active) << scheme;
    in.wheel_torque_cmd_Nm = -10.0;
    for (int k = 0; k < 1000; ++k) rig.step(in, kDt);
    EXPECT_NEAR(rig.truth().omega_W, 20.0 / 1.001, 0.01) << scheme;
    EXPECT_TRUE(rig.sample(kDt).speed_limit_active) << scheme;
  }
}

TEST(RollerRig, ASpeedBandOfGainZeroOrInfiniteEdgesLeavesTheCommandAlone) {
  RigConfig c;
  c.speed_limit_gain_Nms_per_rad = 0;
  RollerRig rig(c);
  rig.set_normal_force(0.0);
  RigInputs in;
  in.wheel_enabled = true;
  in.wheel_torque_cmd_Nm = 1.0;
  in.wheel_speed_max_rad_s = 10.0;  // ignored at gain 0
  for (int k = 0; k < 100; ++k) rig.step(in, kDt);
  EXPECT_GT(rig.truth().omega_W, 40.0);  // 1 N*m on 0.002 kg*m^2 for 0.1 s: ~49 rad/s
  EXPECT_FALSE(rig.sample(kDt).speed_limit_active);
  RollerRig free_rig;  // default gain, default (infinite) band
  free_rig.set_normal_force(0.0);
  in.wheel_speed_max_rad_s = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 100; ++k) free_rig.step(in, kDt);
  EXPECT_NEAR(free_rig.truth().omega_W, rig.truth().omega_W, 1e-9);
}

TEST(RollerRig, DisabledWheelDriveProducesNoTorqueAtOnce) {
  RollerRig rig;
  RigInputs in;
  in.wheel_enabled = true;
  in.wheel_torque_cmd_Nm = 10.0;
  rig.step(in, 0.01);
  ASSERT_GT(rig.truth().torque_W, 9.0);
  in.wheel_enabled = false;
  rig.step(in, 50e-6);
  EXPECT_EQ(rig.truth().torque_W, 0.0);
}

TEST(RollerRig, NonFiniteTorqueCommandIsTreatedAsZero) {
  RollerRig rig;
  RigInputs in;
  in.wheel_enabled = true;
  in.wheel_torque_cmd_Nm = NAN;
  rig.step(in, kDt);
  EXPECT_EQ(rig.truth().torque_W, 0.0);
  in.wheel_torque_cmd_Nm = INFINITY;
  rig.step(in, kDt);
  EXPECT_EQ(rig.truth().torque_W, 0.0);
}

TEST(RollerRig, DisabledRollerDriveProducesNoTorqueAndCoasts) {
  RollerRig rig;
  rig.set_normal_force(0.0);
  rig.set_rolling(60.0);
  RigInputs in;
  in.roller_speed_rpm = 60.0;  // commanded but the drive is off
  rig.step(in, kDt);
  EXPECT_EQ(rig.truth().torque_R, 0.0);
  EXPECT_LT(roller_rpm(rig.truth(), rig.config()), 60.0);
}

TEST(RollerRig, NormalForceSetterIgnoresNaNAndClampsToTheSchema) {
  RollerRig rig;
  rig.set_normal_force(450.0);
  rig.set_normal_force(NAN);
  rig.set_rolling(60.0);
  RigInputs in;
  in.wheel_enabled = true;
  in.wheel_torque_cmd_Nm = 5.0;
  in.roller_enabled = true;
  in.roller_speed_rpm = 60.0;
  for (int k = 0; k < 1000; ++k) rig.step(in, kDt);
  // Still 450 N: mu = (T_W - beta_W w_W) Rg_W / (F_N r_W) = 0.33 in steady adhesion.
  const RigTruth t = rig.truth();
  EXPECT_NEAR(t.mu, (5.0 - 0.001 * t.omega_W) * 3.75 / (450.0 * 0.125), 2e-3);
  rig.set_normal_force(-10.0);  // clamped to 0: no contact, no adhesion force on the shafts
  const double wR = t.omega_R;
  in.roller_enabled = false;
  in.wheel_enabled = false;
  rig.step(in, kDt);
  // Implicit Euler: (1 + h beta/J)^-20 vs e^{-20 h beta/J} differs by 20 (h beta/J)^2 / 2 = 2e-9.
  EXPECT_NEAR(rig.truth().omega_R, wR * std::exp(-0.002 / 0.007 * kDt), 1e-8 * wR);
}

TEST(RollerRig, TruthPeakFollowsTheWetnessWithinTheRefreshBand) {
  RollerRig rig;
  RigInputs in;
  in.spray_on = true;
  const AdhesionCurve dry(profiles::dry()), wet(profiles::wet());
  for (int k = 0; k < 6000; ++k) {
    rig.step(in, kDt);
    const RigTruth t = rig.truth();
    if (k % 97 == 0) {
      // Refreshed after 1e-3 of wetness; the peak moves by at most |mu_dry - mu_wet| ~ 0.35
      // per unit wetness, so the cached value is within 0.35e-3 of the exact blend's.
      EXPECT_NEAR(t.mu_peak, blended_peak(dry, wet, t.wetness).mu, 0.4e-3) << "k=" << k;
    }
  }
}

TEST(RollerRig, EncoderCountsAreTheFlooredAngleAndTheSpeedIsWithinOneCountPerWindow) {
  // No friction and no contact: both shafts keep their speed exactly, so the angle is w t.
  RigConfig c;
  c.beta_W = 0;
  c.beta_R = 0;
  RollerRig rig(c);
  rig.set_normal_force(0.0);
  rig.set_rolling(61.3);  // not a whole number of counts per period, so no angle sits on an edge
  const double wW = rig.truth().omega_W, wR = rig.truth().omega_R;
  const double counts_per_rad = 4 * 500 / (2 * kPi);
  const int N = 10;
  for (int k = 1; k <= 200; ++k) {
    rig.step(RigInputs{}, kDt);
    const RigSensors s = rig.sample(kDt);
    const double t = k * kDt;
    EXPECT_EQ(s.wheel_counts, static_cast<std::int64_t>(std::floor(wW * t * counts_per_rad)));
    EXPECT_EQ(s.roller_counts, static_cast<std::int64_t>(std::floor(wR * t * counts_per_rad)));
    // Fewer than N periods of history at the start: the window is what exists so far.
    const int m = std::min(k, N);
    const double one_count = 1.0 / counts_per_rad / (m * kDt) * (1 + 1e-9);  // [rad/s]
    EXPECT_NEAR(s.wheel_speed_rad_s, wW, one_count) << "k=" << k;
    EXPECT_NEAR(s.roller_speed_rad_s, wR, one_count) << "k=" << k;
  }
}

TEST(RollerRig, SpeedEstimateUsesTheActualPeriodsWhenTheyAreUneven) {
  // The real-time runner passes measured periods (1 ms +- jitter). With the window divided by
  // the sum of the periods, a constant speed is estimated within one count per window whatever
  // the jitter; dividing by N times the latest period would be off by up to the jitter ratio.
  RigConfig c;
  c.beta_W = 0;
  c.beta_R = 0;
  RollerRig rig(c);
  rig.set_normal_force(0.0);
  rig.set_rolling(60.0);
  const double wR = rig.truth().omega_R;
  const double counts_per_rad = 4 * 500 / (2 * kPi);
  double window_min = 1e9;
  for (int k = 1; k <= 400; ++k) {
    const double dt = kDt * (k % 3 == 0 ? 1.30 : k % 3 == 1 ? 0.80 : 0.95);  // +30 % / -20 %
    rig.step(RigInputs{}, dt);
    const RigSensors s = rig.sample(dt);
    if (k < 10) continue;
    // 10 periods of this pattern span at least 9.45 ms
    window_min = std::min(window_min, 9.45e-3);
    const double one_count = 1.0 / counts_per_rad / window_min * (1 + 1e-9);
    EXPECT_NEAR(s.roller_speed_rad_s, wR, one_count) << "k=" << k;
  }
}

TEST(RollerRig, RollerSpeedLoopHolds60RpmUnderAnAdhesionLoad) {
  RollerRig rig;
  rig.set_normal_force(450.0);
  rig.set_rolling(60.0);
  RigInputs in;
  in.roller_enabled = true;
  in.roller_speed_rpm = 60.0;
  in.wheel_enabled = true;
  in.wheel_torque_cmd_Nm = 5.0;  // mu = 5 / (450 * 0.0333) = 0.33 < 0.6: adhesion holds
  double sum_rpm = 0, sum_TR = 0;
  int n = 0;
  for (int k = 1; k <= 3000; ++k) {
    rig.step(in, kDt);
    if (k > 2000) {
      sum_rpm += roller_rpm(rig.truth(), rig.config());
      sum_TR += rig.truth().torque_R;
      ++n;
    }
  }
  EXPECT_NEAR(sum_rpm / n, 60.0, 0.005 * 60.0);  // steady error < 0.5 %
  // In steady state the roller brakes what the wheel transmits:
  // T_R = beta_R w_R - (T_W - beta_W w_W) k_R / k_W.
  const RigTruth t = rig.truth();
  const double kW = 0.125 / 3.75, kR = 0.25 / (192.0 / 26.0);
  const double expected = 0.002 * t.omega_R - (5.0 - 0.001 * t.omega_W) * kR / kW;
  EXPECT_NEAR(sum_TR / n, expected, 0.01 * std::abs(expected));
  EXPECT_GT(t.v_slip, 0.0);
  EXPECT_LT(t.v_slip, t.v_peak);  // on the stable side of the dry curve
}

TEST(RollerRig, RollerSpeedReferenceIsSlewedAtTheConfiguredAcceleration) {
  RollerRig rig;
  rig.set_normal_force(0.0);
  RigInputs in;
  in.roller_enabled = true;
  in.roller_speed_rpm = 60.0;
  for (int k = 0; k < 250; ++k) rig.step(in, kDt);
  // The reference reaches 30 rpm at 0.25 s (120 rpm/s); the stiff PI lags it by a few rpm only.
  EXPECT_NEAR(roller_rpm(rig.truth(), rig.config()), 30.0, 2.0);
  for (int k = 0; k < 1500; ++k) rig.step(in, kDt);
  EXPECT_NEAR(roller_rpm(rig.truth(), rig.config()), 60.0, 0.01);
}

TEST(RollerRig, WetnessReachesOneMinusInverseEAtTauWetAndDriesWithTauDry) {
  RollerRig rig;
  RigInputs in;
  in.spray_on = true;
  for (int k = 0; k < 2000; ++k) rig.step(in, kDt);  // tau_wet = 2 s
  const double s1 = 1 - std::exp(-1.0);
  EXPECT_NEAR(rig.truth().wetness, s1, 1e-9);  // exact discretisation
  in.spray_on = false;
  for (int k = 0; k < 20000; ++k) rig.step(in, kDt);  // tau_dry = 20 s
  EXPECT_NEAR(rig.truth().wetness, s1 * std::exp(-1.0), 1e-9);
}

TEST(RollerRig, TruthBlendsTheCurvesWithWetnessAndReportsTheBlendsPeak) {
  RollerRig rig;
  rig.set_normal_force(450.0);
  rig.set_rolling(60.0);
  RigInputs in;
  in.roller_enabled = true;
  in.roller_speed_rpm = 60.0;
  in.wheel_enabled = true;
  in.wheel_torque_cmd_Nm = 2.0;
  in.spray_on = true;
  for (int k = 0; k < 1000; ++k) rig.step(in, kDt);
  const RigTruth t = rig.truth();
  const AdhesionCurve dry(profiles::dry()), wet(profiles::wet());
  const double s = t.wetness;
  EXPECT_NEAR(t.mu, (1 - s) * dry.mu(t.v_slip) + s * wet.mu(t.v_slip), 1e-12);
  const Peak p = blended_peak(dry, wet, s);
  EXPECT_NEAR(t.mu_peak, p.mu, 1e-9);
  EXPECT_NEAR(t.v_peak, p.v_slip, 1e-9);
}

TEST(RollerRig, SetAdhesionSwitchesTheCurveInstantly) {
  RollerRig rig;
  rig.set_normal_force(450.0);
  rig.set_rolling(60.0);
  RigInputs in;
  in.roller_enabled = true;
  in.roller_speed_rpm = 60.0;
  in.wheel_enabled = true;
  in.wheel_torque_cmd_Nm = 5.0;
  for (int k = 0; k < 500; ++k) rig.step(in, kDt);
  ASSERT_NEAR(rig.truth().mu_peak, 0.600, 0.002);
  const double v = rig.truth().v_slip;
  const AdhesionCurve p2(profiles::p2());
  rig.set_dry_curve(p2);
  const RigTruth t = rig.truth();
  EXPECT_DOUBLE_EQ(t.mu_peak, p2.peak().mu);
  EXPECT_DOUBLE_EQ(t.v_peak, p2.peak().v_slip);
  EXPECT_DOUBLE_EQ(t.v_slip, v);  // speeds do not jump, only the curve
  EXPECT_DOUBLE_EQ(t.mu, p2.mu(v));
}

TEST(RollerRig, TorqueNoiseIsReproducibleForASeedAndDiffersBetweenSeeds) {
  RollerRig a({}, 7), b({}, 7), c({}, 8);
  bool any_difference = false;
  for (int k = 0; k < 100; ++k) {
    const double ea = a.sample(kDt).wheel_torque_est_Nm;
    EXPECT_EQ(ea, b.sample(kDt).wheel_torque_est_Nm);
    any_difference |= ea != c.sample(kDt).wheel_torque_est_Nm;
  }
  EXPECT_TRUE(any_difference);
  // reset() restarts the sequence: the run is reproducible from the ctor seed.
  RollerRig d({}, 7);
  const double first = d.sample(kDt).wheel_torque_est_Nm;
  d.reset();
  EXPECT_EQ(d.sample(kDt).wheel_torque_est_Nm, first);
}

TEST(RollerRig, TorqueNoiseHasTheConfiguredStandardDeviation) {
  RollerRig rig({}, 3);
  const int n = 20000;
  double sum = 0, sum2 = 0;
  for (int k = 0; k < n; ++k) {
    const double x = rig.sample(kDt).wheel_torque_est_Nm;  // true torque is 0
    sum += x;
    sum2 += x * x;
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  // The sample std of 20000 normals is within 3 sigma = 3 * 0.02 / sqrt(2 n) = 0.3 e-3.
  EXPECT_NEAR(sd, 0.02, 0.0005);
  EXPECT_NEAR(mean, 0.0, 3 * 0.02 / std::sqrt(n));
}

TEST(RollerRig, SeededRandomCommandsNeverProduceNaN) {
  std::mt19937_64 gen(20240613);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double specials[] = {NAN, INFINITY, -INFINITY, 1e300, -1e300};
  for (int episode = 0; episode < 12; ++episode) {
    RigConfig c;
    c.substep_s = 20e-6 + 200e-6 * u(gen);
    c.roller_kp = 50 * u(gen);
    c.drivetrain_compliant = episode % 2;  // half the episodes with the two-mass drive train
    c.integration_tol_mps = episode % 4 < 2 ? c.integration_tol_mps : 0.0;
    RollerRig rig(c, episode);
    // Each episode mixes the curve families, including the stiff Polach one.
    const int fam = episode % 3;
    if (fam == 1) rig.set_dry_curve(AdhesionCurve(profiles::polach_dry()));
    if (fam == 2) {
      rig.set_dry_curve(AdhesionCurve(TableParams{{{0.1, 0.5}, {0.2, 0.6}, {0.4, 0.3}}}));
    }
    rig.set_wet_curve(AdhesionCurve(profiles::polach_wet()));
    rig.set_normal_force(5000 * u(gen));
    if (u(gen) < 0.5) rig.set_rolling(200 * (u(gen) - 0.5));
    RigInputs in;
    for (int k = 0; k < 3000; ++k) {
      if (k % 50 == 0) {
        in.wheel_enabled = u(gen) < 0.8;
        in.roller_enabled = u(gen) < 0.8;
        in.spray_on = u(gen) < 0.3;
        in.wheel_torque_cmd_Nm =
            u(gen) < 0.1 ? specials[static_cast<int>(5 * u(gen))] : 60 * (u(gen) - 0.5);
        in.roller_speed_rpm = u(gen) < 0.05 ? NAN : 200 * (u(gen) - 0.5);
        if (u(gen) < 0.1) rig.set_normal_force(u(gen) < 0.5 ? NAN : 3000 * u(gen));
      }
      const double dt = 1e-4 + 3e-3 * u(gen);
      rig.step(in, dt);
      const RigSensors s = rig.sample(dt);
      const RigTruth t = rig.truth();
      for (double x : {t.omega_W, t.omega_R, t.v_slip, t.torque_W, t.torque_R, t.mu, t.mu_peak,
                       t.v_peak, t.wetness, s.wheel_speed_rad_s, s.roller_speed_rad_s,
                       s.wheel_torque_est_Nm}) {
        ASSERT_TRUE(std::isfinite(x)) << "episode " << episode << " k " << k;
      }
      ASSERT_LE(std::abs(t.torque_W), c.T_rated_W);
      ASSERT_LE(std::abs(t.torque_R), c.T_rated_R);
    }
  }
}

// ---- Convergence of the sub-step integration ----------------------------------------------

struct Trajectory {
  std::vector<double> v_slip, mu;  // sampled every control period
};

// The paper's slip scenario without a controller: F_N = 450 N, roller loop at 60 rpm, wheel
// torque ramped at 5 N*m/s from 0 until it crosses the curve's peak (dry: mu = 0.6 needs 9 N*m,
// at 1.8 s; Polach dry: 0.491 needs 7.4 N*m, at 1.47 s), where the wheel runs away on the falling
// flank; cut to 0 at t_cut so it re-adheres (the stiff rising flank again); rolls on to 3 s.
//! substep_s > 0: the fixed scheme at that sub-step; substep_s = 0: the adaptive scheme at
//! tolerance tol_mps.
Trajectory run_slip_scenario(double substep_s, const AdhesionSpec& curve, double t_cut,
                             double tol_mps = 0) {
  RigConfig c;
  if (substep_s > 0) {
    c.substep_s = substep_s;
    c.integration_tol_mps = 0;
  } else {
    c.integration_tol_mps = tol_mps;
  }
  RollerRig rig(c);
  rig.set_dry_curve(AdhesionCurve(curve));
  rig.set_normal_force(450.0);
  rig.set_rolling(60.0);
  RigInputs in;
  in.roller_enabled = true;
  in.roller_speed_rpm = 60.0;
  in.wheel_enabled = true;
  Trajectory tr;
  for (int k = 0; k < 3000; ++k) {
    const double t = k * kDt;
    in.wheel_torque_cmd_Nm = t < t_cut ? 5.0 * t : 0.0;
    rig.step(in, kDt);
    const RigTruth x = rig.truth();
    tr.v_slip.push_back(x.v_slip);
    tr.mu.push_back(x.mu);
  }
  return tr;
}

struct Difference {
  double max_dv = 0;           // [m/s] max |v_slip difference| over the run
  double max_dv_adhering = 0;  // [m/s] the same before t_peak, while the wheel adheres
  double mean_dmu = 0;         // [-] |difference of the run means of mu|
  double max_slip = 0;         // [m/s] of the first trajectory, to show the scenario slips
};

Difference compare(const Trajectory& a, const Trajectory& b, double t_peak) {
  Difference d;
  double sa = 0, sb = 0;
  for (std::size_t k = 0; k < a.v_slip.size(); ++k) {
    const double dv = std::abs(a.v_slip[k] - b.v_slip[k]);
    d.max_dv = std::max(d.max_dv, dv);
    if (k * kDt < t_peak) d.max_dv_adhering = std::max(d.max_dv_adhering, dv);
    d.max_slip = std::max(d.max_slip, a.v_slip[k]);
    sa += a.mu[k];
    sb += b.mu[k];
  }
  d.mean_dmu = std::abs(sa - sb) / a.mu.size();
  return d;
}

// Measured (Release, x86-64): at 50 us against 25 us, max |dv| = 6.4e-3 m/s (dry) and
// 0.9e-3 m/s (Polach), both at the instant of re-adhesion, when the slip collapses from metres
// per second to the rising flank within a few ms; while adhering the runs agree to 1e-5 m/s,
// and mean mu to 1e-6. Halving keeps halving the difference: the scheme is first order.
TEST(Convergence, HalvingTheFixedSchemesSubstepChangesTheSlipRunByLessThanTheTolerance) {
  const double h = RigConfig{}.substep_s;
  const Difference d = compare(run_slip_scenario(h, profiles::dry(), 1.95),
                               run_slip_scenario(h / 2, profiles::dry(), 1.95), 1.75);
  EXPECT_GT(d.max_slip, 1.0) << "the scenario must actually slip past the peak";
  // Tolerances: 0.01 m/s is 4 % of the dry peak slip, below what any strategy resolves; 0.002
  // in mean mu is below the 2 % band of the peak-search metric; while adhering the integration
  // must be far more precise than the slip any strategy aims at (1e-4 m/s).
  EXPECT_LT(d.max_dv, 0.01);
  EXPECT_LT(d.max_dv_adhering, 1e-4);
  EXPECT_LT(d.mean_dmu, 0.002);
}

TEST(Convergence, HalvingTheFixedSchemesSubstepOnTheStiffPolachCurveChangesLittle) {
  // Polach's initial slope (2/pi)(kA + kS) Kv = 49 s/m makes the contact time constant ~35 us,
  // shorter than the sub-step: the linearly implicit step must still converge.
  const double h = RigConfig{}.substep_s;
  const Difference d = compare(run_slip_scenario(h, profiles::polach_dry(), 1.6),
                               run_slip_scenario(h / 2, profiles::polach_dry(), 1.6), 1.4);
  EXPECT_GT(d.max_slip, 1.0);
  EXPECT_LT(d.max_dv, 0.01);
  EXPECT_LT(d.max_dv_adhering, 1e-4);
  EXPECT_LT(d.mean_dmu, 0.002);
}

// The adaptive L-stable scheme (the default) against the fixed scheme at 5 us, the reference
// integration, on the same runaway and re-adhesion scenarios, with the same tolerances.
TEST(Convergence, TheAdaptiveSchemeStaysWithinTheToleranceOfTheFiveMicrosecondReference) {
  const double tol = RigConfig{}.integration_tol_mps;
  ASSERT_GT(tol, 0.0) << "the adaptive scheme is the default";
  for (const auto& [curve, t_cut, t_peak] :
       {std::tuple{AdhesionSpec{profiles::dry()}, 1.95, 1.75},
        std::tuple{AdhesionSpec{profiles::polach_dry()}, 1.6, 1.4}}) {
    const Difference d = compare(run_slip_scenario(0, curve, t_cut, tol),
                                 run_slip_scenario(5e-6, curve, t_cut), t_peak);
    EXPECT_GT(d.max_slip, 1.0);
    EXPECT_LT(d.max_dv, 0.01);
    EXPECT_LT(d.max_dv_adhering, 1e-4);
    EXPECT_LT(d.mean_dmu, 0.002);
    std::printf("%s: max dv %.2e, adhering %.2e, mean dmu %.2e\n", family_name(curve).c_str(),
                d.max_dv, d.max_dv_adhering, d.mean_dmu);
  }
}

TEST(Convergence, TighteningTheAdaptiveToleranceTenfoldChangesTheSlipRunLittle) {
  const double tol = RigConfig{}.integration_tol_mps;
  const Difference d = compare(run_slip_scenario(0, profiles::dry(), 1.95, tol),
                               run_slip_scenario(0, profiles::dry(), 1.95, tol / 10), 1.75);
  EXPECT_GT(d.max_slip, 1.0);
  EXPECT_LT(d.max_dv, 0.01);
  EXPECT_LT(d.max_dv_adhering, 1e-4);
  EXPECT_LT(d.mean_dmu, 0.002);
}

TEST(AdaptiveStep, ExtremeLoadAndInertiaStayFiniteAndEveryPeriodCompletes) {
  // The stiffest corner of the schema: J_W at its minimum, 20 kN on a Polach curve, torque
  // jumping at random between the limits. The step budget and the clipped-slope fallback must
  // keep every period bounded and finite, and the encoder must keep counting the distance.
  RigConfig c;
  c.J_W = 1e-5;
  c.torque_lag_s = 0;
  RollerRig rig(c, 7);
  rig.set_dry_curve(AdhesionCurve(profiles::polach_dry()));
  rig.set_normal_force(20000.0);
  rig.set_rolling(60.0);
  RigInputs in;
  in.roller_enabled = in.wheel_enabled = true;
  in.roller_speed_rpm = 60.0;
  std::mt19937 g(3);
  std::uniform_real_distribution<double> u(-c.T_rated_W, c.T_rated_W);
  for (int k = 0; k < 2000; ++k) {
    in.wheel_torque_cmd_Nm = u(g);
    rig.step(in, 1e-3);
    const RigTruth x = rig.truth();
    ASSERT_TRUE(std::isfinite(x.omega_W) && std::isfinite(x.omega_R) && std::isfinite(x.mu)) << "period " << k;
    ASSERT_LT(std::abs(x.v_slip), 50.0) << "period " << k;
  }
  // 2 s at 60 rpm: the roller turned about 2 revolutions' worth of encoder counts (4 x 500 per
  // motor revolution, gear 192/26): 2 s x 1 rev/s x 7.38 x 2000 = 29,538 counts, within 5 %.
  EXPECT_NEAR(static_cast<double>(rig.sample(1e-3).roller_counts), 29538.0, 1500.0);
}

TEST(Convergence, ATooLooseAdaptiveToleranceIsCaughtByTheSameComparison) {
  // 1e-2 m/s per step lets whole periods pass in one step at re-adhesion: the comparison must
  // see it, or the tests above prove nothing.
  const Difference d = compare(run_slip_scenario(0, profiles::dry(), 1.95, 1e-2),
                               run_slip_scenario(5e-6, profiles::dry(), 1.95), 1.75);
  EXPECT_TRUE(d.max_dv >= 0.01 || d.max_dv_adhering >= 1e-4) << d.max_dv << " " << d.max_dv_adhering;
}

}  // namespace
}  // namespace matbench::plant
