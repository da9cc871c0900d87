// The slip-velocity control block: PI with the dynamic limiter, Min selector, detection latch,
// disturbance observer. Expected values derived by hand in the comments.
#include <gtest/gtest.h>

#include <cmath>

#include "control/disturbance_observer.h"
#include "control/filters.h"
#include "control/slip_controller.h"
#include "control/strategies/constant.h"

using namespace matbench;
using namespace matbench::control;

namespace {
std::unique_ptr<Strategy> constant(double v = 1.0) {
  ConstantSlip::Config c;
  c.v_slip_ref = v;
  return std::make_unique<ConstantSlip>(c);
}
// motor rad/s for a surface speed v [m/s] on the wheel (r 0.125, Rg 3.75) and roller (0.25, 7.3846)
double wheel_omega(double v) { return v * 3.75 / 0.125; }
double roller_omega(double v) { return v * (192.0 / 26.0) / 0.25; }
}  // namespace

TEST(SlipController, PassesTheOperatorTorqueThroughWhileNoSlipIsDetected) {
  SlipController sc({}, constant());
  SlipControlInput in;
  in.torque_ref = 7.0;
  in.wheel_speed_rad_s = wheel_omega(1.60);  // 0.03 m/s of creep: below the 0.10 threshold
  in.roller_speed_rad_s = roller_omega(1.57);
  for (int k = 0; k < 1000; ++k) {
    const auto out = sc.step(in);
    EXPECT_FALSE(out.active);
    EXPECT_DOUBLE_EQ(out.torque_cmd, 7.0);
  }
}

TEST(SlipController, IntegratorDoesNotWindUpWhileInactiveSoTheTorqueDropsAtOnceWhenSlipExceedsTheReference) {
  SlipControlConfig cfg;  // kp = 8 N*m/(m/s), ki = 200 N*m/m
  SlipController sc(cfg, constant(1.0));
  SlipControlInput in;
  in.torque_ref = 10.0;
  in.roller_speed_rad_s = roller_omega(1.571);
  in.wheel_speed_rad_s = wheel_omega(1.571 + 0.02);
  for (int k = 0; k < 5000; ++k) sc.step(in);  // 5 s below the reference: a plain PI would wind up
  // Now the wheel slips 1.5 m/s: error e = 1.0 - 1.5 = -0.5 m/s. The integrator rests at the limit
  // minus the last proportional part, so the output falls at once by about kp*0.5 = 4 N*m or more.
  in.wheel_speed_rad_s = wheel_omega(1.571 + 1.5);
  const auto out = sc.step(in);
  EXPECT_TRUE(out.active);
  EXPECT_LT(out.torque_cmd, 10.0 - 0.9 * cfg.kp * 0.5);
  EXPECT_GE(out.torque_cmd, 0.0);
}

TEST(SlipController, MinSelectorNeverExceedsTheOperatorReferenceNorGoesBelowZero) {
  SlipController sc({}, constant(1.0));
  SlipControlInput in;
  in.torque_ref = 6.0;
  in.roller_speed_rad_s = roller_omega(1.571);
  for (double slip : {0.0, 0.5, 2.0, 0.2, 3.0, -0.5}) {
    in.wheel_speed_rad_s = wheel_omega(1.571 + slip);
    for (int k = 0; k < 200; ++k) {
      const auto out = sc.step(in);
      EXPECT_LE(out.torque_cmd, 6.0 + 1e-12);
      EXPECT_GE(out.torque_cmd, 0.0);
    }
  }
}

TEST(SlipController, ReleasesOnlyWhenTheTorqueReferenceIsZeroAndTheWheelHasReadhered) {
  SlipController sc({}, constant(1.0));
  SlipControlInput in;
  in.torque_ref = 5.0;
  in.roller_speed_rad_s = roller_omega(1.571);
  in.wheel_speed_rad_s = wheel_omega(1.571 + 0.5);
  EXPECT_TRUE(sc.step(in).active);
  in.wheel_speed_rad_s = wheel_omega(1.571 + 0.01);
  EXPECT_TRUE(sc.step(in).active) << "latched while the operator still asks for torque";
  in.torque_ref = 0.0;
  EXPECT_FALSE(sc.step(in).active);
}

