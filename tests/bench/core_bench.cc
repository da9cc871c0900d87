// matbench performance figures. Run: build/tests/bench/core_bench
//  - BM_PaperDryWet/<strategy>: one 75 s paper-dry-wet run at 1 ms on the simulated rig;
//    counter x_realtime = simulated seconds per CPU second (target >= 2500 on one core).
//  - BM_CompareAll: `matbench compare` over the five strategies on paper-dry-wet using every
//    core (target < 0.15 s wall on the 2-core machine); cpu_ms_all_threads = its total work.
//  - BM_RigOnly: the plant alone, to show the split between rig and controller.
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include "control/strategy.h"
#include "server/core/compare.h"
#include "server/core/run.h"
#include "server/core/sim_rig.h"

using namespace matbench;

static void BM_PaperDryWet(benchmark::State& state, const char* strategy) {
  core::RunConfig cfg;
  cfg.strategy = strategy;
  cfg.sequence = core::builtin_sequence("paper-dry-wet");
  double simulated = 0;
  for (auto _ : state) {
    const auto r = core::run_simulated(cfg);
    simulated += static_cast<double>(r.samples) * cfg.period_s;
    benchmark::DoNotOptimize(r.phases.data());
  }
  state.counters["x_realtime"] = benchmark::Counter(simulated, benchmark::Counter::kIsRate);
}

static void BM_RigOnly(benchmark::State& state) {
  plant::RollerRig rig;
  rig.set_normal_force(450);
  rig.set_rolling(60);
  plant::RigInputs in;
  in.wheel_enabled = in.roller_enabled = true;
  in.roller_speed_rpm = 60;
  in.wheel_torque_cmd_Nm = 5;
  double simulated = 0;
  for (auto _ : state) {
    for (int k = 0; k < 1000; ++k) {
      rig.step(in, 1e-3);
      benchmark::DoNotOptimize(rig.sample(1e-3));
      benchmark::DoNotOptimize(rig.truth());
    }
    simulated += 1.0;
  }
  state.counters["x_realtime"] = benchmark::Counter(simulated, benchmark::Counter::kIsRate);
}

//! CPU time of the whole process (every thread) [s].
static double process_cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

static void BM_CompareAll(benchmark::State& state) {
  core::CompareRequest req;
  req.base.sequence = core::builtin_sequence("paper-dry-wet");
  double cpu = 0;
  for (auto _ : state) {
    const double c0 = process_cpu_s();
    benchmark::DoNotOptimize(core::compare(req));
    cpu += process_cpu_s() - c0;
  }
  state.counters["strategies"] = static_cast<double>(control::strategies().size());
  // CPU of all worker threads per compare: on a shared machine the wall time is what the other
  // tenants leave; this is the work itself (wall on 2 idle cores >= max(cpu / 2, longest run)).
  state.counters["cpu_ms_all_threads"] = 1e3 * cpu / static_cast<double>(state.iterations());
}

// Single-threaded runs are timed in CPU time (the machine is shared; rates use it).
BENCHMARK_CAPTURE(BM_PaperDryWet, constant, "constant")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RigOnly)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_CompareAll)->Unit(benchmark::kMillisecond)->UseRealTime();

// The MAT strategies, when registered.
static const int kRegisterMat = [] {
  for (const auto& s : control::strategies()) {
    if (s.id == "constant") continue;
    static std::vector<std::string> ids;
    ids.push_back(s.id);
    benchmark::RegisterBenchmark(("BM_PaperDryWet/" + s.id).c_str(),
                                 [id = s.id](benchmark::State& st) { BM_PaperDryWet(st, id.c_str()); })
        ->Unit(benchmark::kMillisecond);
  }
  return 0;
}();

BENCHMARK_MAIN();
