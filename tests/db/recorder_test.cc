#include <gtest/gtest.h>

#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <atomic>
#include <thread>

#include "db/recorder.h"
#include "tests/db/test_util.h"

namespace matbench::db {
namespace {

using test::make_run;
using test::make_sample;

//! Every stored sample of `id` is make_sample(0), make_sample(1), ... bit for bit.
std::size_t expect_consecutive_samples(const RunStore& store, std::int64_t id) {
  std::size_t i = 0;
  bool ok = true;
  store.for_each_sample(id, {}, [&](const core::Sample& s) {
    if (!test::bit_equal(s, make_sample(i))) {
      ADD_FAILURE() << "sample " << i << " differs";
      ok = false;
    }
    ++i;
    return ok;
  });
  return i;
}

TEST(Recorder, CommitsEverySampleItWasGivenAndCloseFlushes) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("constant", kStatusRunning));
  Recorder rec(store, id, 1 << 14, 20);
  for (std::size_t i = 0; i < 5000; ++i) {
    ASSERT_TRUE(rec.push(make_sample(i)));
    if (i % 1000 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  rec.event(1.0, "phase", {{"phase", 1}});
  rec.close();
  EXPECT_EQ(rec.committed(), 5000u);
  EXPECT_EQ(rec.dropped(), 0u);
  EXPECT_EQ(store.get_run(id)->sample_count, 5000);
  EXPECT_EQ(expect_consecutive_samples(store, id), 5000u);
  const auto ev = store.events(id);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0]["type"], "phase");
  EXPECT_FALSE(rec.push(make_sample(0)));  // closed
  EXPECT_EQ(rec.dropped(), 1u);
}

TEST(Recorder, CommitsOnItsOwnEveryBatchInterval) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("constant", kStatusRunning));
  Recorder rec(store, id, 1024, 10);
  for (std::size_t i = 0; i < 100; ++i) rec.push(make_sample(i));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (rec.committed() < 100 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  EXPECT_EQ(rec.committed(), 100u);
  EXPECT_EQ(store.get_run(id)->sample_count, 100);
}

TEST(Recorder, CountsWhatATinyQueueHadToDrop) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("constant", kStatusRunning));
  Recorder rec(store, id, 4, 1000);
  std::uint64_t refused = 0;
  const std::size_t pushed = 10000;
  for (std::size_t i = 0; i < pushed; ++i)
    if (!rec.push(make_sample(i))) ++refused;
  rec.close();
  EXPECT_GT(rec.dropped(), 0u);
  EXPECT_EQ(rec.dropped(), refused);
  EXPECT_EQ(rec.committed() + rec.dropped(), pushed);
  EXPECT_EQ(static_cast<std::uint64_t>(store.get_run(id)->sample_count), rec.committed());
}

TEST(Recorder, ASampleBatchThatCannotBeStoredIsCountedAsDroppedWithTheError) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("constant", kStatusRunning));
  Recorder rec(store, id + 100, 64, 5);  // no such run: the foreign key refuses every batch
  for (std::size_t i = 0; i < 10; ++i) rec.push(make_sample(i));
  rec.close();
  EXPECT_EQ(rec.dropped(), 10u);
  EXPECT_EQ(rec.committed(), 0u);
  EXPECT_NE(rec.last_error().find("not found"), std::string::npos) << rec.last_error();
}

TEST(Recorder, ARetriedPushIsNotCountedAsADropUntilTheCallerGivesUp) {
  // The audit's "120 samples not stored" of a complete fast run: retries of a full queue were
  // counted as drops. try_push() refuses without counting; push() counts once.
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("constant", kStatusRunning));
  Recorder rec(store, id, 4, 1000);  // batch interval 1 s: the queue stays full meanwhile
  std::size_t i = 0;
  while (rec.try_push(make_sample(i))) ++i;
  EXPECT_EQ(i, 4u);
  for (int k = 0; k < 100; ++k) EXPECT_FALSE(rec.try_push(make_sample(i)));
  EXPECT_EQ(rec.dropped(), 0u);
  EXPECT_FALSE(rec.push(make_sample(i)));  // gives up: counted exactly once
  EXPECT_EQ(rec.dropped(), 1u);
  rec.close();
  EXPECT_EQ(rec.committed(), 4u);
  EXPECT_FALSE(rec.failed());
}

