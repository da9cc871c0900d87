// The simulated rig's drive-train compliance (rig.h, drivetrain_*): the two-mass wheel side
// against its invariants (momentum, energy, natural frequency), its convergence under step and
// tolerance halving, its rigid limit, and the off switch.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

#include "plant/rig.h"

namespace matbench::plant {
namespace {

constexpr double kPi = std::numbers::pi;

RigConfig compliant(double tol_mps = RigConfig{}.integration_tol_mps) {
  RigConfig c;
  c.drivetrain_compliant = 1;
  c.integration_tol_mps = tol_mps;
  return c;
}

// ---- free oscillation: no contact, no friction, drives off --------------------------------

struct Oscillation {
  double E0 = 0, E1 = 0;     // [J] kinetic + spring energy after the kick and at the end
  double S0 = 0, S1 = 0;     // [J] the swing's share of it: E - L^2 / (2 J_W), L constant
  double L0 = 0, L1 = 0;     // [kg*m^2/s] angular momentum J_m w_m + J_L w_L
  double dissipated = 0;     // [J] integral of c (w_m - w_L)^2 dt
  double period = 0;         // [s] mean period of the twist's zero crossings
  double twist_amp = 0;      // [rad] largest |twist| after the kick
};

double energy(const RigConfig& c, const RigTruth& t) {
  const double Jm = c.drivetrain_motor_share * c.J_W, JL = (1 - c.drivetrain_motor_share) * c.J_W;
  return 0.5 * Jm * t.omega_W * t.omega_W + 0.5 * JL * t.omega_wheel * t.omega_wheel +
         0.5 * c.drivetrain_k_Nm_per_rad * t.shaft_twist * t.shaft_twist;
}

double momentum(const RigConfig& c, const RigTruth& t) {
  return c.drivetrain_motor_share * c.J_W * t.omega_W + (1 - c.drivetrain_motor_share) * c.J_W * t.omega_wheel;
}

// A 10 N*m torque step on the motor for 2 ms (no torque lag) twists the shaft; then the drive
// is off and the two masses swing freely for `seconds`, stepped in periods of dt.
Oscillation free_oscillation(RigConfig c, double seconds, double dt = 1e-3) {
  c.beta_W = 0;
  c.torque_lag_s = 0;
  RollerRig rig(c);
  rig.set_normal_force(0.0);
  rig.set_rolling(30.0);
  RigInputs kick;
  kick.wheel_enabled = true;
  kick.wheel_torque_cmd_Nm = 10.0;
  rig.step(kick, 2e-3);
  Oscillation o;
  RigTruth t = rig.truth();
  o.E0 = energy(c, t);
  o.L0 = momentum(c, t);
  double last = t.shaft_twist, first_cross = -1, last_cross = -1;
  int crossings = 0;
  const int n = static_cast<int>(std::lround(seconds / dt));
  for (int k = 1; k <= n; ++k) {
    const double dw0 = t.omega_W - t.omega_wheel;
    rig.step(RigInputs{}, dt);
    t = rig.truth();
    const double dw1 = t.omega_W - t.omega_wheel;
    o.dissipated += c.drivetrain_c_Nms_per_rad * 0.5 * (dw0 * dw0 + dw1 * dw1) * dt;  // trapezoidal
    o.twist_amp = std::max(o.twist_amp, std::abs(t.shaft_twist));
    if ((last < 0) != (t.shaft_twist < 0)) {
      // Linear interpolation of the crossing inside the period.
      const double tc = (k - 1) * dt + dt * last / (last - t.shaft_twist);
      if (first_cross < 0) first_cross = tc;
      last_cross = tc;
      ++crossings;
    }
    last = t.shaft_twist;
  }
  o.E1 = energy(c, t);
  o.L1 = momentum(c, t);
  // The centre of mass rolls on with L / J_W; the rest is the swing (exact when L is constant).
  o.S0 = o.E0 - o.L0 * o.L0 / (2 * c.J_W);
  o.S1 = o.E1 - o.L0 * o.L0 / (2 * c.J_W);
  o.period = crossings > 1 ? 2 * (last_cross - first_cross) / (crossings - 1) : 0;
  return o;
}

TEST(DriveTrain, SwingsAtTheTwoMassNaturalFrequency) {
  // Undamped two-mass oscillator: w_n = sqrt(k (1/J_m + 1/J_L)) = sqrt(2000 * 2000) = 2000 rad/s
  // with the defaults (J_m = J_L = 0.001), period 2 pi / 2000 = 3.1416 ms. Sampled at 20 us the
  // crossing interpolation is good to far better than the 0.5 % asked here.
  RigConfig c = compliant();
  c.drivetrain_c_Nms_per_rad = 0;
  const Oscillation o = free_oscillation(c, 0.05, 20e-6);
  EXPECT_GT(o.twist_amp, 1e-3) << "the kick must excite the shaft";
  EXPECT_NEAR(o.period, 2 * kPi / 2000.0, 0.005 * 2 * kPi / 2000.0);
}

TEST(DriveTrain, WithoutDampingMomentumIsExactAndEnergyIsConservedWithinTheIntegratorsLoss) {
  // No external torque: L = J_m w_m + J_L w_L is a linear invariant, which a Rosenbrock method
  // with the exact Jacobian keeps to rounding. E = J_m w_m^2/2 + J_L w_L^2/2 + k phi^2/2 is
  // constant in the model, so is the swing's share S = E - L^2/(2 J_W). ROS2 loses
  // 1 - |R(i y)|^2 = 8.5 y^4 of it per step (y = w_n h, from its stability function
  // R(z) = (1 + (1 - 2 gamma) z + (gamma^2 - 2 gamma + 1/2) z^2) / (1 - gamma z)^2); the default
  // tolerance resolves the swing to y ~ 0.03-0.05 (~150 steps per 3.14 ms period), i.e. at
  // most ~0.5 % of S per period (measured: 5.8 % over 32 periods). Asked: S within 10 % after
  // 0.1 s, E within 0.2 %.
  RigConfig c = compliant();
  c.drivetrain_c_Nms_per_rad = 0;
  const Oscillation o = free_oscillation(c, 0.1);
  EXPECT_GT(o.twist_amp, 1e-3);
  EXPECT_NEAR(o.L1, o.L0, 1e-10 * std::abs(o.L0));
  EXPECT_GT(o.S0, 1e-3) << "the swing must hold energy";
  EXPECT_NEAR(o.S1, o.S0, 0.10 * o.S0);
  EXPECT_NEAR(o.E1, o.E0, 0.002 * o.E0);
  std::printf("E0 %.6f J, swing %.3e -> %.3e J (%.2f %% lost)\n", o.E0, o.S0, o.S1,
              100 * (o.S0 - o.S1) / o.S0);
}

TEST(DriveTrain, HalvingTheToleranceShrinksTheEnergyLossAsTheMethodsOrderPredicts) {
  // Loss per unit time ~ y^4 / h with y^2 ~ tol (the embedded first-order error): ~ tol^1.5,
  // so halving the tolerance must divide it by about 2.8; asked: by more than 2.
  RigConfig c = compliant();
  c.drivetrain_c_Nms_per_rad = 0;
  const double tol = c.integration_tol_mps;
  const Oscillation a = free_oscillation(c, 0.1);
  c.integration_tol_mps = tol / 2;
  const Oscillation b = free_oscillation(c, 0.1);
  const double la = a.S0 - a.S1, lb = b.S0 - b.S1;
  EXPECT_GT(la, 0.0);
  EXPECT_GT(lb, 0.0);
  EXPECT_LT(lb, la / 2) << "loss " << la << " J at tol, " << lb << " J at tol/2";
}

TEST(DriveTrain, TheFixedSchemesSwingDecaysAtItsPredictedRateWhichHalvesWithTheSubstep) {
  // Linearly implicit Euler multiplies the swing's energy by 1 / (1 + y^2) per step
  // (y = w_n h): it decays at ln(1 + y^2) / h ~ w_n^2 h = 40 /s at 10 us (w_n = 2000 rad/s),
  // 20 /s at 5 us: first order in h. Asked: each rate within 5 % of that.
  RigConfig c = compliant(0.0);
  c.drivetrain_c_Nms_per_rad = 0;
  for (const double h : {10e-6, 5e-6}) {
    c.substep_s = h;
    const Oscillation o = free_oscillation(c, 0.02);
    const double y = 2000.0 * h, predicted = std::log(1 + y * y) / h;
    EXPECT_NEAR(std::log(o.S0 / o.S1) / 0.02, predicted, 0.05 * predicted) << "h " << h;
    EXPECT_NEAR(o.L1, o.L0, 1e-10 * std::abs(o.L0));
  }
}

TEST(DriveTrain, DampedEnergyLossEqualsTheDissipatedPower) {
  // dE/dt = -c (w_m - w_L)^2: over 20 ms (ζ = 0.025: the swing loses ~95 % of its energy) the
  // energy lost equals the integral of c (w_m - w_L)^2, sampled every 10 us, within 2 % of it.
  const RigConfig c = compliant();
  const Oscillation o = free_oscillation(c, 0.02, 10e-6);
  EXPECT_GT(o.dissipated, 1e-3);
  EXPECT_NEAR(o.E0 - o.E1, o.dissipated, 0.02 * o.dissipated);
}

// ---- the paper's slip scenario with the compliant drive train ------------------------------

struct SlipRun {
  std::vector<double> v_slip, mu;
};

// As rig_test's run_slip_scenario: F_N = 450 N, roller at 60 rpm, wheel torque ramped at
// 5 N*m/s until it passes the dry peak (1.8 s), cut at 1.95 s, rolls on to 3 s.
SlipRun slip_run(const RigConfig& c) {
  RollerRig rig(c);
  rig.set_normal_force(450.0);
  rig.set_rolling(60.0);
  RigInputs in;
  in.roller_enabled = in.wheel_enabled = true;
  in.roller_speed_rpm = 60.0;
  SlipRun r;
  for (int k = 0; k < 3000; ++k) {
    in.wheel_torque_cmd_Nm = k * 1e-3 < 1.95 ? 5.0 * k * 1e-3 : 0.0;
    rig.step(in, 1e-3);
    const RigTruth t = rig.truth();
    r.v_slip.push_back(t.v_slip);
    r.mu.push_back(t.mu);
  }
  return r;
}

struct Diff {
  double max_dv = 0, max_dv_adhering = 0, mean_dmu = 0, max_slip = 0;
};

Diff diff(const SlipRun& a, const SlipRun& b) {
  Diff d;
  double sa = 0, sb = 0;
  for (std::size_t k = 0; k < a.v_slip.size(); ++k) {
    const double dv = std::abs(a.v_slip[k] - b.v_slip[k]);
    d.max_dv = std::max(d.max_dv, dv);
    if (k < 1750) d.max_dv_adhering = std::max(d.max_dv_adhering, dv);
    d.max_slip = std::max(d.max_slip, a.v_slip[k]);
    sa += a.mu[k];
    sb += b.mu[k];
  }
  d.mean_dmu = std::abs(sa - sb) / a.mu.size();
  return d;
}

// Tolerances as rig_test's Convergence tests: 0.01 m/s over the run (4 % of the peak slip),
// 1e-4 m/s while adhering, 0.002 in mean mu.
void expect_close(const Diff& d, const char* what) {
  EXPECT_GT(d.max_slip, 1.0) << what << ": the scenario must slip past the peak";
  EXPECT_LT(d.max_dv, 0.01) << what;
  EXPECT_LT(d.max_dv_adhering, 1e-4) << what;
  EXPECT_LT(d.mean_dmu, 0.002) << what;
  std::printf("%s: max dv %.2e, adhering %.2e, mean dmu %.2e\n", what, d.max_dv, d.max_dv_adhering,
              d.mean_dmu);
}

TEST(DriveTrain, HalvingTheAdaptiveToleranceChangesTheSlipRunByLessThanTheTolerance) {
  const double tol = RigConfig{}.integration_tol_mps;
  expect_close(diff(slip_run(compliant(tol)), slip_run(compliant(tol / 2))), "tol vs tol/2");
}

TEST(DriveTrain, TheAdaptiveSchemeStaysWithinTheToleranceOfTheFixedSchemeAtTwoMicroseconds) {
  RigConfig ref = compliant(0.0);
  ref.substep_s = 2e-6;
  expect_close(diff(slip_run(compliant()), slip_run(ref)), "adaptive vs fixed 2 us");
}

TEST(DriveTrain, HalvingTheFixedSubstepChangesTheSlipRunByLessThanTheTolerance) {
  RigConfig a = compliant(0.0), b = compliant(0.0);
  a.substep_s = 10e-6;
  b.substep_s = 5e-6;
  expect_close(diff(slip_run(a), slip_run(b)), "fixed 10 us vs 5 us");
}

TEST(DriveTrain, AVeryStiffShaftIntegratesStablyAndApproachesTheRigidRig) {
  // k at the schema's maximum, 1e6 N*m/rad: w_n = 44,700 rad/s (7.1 kHz), a time scale of 22 us
  // against 1 ms periods. L-stability must keep it finite and the slip run must be the rigid
  // one within the convergence tolerances (static twist under 9 N*m is 9 us of a radian).
  RigConfig stiff = compliant();
  stiff.drivetrain_k_Nm_per_rad = 1e6;
  stiff.drivetrain_c_Nms_per_rad = 0.05 * std::sqrt(1e6 / 2000.0);  // the same damping ratio
  expect_close(diff(slip_run(stiff), slip_run(RigConfig{})), "k = 1e6 vs rigid");
}

TEST(DriveTrain, UnderASteadyLoadTheShaftTwistsByTheTransmittedTorqueOverItsStiffness) {
  // Steady adhesion at T_W = 5 N*m, F_N = 450 N, roller at 60 rpm: no acceleration, so the shaft
  // carries T_W - beta_W w_m and k phi = 5 - 0.001 w_m (phi ~ 2.5 mrad); the wheel then carries
  // it into the contact: mu = k phi Rg_W / (F_N r_W), as the rigid rig's test has it.
  RigConfig c = compliant();
  RollerRig rig(c);
  rig.set_normal_force(450.0);
  rig.set_rolling(60.0);
  RigInputs in;
  in.roller_enabled = in.wheel_enabled = true;
  in.roller_speed_rpm = 60.0;
  in.wheel_torque_cmd_Nm = 5.0;
  for (int k = 0; k < 2000; ++k) rig.step(in, 1e-3);
  const RigTruth t = rig.truth();
  const double shaft = 5.0 - c.beta_W * t.omega_W;
  EXPECT_NEAR(c.drivetrain_k_Nm_per_rad * t.shaft_twist, shaft, 0.002 * shaft);
  EXPECT_NEAR(t.shaft_torque, shaft, 0.002 * shaft);
  EXPECT_NEAR(t.mu, shaft * 3.75 / (450.0 * 0.125), 1e-3);
  EXPECT_NEAR(t.omega_wheel, t.omega_W, 1e-3) << "both masses turn together in steady state";
}

// ---- the switch ------------------------------------------------------------------------------

TEST(DriveTrain, OffIgnoresEveryComplianceParameterBitForBit) {
  // drivetrain_compliant = 0 takes the rigid code path untouched: the other drivetrain_*
  // values must not change a single bit of truth or sensors.
  RigConfig odd;
  odd.drivetrain_motor_share = 0.1;
  odd.drivetrain_k_Nm_per_rad = 3.0;
  odd.drivetrain_c_Nms_per_rad = 7.0;
  for (const double tol : {RigConfig{}.integration_tol_mps, 0.0}) {
    RigConfig a, b = odd;
    a.integration_tol_mps = b.integration_tol_mps = tol;
    RollerRig ra(a, 3), rb(b, 3);
    for (RollerRig* r : {&ra, &rb}) {
      r->set_normal_force(450.0);
      r->set_rolling(60.0);
    }
    RigInputs in;
    in.roller_enabled = in.wheel_enabled = true;
    in.roller_speed_rpm = 60.0;
    for (int k = 0; k < 2500; ++k) {
      in.wheel_torque_cmd_Nm = 5.0 * k * 1e-3;
      in.spray_on = k > 1500;
      ra.step(in, 1e-3);
      rb.step(in, 1e-3);
      const RigSensors sa = ra.sample(1e-3), sb = rb.sample(1e-3);
      const RigTruth ta = ra.truth(), tb = rb.truth();
      ASSERT_EQ(ta.v_slip, tb.v_slip) << "k " << k;
      ASSERT_EQ(ta.omega_W, tb.omega_W);
      ASSERT_EQ(ta.mu, tb.mu);
      ASSERT_EQ(sa.wheel_counts, sb.wheel_counts);
      ASSERT_EQ(sa.wheel_torque_est_Nm, sb.wheel_torque_est_Nm);
      ASSERT_EQ(ta.omega_wheel, ta.omega_W) << "rigid: the wheel is the motor";
      ASSERT_EQ(ta.shaft_twist, 0.0);
    }
  }
}

TEST(DriveTrain, TheSwitchIsZeroOrOneAndTheParametersAreInTheRigSchema) {
  RigConfig c;
  c.drivetrain_compliant = 0.5;
  try {
    c.validate();
    FAIL() << "accepted drivetrain_compliant = 0.5";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "rig.drivetrain_compliant");
    EXPECT_EQ(std::string(e.what()), "rig.drivetrain_compliant = 0.5 must be 0 (rigid) or 1 (two-mass)");
  }
  c = RigConfig{};
  c.drivetrain_k_Nm_per_rad = 0;
  EXPECT_THROW(c.validate(), ParamError);
  c = RigConfig{};
  c.drivetrain_motor_share = 1.0;  // no wheel inertia left: the model would be singular
  EXPECT_THROW(RollerRig{c}, ParamError);
  for (const char* n : {"drivetrain_compliant", "drivetrain_motor_share", "drivetrain_k_Nm_per_rad",
                        "drivetrain_c_Nms_per_rad"})
    EXPECT_NE(RigConfig::table().find(n), nullptr) << n;
  EXPECT_EQ(RigConfig{}.drivetrain_compliant, 0.0) << "off by default";
}

TEST(DriveTrain, SetRollingStartsBothMassesTogetherWithAnUntwistedShaft) {
  RollerRig rig(compliant());
  rig.set_rolling(60.0);
  const RigTruth t = rig.truth();
  EXPECT_EQ(t.omega_wheel, t.omega_W);
  EXPECT_EQ(t.shaft_twist, 0.0);
  EXPECT_NEAR(t.v_slip, 0.0, 1e-12);
  rig.reset();
  EXPECT_EQ(rig.truth().omega_wheel, 0.0);
}

}  // namespace
}  // namespace matbench::plant
