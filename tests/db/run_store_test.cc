#include <sqlite3.h>

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>

#include "db/migrations.h"
#include "db/run_store.h"
#include "tests/db/test_util.h"

namespace matbench::db {
namespace {

using test::make_run;
using test::make_sample;
using test::make_samples;

TEST(RunStore, CreatesAndReadsBackARunWithEveryField) {
  RunStore store(":memory:");
  EXPECT_EQ(store.schema_version(), latest_schema_version());
  RunRecord r = make_run("constant", kStatusRunning);
  r.pace = "realtime";
  r.source = "cli";
  const auto id = store.create_run(r);
  EXPECT_GT(id, 0);

  const auto got = store.get_run(id);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->id, id);
  EXPECT_EQ(got->strategy, "constant");
  EXPECT_EQ(got->params, r.params);
  EXPECT_EQ(got->sequence, r.sequence);
  EXPECT_EQ(got->rig, r.rig);
  EXPECT_EQ(got->pace, "realtime");
  EXPECT_EQ(got->seed, 0xfedcba9876543210ULL);
  EXPECT_EQ(got->status, kStatusRunning);
  EXPECT_EQ(got->source, "cli");
  EXPECT_EQ(got->sample_count, 0);
  EXPECT_EQ(got->ended_at, "");
  // ISO 8601 UTC, e.g. 2024-05-01T12:00:00.123Z
  ASSERT_EQ(got->created_at.size(), 24u) << got->created_at;
  EXPECT_EQ(got->created_at[10], 'T');
  EXPECT_EQ(got->created_at.back(), 'Z');
}

TEST(RunStore, GetRunOfAnUnknownIdIsEmpty) {
  RunStore store(":memory:");
  EXPECT_FALSE(store.get_run(42));
}

TEST(RunStore, RejectsAnUnknownStatusAndKeepsTheRunAsItWas) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run());
  try {
    store.set_status(id, "exploded");
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("\"exploded\""), std::string::npos) << e.what();
  }
  EXPECT_EQ(store.get_run(id)->status, kStatusQueued);
  RunRecord bad = make_run();
  bad.status = "nope";
  EXPECT_THROW(store.create_run(bad), std::invalid_argument);
}

TEST(RunStore, SetStatusOfAMissingRunThrowsRunNotFound) {
  RunStore store(":memory:");
  EXPECT_THROW(store.set_status(7, kStatusRunning), RunNotFound);
  EXPECT_THROW(store.finish_run(7, kStatusCompleted, "", nlohmann::json::array()), RunNotFound);
  EXPECT_THROW(store.add_event(7, 0, "x", {}), RunNotFound);
  const auto s = make_samples(3);
  EXPECT_THROW(store.append_samples(7, s), RunNotFound);
  EXPECT_THROW(store.for_each_sample(7, {}, [](const core::Sample&) { return true; }),
               RunNotFound);
}

TEST(RunStore, FinishRunStoresStatusReasonMetricsAndEndTime) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("constant", kStatusRunning));
  const nlohmann::json metrics = {{{"phase", "dry"}, {"mean_mu", 0.31}}};
  store.finish_run(id, kStatusAborted, "operator abort", metrics);
  const auto r = store.get_run(id);
  EXPECT_EQ(r->status, kStatusAborted);
  EXPECT_EQ(r->reason, "operator abort");
  EXPECT_EQ(r->metrics, metrics);
  EXPECT_EQ(r->ended_at.size(), 24u);
}

// The end of a run is one transaction: whoever sees the final status sees the timing and
// run_end events too (a client polling for the end read "completed" without them), and a
// refused end (here: an unknown verdict; a full disk fails the same way) leaves the run as it was.
TEST(RunStore, EndRunStoresStatusVerdictTimingAndRunEndTogetherOrNothing) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("flc", kStatusRunning));
  store.add_event(id, 0.0, "state", {{"state", "running"}});
  EXPECT_THROW(store.end_run(id, kStatusCompleted, "", nlohmann::json::array(), "maybe", 75.0, {{"cycles", 1}}, 75.0,
                             {{"status", "completed"}}),
               std::invalid_argument);
  EXPECT_EQ(store.get_run(id)->status, kStatusRunning);
  EXPECT_EQ(store.events(id).size(), 1u);
  store.end_run(id, kStatusCompleted, "", nlohmann::json::array(), kVerdictPass, 75.0, {{"cycles", 75001}}, 75.001,
                {{"status", "completed"}, {"reason", ""}});
  const auto r = store.get_run(id);
  EXPECT_EQ(r->status, kStatusCompleted);
  EXPECT_EQ(r->verdict, kVerdictPass);
  EXPECT_EQ(r->ended_at.size(), 24u);
  const auto ev = store.events(id);
  ASSERT_EQ(ev.size(), 3u);
  EXPECT_EQ(ev[1]["type"], "timing");
  EXPECT_EQ(ev[1]["data"]["cycles"], 75001);
  EXPECT_EQ(ev[2]["type"], "run_end");
  EXPECT_DOUBLE_EQ(ev[2]["t"].get<double>(), 75.001);
  EXPECT_THROW(store.end_run(id + 1, kStatusCompleted, "", nlohmann::json::array(), "", 0, {}, 0, {}), RunNotFound);
}