TEST(Recorder, AFailedBatchIsVisibleAtOnceNotOnlyWhenTheRecorderCloses) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("constant", kStatusRunning));
  Recorder rec(store, id + 100, 64, 5);  // no such run: every batch is refused
  EXPECT_FALSE(rec.failed());
  for (std::size_t i = 0; i < 10; ++i) rec.push(make_sample(i));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!rec.failed() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  EXPECT_TRUE(rec.failed());
  EXPECT_EQ(rec.dropped(), 10u);  // counted when the batch failed, while still open
  rec.close();
}

TEST(Recorder, ReadersAndExportsRunWhileTheRecorderWrites) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("constant", kStatusRunning));
  Recorder rec(store, id, 1 << 12, 5);
  std::atomic<bool> done{false};
  std::thread reader([&] {
    while (!done.load()) {
      std::size_t i = 0;
      store.for_each_sample(id, {}, [&](const core::Sample& s) {
        EXPECT_TRUE(test::bit_equal(s, make_sample(i))) << i;
        return ++i, true;
      });
      EXPECT_EQ(store.list_runs().size(), 1u);
    }
  });
  for (std::size_t i = 0; i < 20000; ++i) {
    while (!rec.push(make_sample(i))) std::this_thread::yield();  // test only: never drop
    if (i % 500 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  rec.close();
  done = true;
  reader.join();
  EXPECT_EQ(rec.committed(), 20000u);
  EXPECT_EQ(expect_consecutive_samples(store, id), 20000u);
}

TEST(Recorder, RejectsAZeroCapacity) {
  RunStore store(":memory:");
  EXPECT_THROW(Recorder(store, 1, 0, 10), std::invalid_argument);
}

// The child records a run through the Recorder as the server would and is killed with SIGKILL
// mid-run. The reopened store must show the run interrupted with every committed sample intact.
TEST(CrashSafety, AKilledRecordingLeavesAnInterruptedRunWithIntactSamples) {
  test::TempDir dir;
  const auto path = dir.file("crash.db");
  int pipefd[2];
  ASSERT_EQ(::pipe(pipefd), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::close(pipefd[0]);
    try {
      RunStore store(path);
      const auto id = store.create_run(make_run("constant", kStatusRunning));
      Recorder rec(store, id, 1 << 14, 10);
      bool told = false;
      for (std::size_t i = 0;; ++i) {
        rec.push(make_sample(i));
        if (!told && rec.committed() > 0) {
          const std::int64_t msg = id;
          if (::write(pipefd[1], &msg, sizeof msg) != sizeof msg) ::_exit(3);
          told = true;
        }
        if (i % 50 == 0) std::this_thread::sleep_for(std::chrono::microseconds(500));
      }
    } catch (...) {
      ::_exit(2);
    }
  }
  ::close(pipefd[1]);
  std::int64_t id = 0;
  ASSERT_EQ(::read(pipefd[0], &id, sizeof id), static_cast<ssize_t>(sizeof id))
      << "the child never committed a batch";
  ::close(pipefd[0]);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // commits in flight
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "child status " << status;

  RunStore store(path);
  EXPECT_EQ(store.recovered(), std::vector<std::int64_t>{id});
  const auto r = store.get_run(id);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, kStatusInterrupted);
  EXPECT_EQ(r->reason, "server stopped during the run");
  EXPECT_GT(r->sample_count, 0);
  EXPECT_EQ(expect_consecutive_samples(store, id), static_cast<std::size_t>(r->sample_count));
  EXPECT_EQ(store.integrity_check(), "ok");
}

}  // namespace
}  // namespace matbench::db
