// The whole control period (Run::step: rig read, sequence, slip block + observer + strategy,
// safety, command, sample assembly, metrics push, rig sync) must not touch the heap, for every
// strategy. Counting replacements of the global operator new make that a test.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <string>

#include "control/strategy.h"
#include "server/core/run.h"
#include "server/core/sim_rig.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

// The replacements pair malloc with free on purpose; GCC cannot see that they replace the
// global operators everywhere and warns about the pairing where it inlines them.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace matbench::core {
namespace {

class NoAllocation : public ::testing::TestWithParam<std::string> {};

TEST_P(NoAllocation, EveryPeriodOfAPaperRunRunsWithoutTouchingTheHeap) {
  for (const char* seq : {"paper-dry-wet", "paper-sim"}) {
    RunConfig cfg;
    cfg.strategy = GetParam();
    cfg.sequence = builtin_sequence(seq);
    SimRig rig(cfg.rig, cfg.seed);
    core::Run run(cfg, rig);  // allocates: strategy, curves, the recorder's reserved room
    const long before = g_allocations.load();
    long periods = 0;
    while (!run.finished() && periods < 200000) {
      run.step(cfg.period_s);
      ++periods;
    }
    const long during = g_allocations.load() - before;
    EXPECT_EQ(run.state(), RunState::completed) << seq;
    EXPECT_GT(periods, 70000 * (std::string(seq) == "paper-dry-wet")) << seq;
    EXPECT_EQ(during, 0) << seq << ": " << during << " allocations in " << periods << " periods";
  }
}

TEST(NoAllocation, TheCounterIsLive) {
  // Computing the metrics after the run does allocate (vectors of results): the counter sees it.
  RunConfig cfg;
  cfg.sequence = builtin_sequence("paper-sim");
  SimRig rig(cfg.rig, cfg.seed);
  core::Run run(cfg, rig);
  for (int k = 0; k < 1000; ++k) run.step(cfg.period_s);
  const long before = g_allocations.load();
  const auto m = run.metrics();
  EXPECT_GT(g_allocations.load() - before, 0);
  EXPECT_FALSE(m.empty());
}

INSTANTIATE_TEST_SUITE_P(EveryStrategy, NoAllocation,
                         ::testing::Values("constant", "po", "sg", "flc", "pso"),
                         [](const ::testing::TestParamInfo<std::string>& p) { return p.param; });

}  // namespace
}  // namespace matbench::core