TEST(RunStore, ListsNewestFirstWithLimitOffsetAndFilters) {
  RunStore store(":memory:");
  std::vector<std::int64_t> ids;
  for (int i = 0; i < 10; ++i) {
    const char* strategy = i % 2 ? "mat_a" : "mat_b";
    const char* status = i % 3 ? kStatusCompleted : kStatusFaulted;
    ids.push_back(store.create_run(make_run(strategy, status)));
  }
  auto all = store.list_runs({.limit = 100});
  ASSERT_EQ(all.size(), 10u);
  for (std::size_t i = 0; i < all.size(); ++i) EXPECT_EQ(all[i].id, ids[9 - i]);

  auto page = store.list_runs({.limit = 3, .offset = 2});
  ASSERT_EQ(page.size(), 3u);
  EXPECT_EQ(page[0].id, ids[7]);
  EXPECT_EQ(page[2].id, ids[5]);

  auto a = store.list_runs({.limit = 100, .strategy = "mat_a"});
  ASSERT_EQ(a.size(), 5u);
  for (const auto& r : a) EXPECT_EQ(r.strategy, "mat_a");
  EXPECT_EQ(a.front().id, ids[9]);

  // i = 0, 3, 6, 9 are faulted; of those, 3 and 9 are mat_a.
  auto af = store.list_runs({.limit = 100, .strategy = "mat_a", .status = kStatusFaulted});
  ASSERT_EQ(af.size(), 2u);
  EXPECT_EQ(af[0].id, ids[9]);
  EXPECT_EQ(af[1].id, ids[3]);
  EXPECT_EQ(store.count_runs({.status = kStatusFaulted}), 4);
  EXPECT_EQ(store.count_runs({.strategy = "mat_a", .status = kStatusFaulted}), 2);
  EXPECT_EQ(store.count_runs(), 10);
  EXPECT_TRUE(store.list_runs({.limit = 100, .strategy = "none"}).empty());
  EXPECT_THROW(store.list_runs({.limit = -1}), std::invalid_argument);
}

TEST(RunStore, DeleteRemovesTheRunWithItsSamplesAndEvents) {
  RunStore store(":memory:");
  const auto keep = store.create_run(make_run());
  const auto gone = store.create_run(make_run());
  const auto s = make_samples(2500);
  store.append_samples(keep, s);
  store.append_samples(gone, s);
  store.add_event(gone, 0.5, "phase", {{"phase", 1}});
  store.add_event(keep, 0.5, "phase", {{"phase", 1}});

  EXPECT_TRUE(store.delete_run(gone));
  EXPECT_FALSE(store.delete_run(gone));
  EXPECT_FALSE(store.get_run(gone));
  EXPECT_EQ(store.integrity_check(), "ok");

  EXPECT_THROW(store.events(gone), RunNotFound);
  EXPECT_EQ(store.events(keep).size(), 1u);
  EXPECT_EQ(store.get_run(keep)->sample_count, 2500);
}

