// matbench sweep: spec validation (field named), job planning (grid / random / lhs counts and
// coverage), and the plan -> run-one -> collect round trip with the SQLite history.
#include <gtest/gtest.h>

#include <sqlite3.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <set>

#include "control/params.h"
#include "server/core/battery.h"
#include "server/sweep/sweep.h"

namespace matbench::sweep {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

//! The value of parameter `name` in a job (axes come in the spec object's key order).
double param(const Job& job, const std::string& name) {
  for (const auto& [n, v] : job.params)
    if (n == name) return v;
  ADD_FAILURE() << "job " << job.id << " has no " << name;
  return 0;
}

std::string field_of(const json& j) {
  try {
    parse_spec(j);
  } catch (const ParamError& e) {
    return e.field();
  }
  return "accepted";
}

json base() {
  return {{"strategies", {"po", "flc"}}, {"sequences", {"paper-sim"}}, {"seeds", {1}}};
}

json with(json j, const std::string& k, json v) {
  j[k] = std::move(v);
  return j;
}

TEST(SweepSpec, BadInputIsRejectedNamingTheField) {
  EXPECT_EQ(field_of(base()), "accepted");
  EXPECT_EQ(field_of(with(base(), "strategies", json::array())), "strategies");
  EXPECT_EQ(field_of(with(base(), "strategies", {"po", "nope"})), "strategies[1]");
  EXPECT_EQ(field_of(with(base(), "strategies", {"po", "po"})), "strategies[1]");
  EXPECT_EQ(field_of(with(base(), "sampling", "sobol")), "sampling");
  EXPECT_EQ(field_of(with(with(base(), "sampling", "random"), "count", 0)), "count");
  EXPECT_EQ(field_of(with(base(), "sampling", "lhs")), "count");  // count missing
  EXPECT_EQ(field_of(with(base(), "count", 5)), "count");         // grid takes no count
  EXPECT_EQ(field_of(with(base(), "params", {{"no_such", {1}}})), "params.no_such");
  EXPECT_EQ(field_of(with(base(), "params", {{"sg.step", {1}}})), "params.sg.step");  // sg not listed
  EXPECT_EQ(field_of(with(base(), "params", {{"flc.no_such", {1}}})), "params.flc.no_such");
  EXPECT_EQ(field_of(with(base(), "params", {{"flc.k_torque", {30, -1}}})), "params.flc.k_torque[1]");
  EXPECT_EQ(field_of(with(base(), "params", {{"flc.k_torque", json::array()}})), "params.flc.k_torque");
  EXPECT_EQ(field_of(with(base(), "params", {{"flc.k_torque", {{"min", 1}, {"max", 2}}}})),
            "params.flc.k_torque");  // a range needs random or lhs
  EXPECT_EQ(field_of(with(with(with(base(), "sampling", "random"), "count", 3), "params",
                          {{"flc.k_torque", {{"min", 3}, {"max", 2}}}})),
            "params.flc.k_torque.min");
  EXPECT_EQ(field_of(with(base(), "params", {{"kp", {"8"}}})), "params.kp[0]");  // not a number
  EXPECT_EQ(field_of(with(base(), "sequences", {"paper-sim", "no-such-file.json"})), "sequences[1]");
  EXPECT_EQ(field_of(with(base(), "sequences", {"paper-sim", {{"battery", {{"count", 0}}}}})),
            "sequences[1].battery.count");
  EXPECT_EQ(field_of(with(base(), "sequences", {{{"battery", {{"count", 2}, {"seed", -1}}}}})),
            "sequences[0].battery.seed");
  EXPECT_EQ(field_of(with(base(), "sequences", {{{"battery", {{"count", 2}, {"colour", 1}}}}})),
            "sequences[0].battery.colour");
  EXPECT_EQ(field_of(with(base(), "sequences", {{{"batery", {{"count", 2}}}}})), "sequences[0]");
  EXPECT_EQ(field_of(with(base(), "seeds", {1, -2})), "seeds[1]");
  EXPECT_EQ(field_of(with(base(), "seeds", json::array())), "seeds");
  EXPECT_EQ(field_of(with(base(), "colour", 1)), "colour");
}

TEST(SweepSpec, AnOutOfRangeValueNamesTheValueAndTheLimit) {
  try {
    parse_spec(with(base(), "params", {{"flc.k_torque", {30, 2e4}}}));
    FAIL() << "accepted";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("20000"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("10000"), std::string::npos) << e.what();
  }
}

TEST(SweepPlan, GridIsEachStrategysProductOfItsOwnAxesTimesSequencesAndSeeds) {
  // kp (slip block) applies to both, flc.k_torque to flc only:
  // po: 2 (kp) points, flc: 2 x 3 points; x 2 sequences x 3 seeds.
  json j = base();
  j["params"] = {{"kp", {6, 8}}, {"flc.k_torque", {10, 20, 30}}};
  j["sequences"] = {"paper-sim", "paper-dry-wet"};
  j["seeds"] = {1, 2, 3};
  const auto jobs = plan_jobs(parse_spec(j));
  ASSERT_EQ(jobs.size(), (2u + 6u) * 2u * 3u);
  int po = 0, flc = 0;
  std::set<std::pair<double, double>> flc_points;
  for (const auto& job : jobs) {
    if (job.strategy == "po") {
      ++po;
      ASSERT_EQ(job.params.size(), 1u);
      EXPECT_EQ(job.params[0].first, "kp");
    } else {
      ++flc;
      ASSERT_EQ(job.params.size(), 2u);
      flc_points.insert({param(job, "kp"), param(job, "k_torque")});
    }
  }
  EXPECT_EQ(po, 12);
  EXPECT_EQ(flc, 36);
  EXPECT_EQ(flc_points.size(), 6u);
  for (std::size_t i = 0; i < jobs.size(); ++i) EXPECT_EQ(jobs[i].id, static_cast<int>(i));
}

TEST(SweepPlan, TheBatterySourceStandsForItsSeededCasesAndTheirJobsRun) {
  const Spec spec = parse_spec(with(base(), "sequences", {"paper-sim", {{"battery", {{"count", 3}, {"seed", 7}}}}}));
  ASSERT_EQ(spec.sequences.size(), 4u);
  const auto cases = core::make_battery(3, 7);  // same count and seed, same curves
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(spec.sequences[i + 1].label, "battery-7-" + std::to_string(i));
    EXPECT_EQ(spec.sequences[i + 1].definition, core::to_json(cases[i].sequence));
  }
  EXPECT_EQ(parse_spec(with(base(), "sequences", {{{"battery", {{"count", 2}}}}})).sequences[1].label,
            "battery-1-1");  // seed defaults to 1
  const auto jobs = plan_jobs(spec);
  ASSERT_EQ(jobs.size(), 2u * 4u);  // po, flc x 4 sequences x 1 seed
  const json line = run_job(job_from_json(to_json(jobs[1])));
  EXPECT_EQ(line["sequence"], "battery-7-0");
  EXPECT_EQ(line["status"], "completed") << line.dump();
  ASSERT_EQ(line["phases"].size(), 2u);
  EXPECT_EQ(line["phases"][0]["name"], "before");
  EXPECT_EQ(line["phases"][1]["name"], "after");
}

