// The runner's pieces that the control loop touches every period: the latency histogram, the
// bounded SPSC ring, the Run under measured (jittered, late) periods, a 5 ms hiccup of the
// machine (the plant and the real loop), and the real-time setup (affinity, config limits).
#include <gtest/gtest.h>

#include <sched.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <random>
#include <thread>
#include <vector>

#include "db/run_store.h"
#include "server/core/run.h"
#include "server/core/sim_rig.h"
#include "server/runtime/latency_histogram.h"
#include "server/runtime/realtime.h"
#include "server/runtime/runner.h"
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

namespace {

//! The simulated rig seen through a wall clock: each sync() lets `elapsed_s` of rig time pass
//! (in 1 ms syncs, as the drives would see it), whatever period the controller believes, so a
//! stalled loop leaves the plant running on the held command. `stall_at` > 0: that sync call
//! also sleeps `stall_s` of real time (the loop thread stalls, a hiccup of the machine).
class WallClockRig : public core::Rig {
 public:
  WallClockRig(const plant::RigConfig& cfg, std::uint64_t seed) : inner_(cfg, seed) {}
  std::string kind() const override { return "sim"; }
  core::Feedback read() override { return inner_.read(); }
  void write(const core::Command& c) override { inner_.write(c); }
  void sync(double dt) override {
    ++calls;
    const double elapsed = elapsed_s > 0 ? elapsed_s : dt;
    const int n = std::max(1, static_cast<int>(std::lround(elapsed / 1e-3)));
    for (int i = 0; i < n; ++i) inner_.sync(elapsed / n);
    if (stall_at > 0 && calls == stall_at) {
      stall_begin_ns = runtime::mono_ns();
      std::this_thread::sleep_for(std::chrono::duration<double>(stall_s));
      stall_end_ns = runtime::mono_ns();
    }
  }
  void safe_stop() override { inner_.safe_stop(); }
  bool set_adhesion(bool wet, std::shared_ptr<const plant::AdhesionCurve> c) override {
    return inner_.set_adhesion(wet, std::move(c));
  }
  bool set_normal_force(double n) override { return inner_.set_normal_force(n); }
  bool supports_scenarios() const override { return true; }

  double elapsed_s = 0;          //!< [s] rig time per sync (0: the dt given)
  std::uint64_t calls = 0;
  std::uint64_t stall_at = 0;    //!< the sync call that stalls (0: none)
  double stall_s = 5e-3;         //!< [s] how long it stalls
  std::atomic<std::int64_t> stall_begin_ns{0}, stall_end_ns{0};

 private:
  core::SimRig inner_;
};

}  // namespace