TEST(RunStore, PruneDeletesOnlyOldEndedUnkeptRunsWithTheirSamplesEventsAndFits) {
  RunStore store(":memory:");
  const auto at = [&](const std::string& created, const std::string& status, nlohmann::json tags = nlohmann::json::array()) {
    RunRecord r = make_run("constant", status);
    r.created_at = created;
    r.tags = std::move(tags);
    return store.create_run(r);
  };
  const std::string old = "2000-01-01T00:00:00.000Z";
  const auto completed = at(old, kStatusCompleted);
  const auto interrupted = at(old, kStatusInterrupted);
  const auto kept = at(old, kStatusAborted);
  const auto tagged = at(old, kStatusFaulted, {"reference"});
  const auto running = at(old, kStatusRunning);
  const auto queued = at(old, kStatusQueued);
  const auto recent = at(iso8601_now(), kStatusCompleted);
  store.set_keep(kept, true);
  store.append_samples(completed, make_samples(2500));
  store.add_event(completed, 0.5, "phase", {{"phase", 1}});
  store.put_identification(completed, "dry", {{"model", "polach"}});
  EXPECT_TRUE(store.get_run(kept)->keep);
  EXPECT_FALSE(store.get_run(completed)->keep);

  PruneOptions o;
  o.older_than_days = 30;
  o.keep_tagged = true;
  o.dry_run = true;
  PruneResult r = store.prune(o);
  EXPECT_EQ(r.runs, (std::vector<std::int64_t>{completed, interrupted}));
  EXPECT_EQ(r.samples, 2500);
  EXPECT_TRUE(store.get_run(completed)) << "a dry run deletes nothing";

  o.dry_run = false;
  r = store.prune(o);
  EXPECT_EQ(r.runs, (std::vector<std::int64_t>{completed, interrupted}));
  EXPECT_FALSE(store.get_run(completed));
  EXPECT_THROW(store.events(completed), RunNotFound);
  EXPECT_EQ(store.identifications(completed), nlohmann::json::object());
  EXPECT_EQ(store.integrity_check(), "ok");

  o.keep_tagged = false;  // the tagged run goes now; the kept, active and recent ones never
  EXPECT_EQ(store.prune(o).runs, (std::vector<std::int64_t>{tagged}));
  o.older_than_days = 0;
  EXPECT_EQ(store.prune(o).runs, (std::vector<std::int64_t>{recent}));
  for (auto id : {kept, running, queued}) EXPECT_TRUE(store.get_run(id)) << id;

  store.set_keep(kept, false);
  EXPECT_EQ(store.prune(o).runs, (std::vector<std::int64_t>{kept}));
}

TEST(RunStore, PruneRefusesANegativeOrNonFiniteAgeAndKeepNeedsAnExistingRun) {
  RunStore store(":memory:");
  for (double d : {-1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    PruneOptions o;
    o.older_than_days = d;
    try {
      store.prune(o);
      FAIL() << "expected std::invalid_argument for " << d;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("older_than_days"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(store.set_keep(42, true), RunNotFound);
}

TEST(RunStore, DeleteCascadesToSamplesAndEventsOnDisk) {
  test::TempDir dir;
  const auto path = dir.file("runs.db");
  std::int64_t keep = 0, gone = 0;
  {
    RunStore store(path);
    keep = store.create_run(make_run());
    gone = store.create_run(make_run());
    const auto s = make_samples(2500);
    store.append_samples(keep, s);
    store.append_samples(gone, s);
    store.add_event(gone, 0.5, "phase", {{"phase", 1}});
    store.add_event(keep, 0.5, "phase", {{"phase", 1}});
    ASSERT_TRUE(store.delete_run(gone));
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  auto count = [&](const std::string& sql) {
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr), SQLITE_OK) << sql;
    EXPECT_EQ(sqlite3_step(st), SQLITE_ROW);
    const auto n = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    return n;
  };
  EXPECT_EQ(count("SELECT count(*) FROM samples WHERE run_id = " + std::to_string(gone)), 0);
  EXPECT_EQ(count("SELECT count(*) FROM events WHERE run_id = " + std::to_string(gone)), 0);
  EXPECT_EQ(count("SELECT count(*) FROM samples WHERE run_id = " + std::to_string(keep)), 3);
  EXPECT_EQ(count("SELECT count(*) FROM events WHERE run_id = " + std::to_string(keep)), 1);
  sqlite3_close(db);
}

TEST(RunStore, SamplesRoundTripBitExactIncludingNaNChannels) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run());
  auto in = make_samples(2345);
  // A NaN with a payload and a negative zero must survive too.
  in[5].mu_true = std::bit_cast<double>(0x7ff8000000001234ULL);
  in[6].torque_ref = -0.0;
  in[7].wetness = std::numeric_limits<double>::infinity();
  store.append_samples(id, std::span(in).first(1000));
  store.append_samples(id, std::span(in).subspan(1000));
  EXPECT_EQ(store.get_run(id)->sample_count, 2345);

  std::size_t i = 0;
  store.for_each_sample(id, {}, [&](const core::Sample& s) {
    EXPECT_TRUE(test::bit_equal(s, in[i])) << "sample " << i;
    ++i;
    return true;
  });
  EXPECT_EQ(i, in.size());
}

TEST(RunStore, RangeIsInclusiveAndEveryKeepsEachNthSampleInside) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run());
  const auto in = make_samples(5000);  // t = 0 .. 4.999 s
  for (std::size_t b = 0; b < in.size(); b += 700)
    store.append_samples(id, std::span(in).subspan(b, std::min<std::size_t>(700, in.size() - b)));

  // [1.0005, 2.5] holds samples 1001 .. 2500 (t exactly representable is not required: the
  // bounds are compared with the same doubles the samples carry).
  const SampleRange r{.from = in[1001].t, .to = in[2500].t, .every = 1};
  std::vector<std::size_t> got;
  store.for_each_sample(id, r, [&](const core::Sample& s) {
    got.push_back(static_cast<std::size_t>(std::lround(s.t * 1e3)));
    return true;
  });
  ASSERT_EQ(got.size(), 1500u);
  EXPECT_EQ(got.front(), 1001u);
  EXPECT_EQ(got.back(), 2500u);

  got.clear();
  store.for_each_sample(id, {.from = in[1001].t, .to = in[2500].t, .every = 7},
                        [&](const core::Sample& s) {
                          got.push_back(static_cast<std::size_t>(std::lround(s.t * 1e3)));
                          return true;
                        });
  ASSERT_EQ(got.size(), 215u);  // ceil(1500 / 7)
  for (std::size_t k = 0; k < got.size(); ++k) EXPECT_EQ(got[k], 1001 + 7 * k);

  std::size_t n = 0;
  store.for_each_sample(id, {.from = 10, .to = 20}, [&](const core::Sample&) { return ++n, true; });
  EXPECT_EQ(n, 0u);
  EXPECT_THROW(store.for_each_sample(id, {.every = 0}, [](const core::Sample&) { return true; }),
               std::invalid_argument);
}