TEST(SweepPlan, LatinHypercubePutsOnePointInEveryStratumOfEveryRange) {
  json j = base();
  j["strategies"] = {"flc"};
  j["sampling"] = "lhs";
  j["count"] = 40;
  j["params"] = {{"k_torque", {{"min", 10}, {"max", 50}}}, {"k_slip", {{"min", 0}, {"max", 4}}}};
  const auto jobs = plan_jobs(parse_spec(j));
  ASSERT_EQ(jobs.size(), 40u);
  std::set<int> a, b;
  for (const auto& job : jobs) {
    const double kt = param(job, "k_torque"), ks = param(job, "k_slip");
    ASSERT_GE(kt, 10);
    ASSERT_LT(kt, 50);
    ASSERT_GE(ks, 0);
    ASSERT_LT(ks, 4);
    a.insert(static_cast<int>((kt - 10) / 1.0));  // 40 strata of width 1
    b.insert(static_cast<int>(ks / 0.1));         // 40 strata of width 0.1
  }
  EXPECT_EQ(a.size(), 40u);
  EXPECT_EQ(b.size(), 40u);
  // Reproducible from sample_seed; another seed gives other points.
  EXPECT_EQ(param(plan_jobs(parse_spec(j))[7], "k_torque"), param(jobs[7], "k_torque"));
  j["sample_seed"] = 2;
  EXPECT_NE(param(plan_jobs(parse_spec(j))[7], "k_torque"), param(jobs[7], "k_torque"));
}

