// Schema v2 (issue 12): test record, verdict, identifications; v1 databases migrate.
#include <sqlite3.h>

#include <gtest/gtest.h>

#include "db/migrations.h"
#include "db/run_store.h"
#include "db/sqlite.h"
#include "tests/db/test_util.h"

namespace matbench::db {
namespace {

using test::make_run;

TEST(RecordStore, KeepsTheTestRecordAndVerdictAndFindsRunsByThem) {
  RunStore store(":memory:");
  RunRecord r = make_run();
  r.specimen = "W7/R2";
  r.operator_name = "Ana";
  r.notes = "first wet test";
  r.tags = {"wet", "issue12"};
  const auto a = store.create_run(r);
  const auto b = store.create_run(make_run("flc"));
  store.set_verdict(a, kVerdictFail);
  store.set_verdict(b, kVerdictPass);
  const auto got = store.get_run(a);
  EXPECT_EQ(got->specimen, "W7/R2");
  EXPECT_EQ(got->operator_name, "Ana");
  EXPECT_EQ(got->notes, "first wet test");
  EXPECT_EQ(got->tags, nlohmann::json({"wet", "issue12"}));
  EXPECT_EQ(got->verdict, "fail");
  EXPECT_EQ(store.get_run(b)->verdict, "pass");
  RunFilter f;
  f.verdict = "fail";
  EXPECT_EQ(store.count_runs(f), 1);
  EXPECT_EQ(store.list_runs(f).at(0).id, a);
  f.verdict = "";
  for (const char* q : {"w7/r2", "ANA", "wet test", "issue12"}) {
    f.text = q;
    ASSERT_EQ(store.count_runs(f), 1) << q;
    EXPECT_EQ(store.list_runs(f).at(0).id, a) << q;
  }
  f.text = "%";  // no wildcard: a literal substring
  EXPECT_EQ(store.count_runs(f), 0);
  EXPECT_THROW(store.set_verdict(a, "maybe"), std::invalid_argument);
  EXPECT_THROW(store.set_verdict(999, kVerdictPass), RunNotFound);
}

TEST(RecordStore, NotesEditsAreKeptAsEvents) {
  RunStore store(":memory:");
  RunRecord r = make_run();
  r.notes = "n1";
  const auto id = store.create_run(r);
  store.update_notes(id, "n2");
  EXPECT_EQ(store.get_run(id)->notes, "n2");
  const auto ev = store.events(id);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0]["type"], "notes_edited");
  EXPECT_EQ(ev[0]["data"], nlohmann::json({{"old", "n1"}, {"new", "n2"}}));
  EXPECT_THROW(store.update_notes(999, "x"), RunNotFound);
}

TEST(RecordStore, IdentificationsArePerPhaseReplacedAndDeletedWithTheRun) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run());
  EXPECT_EQ(store.identifications(id), nlohmann::json::object());
  store.put_identification(id, "dry", {{"mu_peak", 0.6}});
  store.put_identification(id, "wet", {{"mu_peak", 0.25}});
  store.put_identification(id, "dry", {{"mu_peak", 0.61}});
  EXPECT_EQ(store.identifications(id), nlohmann::json({{"dry", {{"mu_peak", 0.61}}}, {"wet", {{"mu_peak", 0.25}}}}));
  EXPECT_THROW(store.put_identification(999, "dry", {}), RunNotFound);
  EXPECT_TRUE(store.delete_run(id));
  EXPECT_EQ(store.identifications(id), nlohmann::json::object());
  EXPECT_EQ(store.integrity_check(), "ok");
}

TEST(RecordStore, AVersion1DatabaseMigratesKeepingItsRuns) {
  test::TempDir dir;
  const auto path = dir.file("v1.db");
  {
    sqlite::Connection c(path);
    c.exec(migrations()[0].sql);
    c.exec("PRAGMA user_version = 1");
    c.exec("INSERT INTO runs (strategy, status, created_at) VALUES ('po', 'completed', '2026-01-01T00:00:00Z')");
  }
  RunStore store(path);
  EXPECT_EQ(store.schema_version(), latest_schema_version());
  const auto r = store.get_run(1);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->strategy, "po");
  EXPECT_EQ(r->verdict, "");
  EXPECT_EQ(r->tags, nlohmann::json::array());
}

}  // namespace
}  // namespace matbench::db