TEST(RunStore, StreamingStopsWhenTheCallbackReturnsFalse) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run());
  store.append_samples(id, make_samples(5000));
  std::size_t calls = 0;
  store.for_each_sample(id, {}, [&](const core::Sample&) { return ++calls < 1234; });
  EXPECT_EQ(calls, 1234u);
}

TEST(RunStore, EventsComeBackInOrderWithTheirData) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run());
  store.add_event(id, 0.0, "state", {{"to", "running"}});
  store.add_event(id, 1.5, "alarm", {{"code", "overspeed"}, {"value", 42.5}});
  const auto ev = store.events(id);
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0]["type"], "state");
  EXPECT_EQ(ev[1]["t"], 1.5);
  EXPECT_EQ(ev[1]["data"]["code"], "overspeed");
}

TEST(RunStore, ComparisonsRoundTrip) {
  RunStore store(":memory:");
  const nlohmann::json req = {{"sequence", "dry"}, {"seeds", 3}};
  const nlohmann::json res = {{"results", nlohmann::json::array({{{"strategy", "constant"}}})}};
  const auto id = store.create_comparison(req, res);
  const auto got = store.get_comparison(id);
  ASSERT_TRUE(got);
  EXPECT_EQ((*got)["request"], req);
  EXPECT_EQ((*got)["result"], res);
  EXPECT_FALSE(store.get_comparison(id + 1));
}

TEST(RunStore, ComparisonsAreListedNewestFirstAndDeletedOneByOne) {
  RunStore store(":memory:");
  const auto a = store.create_comparison({{"n", 1}}, {{"kind", "strategies"}});
  const auto b = store.create_comparison({{"n", 2}}, {{"kind", "runs"}});
  const auto c = store.create_comparison({{"n", 3}}, {{"kind", "strategies"}});
  EXPECT_EQ(store.count_comparisons(), 3);
  const auto all = store.list_comparisons();
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0]["id"], c);
  EXPECT_EQ(all[2]["id"], a);
  EXPECT_EQ(all[1]["request"], nlohmann::json({{"n", 2}}));
  EXPECT_EQ(all[1]["result"]["kind"], "runs");
  const auto page = store.list_comparisons(1, 1);  // limit 1, offset 1
  ASSERT_EQ(page.size(), 1u);
  EXPECT_EQ(page[0]["id"], b);
  EXPECT_TRUE(store.delete_comparison(b));
  EXPECT_FALSE(store.delete_comparison(b));
  EXPECT_FALSE(store.get_comparison(b));
  EXPECT_EQ(store.count_comparisons(), 2);
}