TEST(SweepPlan, RandomSamplingDrawsListValuesAndRangesInsideTheirBounds) {
  json j = base();
  j["sampling"] = "random";
  j["count"] = 25;
  j["params"] = {{"kp", {4, 8}}, {"flc.k_torque", {{"min", 20}, {"max", 21}}}};
  const auto jobs = plan_jobs(parse_spec(j));
  ASSERT_EQ(jobs.size(), 50u);
  std::set<double> kp;
  for (const auto& job : jobs) {
    kp.insert(param(job, "kp"));
    if (job.strategy == "flc") {
      EXPECT_GE(param(job, "k_torque"), 20);
      EXPECT_LE(param(job, "k_torque"), 21);
    }
  }
  EXPECT_EQ(kp, (std::set<double>{4, 8}));
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("matbench_sweep_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  return d;
}

TEST(SweepRoundTrip, PlanRunOneAndCollectGiveOneLinePerJobAndLinkedRunsInTheHistory) {
  json spec = {{"strategies", {"constant", "po"}},
               {"params", {{"constant.v_slip_ref", {0.5, 1.0}}}},
               {"sequences", {"paper-sim"}},
               {"seeds", {1, 2}}};
  const fs::path dir = temp_dir("roundtrip");
  const auto jobs = write_plan(spec, parse_spec(spec), dir);
  ASSERT_EQ(jobs.size(), 6u);  // constant: 2 points x 2 seeds, po: 1 x 2
  std::ifstream list(dir / "jobs.txt");
  std::vector<std::string> paths;
  for (std::string l; std::getline(list, l);) paths.push_back(l);
  ASSERT_EQ(paths.size(), 6u);
  // Run the job files as `run-one` does: read, run, append.
  for (const auto& p : paths) {
    std::ifstream f(p);
    append_result(dir, run_job(job_from_json(json::parse(f))));
  }
  append_result(dir, run_job(jobs[0]));  // a re-run: the last line of a job wins
  EXPECT_EQ(count_results(dir), 7u);
  std::ifstream res(dir / "results.jsonl");
  std::string first;
  std::getline(res, first);
  const json line = json::parse(first);
  for (const char* k : {"strategy", "params", "sequence", "seed", "status", "phases"}) EXPECT_TRUE(line.contains(k)) << k;
  EXPECT_EQ(line["status"], "completed");
  EXPECT_EQ(line["sequence"], "paper-sim");
  ASSERT_EQ(line["phases"].size(), 4u);  // P1, P2, P3, coast
  EXPECT_EQ(line["phases"][0]["name"], "P1");
  // The constant strategy holds its set point: slip_mean of P1 equals the swept v_slip_ref.
  EXPECT_NEAR(line["phases"][0]["slip_mean"].get<double>(), line["params"]["v_slip_ref"].get<double>(), 0.01);

  const fs::path db = dir / "history.db";
  const CollectSummary s = collect(dir, db.string());
  EXPECT_EQ(s.jobs, 6);
  EXPECT_EQ(s.results, 6);
  EXPECT_EQ(s.missing, 0);
  EXPECT_EQ(s.not_completed, 0);
  EXPECT_GT(s.sweep_id, 0);
  // CSV: header + 6 jobs x 4 phases.
  std::ifstream csv(dir / "results.csv");
  int rows = 0;
  for (std::string l; std::getline(csv, l);) ++rows;
  EXPECT_EQ(rows, 1 + 24);

  sqlite3* h = nullptr;
  ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
  auto scalar = [&](const char* sql) {
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(h, sql, -1, &st, nullptr), SQLITE_OK) << sql;
    long long v = -1;
    if (sqlite3_step(st) == SQLITE_ROW) v = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    return v;
  };
  EXPECT_EQ(scalar("SELECT jobs FROM sweeps"), 6);
  EXPECT_EQ(scalar("SELECT count(*) FROM sweep_results r JOIN runs ON runs.id = r.run_id "
                   "WHERE runs.source = 'sweep' AND runs.status = 'completed'"),
            6);
  EXPECT_EQ(scalar("SELECT count(*) FROM runs WHERE strategy = 'po'"), 2);
  sqlite3_close(h);
  fs::remove_all(dir);
}

TEST(SweepRoundTrip, CollectCountsMissingJobs) {
  json spec = {{"strategies", {"constant"}}, {"sequences", {"paper-sim"}}, {"seeds", {1, 2, 3}}};
  const fs::path dir = temp_dir("missing");
  const auto jobs = write_plan(spec, parse_spec(spec), dir);
  append_result(dir, run_job(jobs[1]));
  const CollectSummary s = collect(dir);
  EXPECT_EQ(s.jobs, 3);
  EXPECT_EQ(s.results, 1);
  EXPECT_EQ(s.missing, 2);
  fs::remove_all(dir);
}

TEST(SweepRoundTrip, ReplanningKeepsResultsOfTheSameSpecAndDropsThoseOfAnother) {
  json spec = {{"strategies", {"constant"}}, {"sequences", {"paper-sim"}}, {"seeds", {1, 2, 3}}};
  const fs::path dir = temp_dir("replan");
  auto jobs = write_plan(spec, parse_spec(spec), dir);
  append_result(dir, run_job(jobs[0]));
  write_plan(spec, parse_spec(spec), dir);  // same spec: resume
  EXPECT_EQ(count_results(dir), 1u);
  json other = spec;
  other["seeds"] = {7};
  jobs = write_plan(other, parse_spec(other), dir);
  EXPECT_EQ(count_results(dir), 0u);
  EXPECT_EQ(jobs.size(), 1u);
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir / "jobs")) files += e.is_regular_file();
  EXPECT_EQ(files, 1) << "job files of the earlier, larger plan are gone";
  fs::remove_all(dir);
}

