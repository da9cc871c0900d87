// The runner's pieces that the control loop touches every period: the latency histogram, the
// bounded SPSC ring, and the Run under measured (jittered, late) periods.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <thread>

#include "server/core/run.h"
#include "server/core/sim_rig.h"
#include "server/runtime/latency_histogram.h"
#include "server/runtime/spsc_ring.h"

using namespace matbench;

TEST(LatencyHistogram, PercentilesAreTheUpperEdgesOfTheBucketsHoldingThem) {
  runtime::LatencyHistogram h;
  // 98 samples at 10.5 us, one at 300.2 us, one at 20 ms (overflow): p50 -> bucket [10, 11) us,
  // p99 (the 99th of 100) -> bucket [300, 301) us, max exact.
  for (int i = 0; i < 98; ++i) h.add(10'500);
  h.add(300'200);
  h.add(20'000'000);
  const auto s = h.snapshot();
  EXPECT_EQ(s.count, 100u);
  EXPECT_DOUBLE_EQ(s.p50_us, 11.0);
  EXPECT_DOUBLE_EQ(s.p99_us, 301.0);
  EXPECT_DOUBLE_EQ(s.max_us, 20'000.0);
  h.reset();
  EXPECT_EQ(h.snapshot().count, 0u);
}

TEST(LatencyHistogram, NegativeLatenciesCountAsZeroAndPercentilesNeverExceedTheMaximum) {
  runtime::LatencyHistogram h;
  h.add(-5000);  // an early wake-up: counted in bucket [0, 1) us
  EXPECT_EQ(h.snapshot().count, 1u);
  EXPECT_DOUBLE_EQ(h.snapshot().p50_us, 0.0) << "capped by the exact maximum, 0";
  h.add(400);  // 0.4 us: the bucket edge 1 us is capped to the max 0.4 us
  EXPECT_DOUBLE_EQ(h.snapshot().p99_us, 0.4);
}

TEST(SpscRing, RefusesWhenFullAndKeepsOrderAcrossThreads) {
  runtime::SpscRing<int> ring(5);  // rounded up to 8
  EXPECT_EQ(ring.capacity(), 8u);
  for (int i = 0; i < 8; ++i) EXPECT_TRUE(ring.push(i));
  EXPECT_FALSE(ring.push(99)) << "full: nothing written";
  int out[8];
  ASSERT_EQ(ring.pop(out, 8), 8u);
  for (int i = 0; i < 8; ++i) EXPECT_EQ(out[i], i);

  constexpr int kN = 200000;
  runtime::SpscRing<int> r2(64);
  std::thread producer([&] {
    for (int i = 0; i < kN;)
      if (r2.push(i)) ++i;
  });
  int expect = 0, buf[16];
  while (expect < kN) {
    const std::size_t n = r2.pop(buf, 16);
    for (std::size_t k = 0; k < n; ++k) ASSERT_EQ(buf[k], expect++);
  }
  producer.join();
}

TEST(RunUnderMeasuredPeriods, JitterAndLateCyclesDoNotDestabiliseConstantSlip) {
  // The real-time runner passes the measured period, clamped to [0.5, 2] x nominal. Feed the
  // run such periods (uniform 0.7..1.3 ms, and every 500th cycle 2 ms late) and check it still
  // holds 1.0 m/s and mu(1.0) of the dry curve as with exact periods (test ConstantSlipEndToEnd).
  core::RunConfig cfg;
  cfg.sequence = core::builtin_sequence("paper-dry-wet");
  core::SimRig rig(cfg.rig, cfg.seed);
  core::Run run(cfg, rig);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> jitter(0.7e-3, 1.3e-3);
  double max_slip_after_settling = 0;
  for (std::size_t k = 0; k < 200000 && !run.finished(); ++k) {
    const double dt = k % 500 == 0 ? 2e-3 : jitter(rng);
    const core::Sample& s = run.step(dt);
    if (s.t > 10 && s.t < 60) max_slip_after_settling = std::max(max_slip_after_settling, std::abs(s.v_slip - 1.0));
  }
  ASSERT_EQ(run.state(), core::RunState::completed) << core::alarm_name(run.alarm());
  const auto m = run.metrics();
  EXPECT_NEAR(m.at(0).slip_mean, 1.0, 0.05);
  EXPECT_NEAR(m.at(0).mu_true, 0.50, 0.02);
  EXPECT_NEAR(m.at(1).mu_true, 0.15, 0.02);
  EXPECT_LT(max_slip_after_settling, 0.2);
}