TEST(RunStore, RecoveryMarksQueuedAndRunningRunsInterruptedAndKeepsTheirSamples) {
  test::TempDir dir;
  const auto path = dir.file("runs.db");
  std::int64_t running = 0, queued = 0, done = 0;
  {
    RunStore store(path);
    running = store.create_run(make_run("constant", kStatusRunning));
    queued = store.create_run(make_run("constant", kStatusQueued));
    done = store.create_run(make_run("constant", kStatusCompleted));
    store.append_samples(running, make_samples(1500));
    EXPECT_TRUE(store.recovered().empty());
  }
  RunStore store(path);
  EXPECT_EQ(store.recovered(), (std::vector<std::int64_t>{running, queued}));
  const auto r = store.get_run(running);
  EXPECT_EQ(r->status, kStatusInterrupted);
  EXPECT_EQ(r->reason, "server stopped during the run");
  EXPECT_EQ(r->sample_count, 1500);
  EXPECT_FALSE(r->ended_at.empty());
  EXPECT_EQ(store.get_run(queued)->status, kStatusInterrupted);
  EXPECT_EQ(store.get_run(done)->status, kStatusCompleted);
  const auto ev = store.events(running);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0]["type"], "interrupted");
  EXPECT_DOUBLE_EQ(ev[0]["t"].get<double>(), make_sample(1499).t);
  EXPECT_EQ(store.integrity_check(), "ok");
}

// A second process opening the store of a live server (identify, report, run --db, ...) must not
// mark the server's run interrupted: only StoreOpen::recover (serve, at its start) does.
TEST(RunStore, ASharedOpenLeavesALiveRunAloneWhileTheOwnersStoreStillWrites) {
  test::TempDir dir;
  const auto path = dir.file("runs.db");
  RunStore owner(path);
  const auto live = owner.create_run(make_run("constant", kStatusRunning));
  owner.append_samples(live, make_samples(100));
  {
    RunStore other(path, StoreOpen::shared);
    EXPECT_TRUE(other.recovered().empty());
    EXPECT_EQ(other.get_run(live)->status, kStatusRunning);
  }
  EXPECT_EQ(owner.get_run(live)->status, kStatusRunning);
  owner.append_samples(live, make_samples(100));  // the owner goes on writing
  EXPECT_TRUE(owner.events(live).empty());
  RunStore restarted(path);  // the owner's next start: the run cannot still be going on
  EXPECT_EQ(restarted.recovered(), (std::vector<std::int64_t>{live}));
}

TEST(Migrations, AnEmptyFileIsMigratedToTheLatestVersion) {
  test::TempDir dir;
  const auto path = dir.file("empty.db");
  { std::FILE* f = std::fopen(path.c_str(), "wb"); std::fclose(f); }
  ASSERT_EQ(std::filesystem::file_size(path), 0u);
  {
    RunStore store(path);
    EXPECT_EQ(store.schema_version(), latest_schema_version());
    store.create_run(make_run());
  }
  RunStore again(path);  // reopening applies nothing and keeps the data
  EXPECT_EQ(again.schema_version(), latest_schema_version());
  EXPECT_EQ(again.count_runs(), 1);
}

TEST(Migrations, ANewerDatabaseIsRefusedAndLeftUntouched) {
  test::TempDir dir;
  const auto path = dir.file("future.db");
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE future(x); PRAGMA user_version = 99;", nullptr,
                           nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  try {
    RunStore store(path);
    FAIL() << "expected the newer schema to be refused";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("schema version 99 is newer than this build supports (" +
                       std::to_string(latest_schema_version()) + ")"),
              std::string::npos)
        << msg;
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &st, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(st, 0), 99);
  sqlite3_finalize(st);
  sqlite3_close(db);
}

TEST(Migrations, AnUnopenablePathThrowsWithSQLitesMessage) {
  try {
    RunStore store("/nonexistent-dir/x/runs.db");
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("unable to open"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace matbench::db