TEST(MeasuredPeriod, IsClampedToHalfAndTwiceTheNominalPeriod) {
  EXPECT_DOUBLE_EQ(runtime::measured_period(1'000'000, 1e-3), 1e-3);
  EXPECT_DOUBLE_EQ(runtime::measured_period(6'000'000, 1e-3), 2e-3) << "a 5 ms hiccup: one 6 ms gap";
  EXPECT_DOUBLE_EQ(runtime::measured_period(100'000, 1e-3), 0.5e-3);
  EXPECT_DOUBLE_EQ(runtime::measured_period(-5, 1e-3), 0.5e-3);
}

TEST(FiveMsHiccup, SlipStaysWithinTheOpenLoopGrowthOfItsDeviationAndRecovers) {
  // A 5 ms hiccup at t = 20 s, slip held at 1.0 m/s on the dry curve: the plant runs 6 ms on the
  // held torque (1 ms period + 5 ms stall), the controller is then handed the clamped period,
  // 2 ms (not the 6 ms, and no catch-up steps). Past the curve's peak the held torque is open-
  // loop unstable: with mu' = dmu/dv_slip < 0, J_W dw/dt = T - mu N r_W/Rg_W gives a deviation
  // growth rate lambda = (r_W/Rg_W)^2 N |mu'| / J_W [1/s] (about 33 1/s here), so over the
  // 6 ms a deviation d0 grows to at most d0 exp(6 ms lambda) (x1.22). Tolerance: that bound on
  // the pre-hiccup deviation plus one slip quantum of the speed estimate, 2 pi / (4 ppr) /
  // (window x period) x r_W/Rg_W (0.0105 m/s). Then the controller must bring the slip back
  // into its pre-hiccup band within 0.5 s, and the run must complete without an alarm.
  core::RunConfig cfg;
  cfg.sequence = core::builtin_sequence("paper-dry-wet");
  WallClockRig rig(cfg.rig, cfg.seed);
  core::Run run(cfg, rig);
  const double rg = cfg.rig.r_W / cfg.rig.Rg_W;  // [m] slip speed per motor rad/s
  const double N = cfg.sequence.normal_force_N;
  const plant::AdhesionCurve dry(cfg.sequence.dry);
  const double mu_slope = dry.mu_and_slope(1.0).second;
  ASSERT_LT(mu_slope, 0) << "1 m/s is past the dry curve's peak: the held torque is open-loop unstable";
  const double lambda = rg * rg * N * std::abs(mu_slope) / cfg.rig.J_W;
  const double quantum = 2 * M_PI / (4 * cfg.rig.encoder_ppr) / (cfg.rig.speed_window * cfg.period_s) * rg;
  double before = 0, after_gap = 0, after_recovery = 0;
  double t_hiccup = -1, dt_after = 0, t_prev = 0;
  int steps_after = 0;
  bool stalled = false, handed = false;
  while (!run.finished() && run.t() < 80) {
    double dt = 1e-3;
    rig.elapsed_s = 1e-3;
    if (stalled && !handed) {
      dt = runtime::measured_period(6'000'000, cfg.period_s);  // what the runner hands over
      handed = true;
    } else if (!stalled && run.t() >= 20.0) {
      rig.elapsed_s = 6e-3;  // this period's command is held 5 ms longer
      stalled = true;
      t_hiccup = run.t();
    }
    const core::Sample& s = run.step(dt);
    // The run's clock over the ten steps after the hiccup: nine 1 ms periods and the one 2 ms.
    if (t_hiccup > 0 && ++steps_after <= 10) dt_after += s.t - t_prev;
    t_prev = s.t;
    const double dev = std::abs(s.v_slip - 1.0);
    if (s.t > 18 && s.t < 20) before = std::max(before, dev);
    if (t_hiccup > 0 && s.t > t_hiccup && s.t < t_hiccup + 0.05) after_gap = std::max(after_gap, dev);
    if (t_hiccup > 0 && s.t > t_hiccup + 0.5 && s.t < t_hiccup + 2.5) after_recovery = std::max(after_recovery, dev);
  }
  ASSERT_EQ(run.state(), core::RunState::completed) << core::alarm_name(run.alarm());
  EXPECT_NEAR(dt_after, 11e-3, 1e-9) << "one clamped 2 ms period after the hiccup, no catch-up steps";
  const double bound = before * std::exp(lambda * 6e-3) + quantum;
  std::printf("hiccup: |v_slip - 1| before %.4f, in the 50 ms after %.4f (bound %.4f, lambda %.1f 1/s), "
              "0.5-2.5 s after %.4f m/s\n", before, after_gap, bound, lambda, after_recovery);
  EXPECT_LE(after_gap, bound) << "deviation before " << before << " m/s, lambda " << lambda << " 1/s";
  EXPECT_LE(after_recovery, before + quantum) << "back in the pre-hiccup band 0.5 s later";
  const auto m = run.metrics();
  EXPECT_NEAR(m.at(0).slip_mean, 1.0, 0.05);
  EXPECT_NEAR(m.at(0).mu_true, 0.50, 0.02);
}

namespace {

//! Collects the published samples and tells when a run has ended.
struct Collector : runtime::LiveListener {
  std::mutex m;
  std::vector<runtime::LiveSample> samples;
  std::atomic<bool> ended{false};
  void on_samples(std::span<const runtime::LiveSample> b) override {
    std::lock_guard lk(m);
    samples.insert(samples.end(), b.begin(), b.end());
  }
  void on_event(const nlohmann::json& e) override {
    if (e.value("event", "") == "run_end") ended = true;
  }
  void on_tick(std::int64_t) override {}
};

}  // namespace

TEST(FiveMsHiccup, TheRealtimeLoopSkipsTheMissedDeadlinesCountsThemPerRunAndDoesNotBurst) {
  // The real loop (realtime pace, its own thread) with the rig's sync call 2500 (2.5 s, past
  // arming) sleeping 5 ms. The cycle then ends >= 5 ms after its wake-up W, i.e. >= 4 ms after
  // the next deadline W + 1 ms: overruns >= 1 and missed = floor(>= 4 ms / 1 ms) + 1 >= 5. The
  // loop must skip those deadlines: after the stall ends, no more wake-ups than deadlines (at
  // most 21 samples in 20 ms), and the next step's period is the clamped 2 ms.
  db::RunStore store(":memory:");
  WallClockRig* rig = nullptr;
  runtime::RunnerOptions opts;
  opts.realtime.pin_cpu = false;  // the test shares the machine; pinning has its own test
  runtime::Runner runner(
      store,
      [&](const plant::RigConfig& c, std::uint64_t seed) {
        auto r = std::make_unique<WallClockRig>(c, seed);
        r->stall_at = 2500;
        rig = r.get();
        return r;
      },
      opts);
  Collector col;
  runner.set_listener(&col);
  runner.start();
  core::RunConfig cfg;
  cfg.sequence = core::builtin_sequence("paper-dry-wet");
  db::RunRecord rec;
  rec.strategy = cfg.strategy;
  rec.pace = "realtime";
  const std::int64_t id = store.create_run(rec);
  ASSERT_TRUE(runner.try_claim());
  runner.submit(id, cfg, runtime::Pace::realtime);
  for (int i = 0; i < 200 && (rig == nullptr || rig->calls < 3500); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const nlohmann::json st = runner.status_json();
  ASSERT_TRUE(runner.abort(id));
  for (int i = 0; i < 400 && !col.ended; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(25));
  ASSERT_TRUE(col.ended.load());
  runner.shutdown();
  ASSERT_NE(rig, nullptr);
  ASSERT_GT(rig->stall_end_ns.load(), 0) << "the stall happened";

  // /status of the run in progress carries its own counts.
  ASSERT_TRUE(st["run"].is_object());
  EXPECT_GE(st["run"]["missed_periods"].get<std::uint64_t>(), 5u);
  EXPECT_GE(st["run"]["overruns"].get<std::uint64_t>(), 1u);
  EXPECT_EQ(st["loop"]["run"], id);

  nlohmann::json timing;
  for (const auto& e : store.events(id))
    if (e["type"] == "timing") timing = e["data"];
  ASSERT_TRUE(timing.is_object());
  EXPECT_GE(timing["missed_periods"].get<std::uint64_t>(), 5u);
  EXPECT_GE(timing["overruns"].get<std::uint64_t>(), 1u);
  EXPECT_EQ(timing["periods"].get<std::uint64_t>(),
            timing["cycles"].get<std::uint64_t>() + timing["missed_periods"].get<std::uint64_t>());
  EXPECT_GE(timing["wake_latency_us"]["max"].get<double>(), 0.0);

  std::lock_guard lk(col.m);
  const std::int64_t t_end = rig->stall_end_ns.load();
  int in_window = 0;
  double dt_after = -1;
  for (std::size_t i = 1; i < col.samples.size(); ++i) {
    const auto& a = col.samples[i - 1];
    const auto& b = col.samples[i];
    if (b.pub_ns > t_end && b.pub_ns <= t_end + 20'000'000) ++in_window;
    if (a.pub_ns >= t_end && dt_after < 0 && a.pub_ns < b.pub_ns) dt_after = b.s.t - a.s.t;
  }
  EXPECT_LE(in_window, 21) << "no catch-up burst after the stall";
  EXPECT_GE(in_window, 1);
  EXPECT_GE(dt_after, 0.5e-3 - 1e-9);
  EXPECT_LE(dt_after, 2e-3 + 1e-9);
  EXPECT_EQ(runner.status_json()["loop"]["totals"]["runs"], 1);
}

TEST(Realtime, PinsTheLoopToTheLastAllowedCpuAndMovesTheOtherThreadsOffItOrSaysWhyNot) {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  ASSERT_EQ(sched_getaffinity(0, sizeof allowed, &allowed), 0);
  int last = -1;
  for (int c = 0; c < CPU_SETSIZE; ++c)
    if (CPU_ISSET(c, &allowed)) last = c;
  std::atomic<bool> stop{false};
  std::atomic<int> other_on_last{-1};
  std::atomic<pid_t> other_tid{0};
  std::atomic<int> other_policy{-1};
  std::thread other([&] {  // a normal thread of the process (the HTTP or recorder threads)
    other_tid = static_cast<pid_t>(::syscall(SYS_gettid));
    while (!stop) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  });
  while (other_tid.load() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  runtime::RealtimeReport r;
  std::thread loop([&] {
    runtime::RealtimeConfig cfg;
    r = runtime::enter_realtime(cfg);
    cpu_set_t m;
    CPU_ZERO(&m);
    sched_getaffinity(0, sizeof m, &m);
    if (r.cpu >= 0) {
      EXPECT_EQ(CPU_COUNT(&m), 1);
      EXPECT_TRUE(CPU_ISSET(r.cpu, &m));
      cpu_set_t o;
      CPU_ZERO(&o);
      sched_getaffinity(other_tid.load(), sizeof o, &o);
      other_on_last = CPU_ISSET(r.cpu, &o) ? 1 : 0;
    }
    // Only the loop is raised: the process's other threads keep SCHED_OTHER.
    other_policy = sched_getscheduler(other_tid.load());
    runtime::leave_realtime();
    CPU_ZERO(&m);
    sched_getaffinity(0, sizeof m, &m);
    EXPECT_TRUE(CPU_EQUAL(&m, &allowed)) << "back on every allowed CPU";
  });
  loop.join();
  EXPECT_EQ(other_policy.load(), SCHED_OTHER) << "another thread must not become real-time";
  if (CPU_COUNT(&allowed) >= 2) {
    EXPECT_EQ(r.cpu, last);
    EXPECT_TRUE(r.affinity_note.empty()) << r.affinity_note;
    EXPECT_EQ(other_on_last.load(), 0) << "the other thread was moved off the loop's CPU";
    EXPECT_GE(r.others_moved, 2) << "the test's main thread and `other`";
    cpu_set_t o;
    CPU_ZERO(&o);
    sched_getaffinity(other_tid.load(), sizeof o, &o);
    EXPECT_TRUE(CPU_EQUAL(&o, &allowed)) << "given back after the run";
  } else {
    EXPECT_EQ(r.cpu, -1);
    EXPECT_NE(r.affinity_note.find("one CPU"), std::string::npos) << r.affinity_note;
  }
  stop = true;
  other.join();
}

TEST(Realtime, OneAllowedCpuIsReportedNotPinned) {
  cpu_set_t all, one;
  CPU_ZERO(&all);
  ASSERT_EQ(sched_getaffinity(0, sizeof all, &all), 0);
  int first = 0;
  while (!CPU_ISSET(first, &all)) ++first;
  runtime::RealtimeReport r;
  std::thread t([&] {
    CPU_ZERO(&one);
    CPU_SET(first, &one);
    ASSERT_EQ(sched_setaffinity(0, sizeof one, &one), 0);
    r = runtime::enter_realtime(runtime::RealtimeConfig{});
    runtime::leave_realtime();
  });
  t.join();
  EXPECT_EQ(r.cpu, -1);
  EXPECT_NE(r.affinity_note.find("one CPU allowed"), std::string::npos) << r.affinity_note;
  EXPECT_NE(r.note.find("affinity: one CPU allowed"), std::string::npos) << r.note;
}

TEST(RealtimeConfig, RejectsASpinOutsideItsLimitsNamingTheField) {
  runtime::RealtimeConfig c;
  EXPECT_NO_THROW(c.validate());
  c.spin_us = 501;
  try {
    c.validate();
    FAIL() << "accepted spin_us = 501";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "spin_us");
    EXPECT_NE(std::string(e.what()).find("above the maximum 500 us"), std::string::npos) << e.what();
  }
  c.spin_us = -1;
  EXPECT_THROW(c.validate(), ParamError);
  c.spin_us = 50;
  c.priority = 0;
  EXPECT_THROW(c.validate(), ParamError);
}