//! Status, results, missing and eta_s (-1 for NULL) of sweep `id` in the database file.
struct Row { std::string status; long long results = -1, missing = -1, rows = -1; double eta = -2; };
Row sweep_row(const fs::path& db, long long id) {
  sqlite3* h = nullptr;
  Row r;
  EXPECT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(h, "SELECT status, results, missing, eta_s, (SELECT count(*) FROM sweeps) FROM sweeps WHERE id = ?",
                               -1, &st, nullptr), SQLITE_OK);
  sqlite3_bind_int64(st, 1, id);
  if (sqlite3_step(st) == SQLITE_ROW) {
    r.status = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    r.results = sqlite3_column_int64(st, 1);
    r.missing = sqlite3_column_int64(st, 2);
    r.eta = sqlite3_column_type(st, 3) == SQLITE_NULL ? -1 : sqlite3_column_double(st, 3);
    r.rows = sqlite3_column_int64(st, 4);
  }
  sqlite3_finalize(st);
  sqlite3_close(h);
  return r;
}

TEST(RunningSweep, ItsRowIsRunningFromTheStartFollowsProgressAndCollectCompletesIt) {
  json spec = {{"strategies", {"constant"}}, {"sequences", {"paper-sim"}}, {"seeds", {1, 2, 3}}};
  const fs::path dir = temp_dir("running");
  const fs::path db = dir / "history.db";
  const auto jobs = write_plan(spec, parse_spec(spec), dir);
  RunningSweep row(dir, db.string(), static_cast<int>(jobs.size()));
  ASSERT_GT(row.id(), 0);
  Row r = sweep_row(db, row.id());
  EXPECT_EQ(r.status, "running");
  EXPECT_EQ(r.results, 0);
  EXPECT_EQ(r.missing, 3);
  EXPECT_EQ(r.eta, -1);  // not known before a job is done
  append_result(dir, run_job(jobs[0]));
  row.progress(1, 4.5);
  r = sweep_row(db, row.id());
  EXPECT_EQ(r.status, "running");
  EXPECT_EQ(r.results, 1);
  EXPECT_EQ(r.missing, 2);
  EXPECT_DOUBLE_EQ(r.eta, 4.5);
  append_result(dir, run_job(jobs[1]));
  append_result(dir, run_job(jobs[2]));
  const CollectSummary s = collect(dir, db.string(), row.id());
  row.collected();
  EXPECT_EQ(s.sweep_id, row.id());
  r = sweep_row(db, row.id());
  EXPECT_EQ(r.rows, 1);  // the same row, not a second one
  EXPECT_EQ(r.status, "done");
  EXPECT_EQ(r.results, 3);
  EXPECT_EQ(r.missing, 0);
  EXPECT_EQ(r.eta, -1);
  fs::remove_all(dir);
}

TEST(RunningSweep, ARowLeftBeforeCollectIsInterruptedAndAnInterruptedCollectSaysSo) {
  json spec = {{"strategies", {"constant"}}, {"sequences", {"paper-sim"}}, {"seeds", {1, 2}}};
  const fs::path dir = temp_dir("interrupted");
  const fs::path db = dir / "history.db";
  const auto jobs = write_plan(spec, parse_spec(spec), dir);
  long long first = 0;
  {
    RunningSweep row(dir, db.string(), 2);  // the executor failed: never collected
    first = row.id();
  }
  EXPECT_EQ(sweep_row(db, first).status, "interrupted");
  RunningSweep row(dir, db.string(), 2);
  append_result(dir, run_job(jobs[0]));
  collect(dir, db.string(), row.id(), /*interrupted=*/true);
  row.collected();
  const Row r = sweep_row(db, row.id());
  EXPECT_EQ(r.status, "interrupted");
  EXPECT_EQ(r.results, 1);
  EXPECT_EQ(r.missing, 1);
  fs::remove_all(dir);
}

TEST(SweepRoundTrip, AJobThatCannotRunIsRecordedAsAnError) {
  Job j;
  j.strategy = "constant";
  j.params = {{"v_slip_ref", 99.0}};  // outside the schema's [0, 3] m/s
  j.sequence = "paper-sim";
  j.sequence_def = json::object();
  const json line = run_job(j);
  EXPECT_EQ(line["status"], "error");
  EXPECT_TRUE(line["phases"].empty());
  EXPECT_FALSE(line["error"].get<std::string>().empty());
}

}  // namespace
}  // namespace matbench::sweep
