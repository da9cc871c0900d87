// step(), sample() and truth() run in the 1 kHz loop: they must not touch the heap. Counting
// replacements of the global operator new make that a test rather than a promise.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>

#include "plant/rig.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace matbench::plant {
namespace {

class NoAlloc : public ::testing::TestWithParam<double> {};  // drivetrain_compliant

TEST_P(NoAlloc, StepSampleAndTruthDoNotAllocate) {
  RigConfig c;
  c.drivetrain_compliant = GetParam();
  RollerRig rig(c);
  rig.set_dry_curve(AdhesionCurve(TableParams{{{0.1, 0.5}, {0.25, 0.6}, {1.0, 0.45}}}));
  rig.set_wet_curve(AdhesionCurve(profiles::polach_wet()));
  rig.set_normal_force(450.0);
  rig.set_rolling(60.0);
  RigInputs in;
  in.roller_enabled = true;
  in.roller_speed_rpm = 60.0;
  in.wheel_enabled = true;
  double sink = 0;
  const long before = g_allocations.load();
  for (int k = 0; k < 5000; ++k) {
    in.wheel_torque_cmd_Nm = k < 2500 ? 0.004 * k : 0.0;  // slips past the peak, re-adheres
    in.spray_on = k > 1000;
    rig.step(in, 1e-3);
    sink += rig.sample(1e-3).wheel_speed_rad_s + rig.truth().mu_peak;
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(std::isfinite(sink));
  // The counter is live: building a table curve does allocate.
  const long at_build = g_allocations.load();
  const AdhesionCurve table(TableParams{{{0.1, 0.5}, {1.0, 0.45}}});
  EXPECT_GT(g_allocations.load() - at_build, 0);
}

INSTANTIATE_TEST_SUITE_P(RollerRig, NoAlloc, ::testing::Values(0.0, 1.0),
                         [](const auto& i) { return i.param == 0.0 ? "Rigid" : "TwoMass"; });

}  // namespace
}  // namespace matbench::plant