TEST(SlipController, RejectsOutOfRangeGainsNamingTheField) {
  SlipControlConfig cfg;
  try {
    cfg.set("kp", -1.0);
    FAIL() << "expected ParamError";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "kp");
    EXPECT_NE(std::string(e.what()).find("below the minimum 0"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(cfg.set("no_such_parameter", 1.0));
}

TEST(DisturbanceObserver, RecoversTheLoadTorqueAndMuOfAConstantlyAcceleratingWheel) {
  // omega = a t, T_e = 5 N*m. Filtered derivative settles to J a; load = T_e - beta w - J a.
  DisturbanceObserverConfig cfg;
  cfg.normal_force_N = 450;
  DisturbanceObserver dob(cfg);
  const double a = 10.0, dt = 1e-3;
  DisturbanceObserverOutput out;
  for (int k = 0; k <= 1000; ++k) out = dob.step(a * k * dt, 5.0, dt);
  const double w = a * 1.0;
  const double expected = 5.0 - cfg.beta_m * w - cfg.J_m * a;  // 4.97 N*m
  EXPECT_NEAR(out.load_torque_Nm, expected, 1e-3);
  EXPECT_NEAR(out.mu_hat, expected * 3.75 / (450 * 0.125), 1e-4);  // eq. 15
}

TEST(LowPass, StepResponseReaches63PercentAfterOneTimeConstant) {
  LowPass f(0.1);
  f.step(0.0, 1e-3);
  double y = 0;
  for (int k = 0; k < 100; ++k) y = f.step(1.0, 1e-3);
  EXPECT_NEAR(y, 1.0 - std::exp(-1.0), 1e-9);
}

namespace {
// Runs the block with constant slip 1.0 m/s at T* (sign = direction): 0.5 s at slip 0.9 (below
// the reference: the integrator settles at its clamp), then the slip ramps away at a [m/s^2]
// for 40 ms (crossing the reference after 10 ms). Returns the last PI output.
double pi_after_slip_ramp(double accel_fb, double t_ref, double a) {
  SlipControlConfig cfg;
  cfg.accel_fb = accel_fb;
  cfg.accel_band_rel = 0.02;  // dead band 0.02 |T*|
  SlipController sc(cfg, constant(1.0));
  const double sg = t_ref > 0 ? 1.0 : -1.0, v_r = 1.571;
  SlipControlInput in;
  in.torque_ref = t_ref;
  in.roller_speed_rad_s = roller_omega(v_r);
  in.wheel_speed_rad_s = wheel_omega(v_r + sg * 0.9);
  for (int k = 0; k < 500; ++k) sc.step(in);
  SlipControlOutput out;
  for (int k = 1; k <= 40; ++k) {
    in.wheel_speed_rad_s = wheel_omega(v_r + sg * (0.9 + a * k * 1e-3));
    out = sc.step(in);
  }
  return out.torque_pi;
}
}  // namespace

TEST(SlipController, GivesUpTheTorqueThatAcceleratesTheWheelAwayBeyondTheDeadBand) {
  // Slip ramping at a = 10 m/s^2, 40 ms = 8 tau after the ramp began: the filtered difference
  // (v - v_f)/tau has settled at a dt (1 - alpha)/(alpha tau), alpha = 1 - exp(-dt/tau) =
  // 0.18127 (tau 5 ms, dt 1 ms), i.e. 0.90333 a = 9.0333 m/s^2. The accelerating torque is
  // J_m a_slip / k_W = 0.002 * 9.0333 * 30 = 0.5420 N*m, the dead band 0.02 * 10 = 0.2 N*m, so
  // with accel_fb = 0.8 the PI gives up 0.8 * 0.3420 = 0.2736 N*m more than without; the P and I parts
  // are the same in both (the feedback stays outside the integrator's clamp), and neither output
  // touches its limits [0, 10] (P = 8 * -0.3 and I settled at 9.2 less ~1.2 over the ramp).
  const double with = pi_after_slip_ramp(0.8, 10.0, 10.0), without = pi_after_slip_ramp(0.0, 10.0, 10.0);
  ASSERT_GT(with, 0.5);
  ASSERT_LT(without, 9.5);
  EXPECT_NEAR(without - with, 0.2736, 0.002);
}

TEST(SlipController, SlipAccelerationFeedbackMirrorsForBrakingAndIsOffBelowTheBand) {
  // Braking (T* = -10, slip running away negative): the same 0.2736 N*m, given back toward zero.
  EXPECT_NEAR(pi_after_slip_ramp(0.8, -10.0, 10.0) - pi_after_slip_ramp(0.0, -10.0, 10.0), 0.2736, 0.002);
  // a = 3 m/s^2: 0.002 * 0.90333 * 3 * 30 = 0.1626 N*m < 0.2 N*m band: no feedback at all.
  EXPECT_DOUBLE_EQ(pi_after_slip_ramp(0.8, 10.0, 3.0), pi_after_slip_ramp(0.0, 10.0, 3.0));
  // Slip falling back toward the reference (a < 0): the feedback never adds torque.
  EXPECT_DOUBLE_EQ(pi_after_slip_ramp(0.8, 10.0, -10.0), pi_after_slip_ramp(0.0, 10.0, -10.0));
}

TEST(SlipController, RejectsAnOutOfRangeSlipAccelerationFeedbackNamingTheField) {
  SlipControlConfig cfg;
  try {
    cfg.set("accel_fb", 1.0);  // max 0.95: a gain of 1 on the delayed acceleration loop limit-cycles
    FAIL() << "accel_fb = 1 accepted";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("accel_fb"), std::string::npos) << e.what();
  }
}
