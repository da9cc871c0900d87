#include <matio.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "db/export.h"
#include "tests/db/test_util.h"

namespace matbench::db {
namespace {

using test::make_run;
using test::make_sample;
using test::make_samples;

//! Minimal CSV reader for what the exporter writes: '\n' lines, ',' fields, no quoting,
//! an empty field is NaN.
struct Csv {
  std::vector<std::string> meta;  //!< the '#' lines before the header
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
};

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) out.push_back(field);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

//! "# key: value" of the metadata block, "" when absent.
std::string meta_value(const std::vector<std::string>& meta, const std::string& key) {
  for (const auto& l : meta)
    if (l.rfind("# " + key + ": ", 0) == 0) return l.substr(key.size() + 4);
  return {};
}

Csv parse_csv(const std::string& text) {
  Csv csv;
  std::istringstream in(text);
  std::string line;
  bool first = true;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#') {  // the metadata block before the header
      EXPECT_TRUE(first) << "a '#' line after the header: " << line;
      csv.meta.push_back(line);
      continue;
    }
    auto fields = split(line);
    if (first) {
      csv.header = fields;
      first = false;
      continue;
    }
    std::vector<double> row;
    for (const auto& f : fields) {
      if (f.empty()) {
        row.push_back(core::kNaN);
        continue;
      }
      char* end = nullptr;
      row.push_back(std::strtod(f.c_str(), &end));
      EXPECT_EQ(*end, '\0') << "bad number \"" << f << "\"";
    }
    csv.rows.push_back(row);
  }
  return csv;
}

//! What a double becomes after a CSV round trip (%.9g; NaN and inf are empty, read as NaN).
double through_csv(double v) {
  if (!std::isfinite(v)) return core::kNaN;
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return std::strtod(buf, nullptr);
}

bool same(double a, double b) { return (std::isnan(a) && std::isnan(b)) || a == b; }

class Export : public ::testing::Test {
 protected:
  void SetUp() override {
    RunRecord r = make_run("constant", kStatusCompleted);
    id_ = store_.create_run(r);
    in_ = make_samples(2500);
    store_.append_samples(id_, in_);
  }
  RunStore store_{":memory:"};
  std::int64_t id_ = 0;
  std::vector<core::Sample> in_;
};

TEST_F(Export, CsvParsesBackToTheSameNumbers) {
  std::string text;
  std::size_t chunks = 0;
  export_csv(store_, id_, {}, [&](std::string_view c) {
    text += c;
    ++chunks;
    return true;
  });
  EXPECT_GE(chunks, 2u);  // 2500 rows are more than one 64 KiB chunk: streamed
  const Csv csv = parse_csv(text);
  EXPECT_NE(text.find("\n" + core::csv_header()), std::string::npos);
  ASSERT_EQ(csv.header.size(), core::kChannelCount);
  for (std::size_t c = 0; c < core::kChannelCount; ++c)
    EXPECT_EQ(csv.header[c], core::kChannels[c].name);
  ASSERT_EQ(csv.rows.size(), in_.size());
  for (std::size_t i = 0; i < in_.size(); ++i) {
    ASSERT_EQ(csv.rows[i].size(), core::kChannelCount) << "row " << i;
    for (std::size_t c = 0; c < core::kChannelCount; ++c) {
      const double want = through_csv(in_[i].*(core::kChannels[c].member));
      ASSERT_TRUE(same(csv.rows[i][c], want))
          << "row " << i << " " << core::kChannels[c].name << ": " << csv.rows[i][c]
          << " != " << want;
    }
  }
}

TEST_F(Export, CsvRowsAreExactlyWhatTheCliWrites) {
  std::string text;
  export_csv(store_, id_, {.from = 1.0, .to = 1.01, .every = 2}, [&](std::string_view c) {
    text += c;
    return true;
  });
  std::string cli = core::csv_header();
  for (std::size_t i = 1000; i <= 1010; i += 2) core::append_csv_row(cli, in_[i]);
  ASSERT_GT(text.size(), cli.size());
  EXPECT_EQ(text.substr(text.size() - cli.size()), cli);
}

TEST_F(Export, CsvStartsWithAMetadataBlockNamingRunSeedStrategyPhasesStatesAndUnits) {
  RunRecord r = make_run("sg", kStatusCompleted);
  r.sequence["steps"] = {{{"at_s", 0}, {"action", "spray"}, {"on", false}, {"phase", "dry"}},
                         {{"at_s", 1}, {"action", "spray"}, {"on", true}},
                         {{"at_s", 2}, {"action", "spray"}, {"on", true}, {"phase", "wet"}}};
  const auto id = store_.create_run(r);
  std::string text;
  export_csv(store_, id, {}, [&](std::string_view c) {
    text += c;
    return true;
  });
  const Csv csv = parse_csv(text);
  EXPECT_EQ(csv.header.size(), core::kChannelCount);
  EXPECT_TRUE(csv.rows.empty());
  EXPECT_EQ(meta_value(csv.meta, "run_id"), std::to_string(id));
  EXPECT_EQ(meta_value(csv.meta, "strategy"), "sg");
  EXPECT_EQ(meta_value(csv.meta, "sequence"), "dry-wet-dry");
  EXPECT_EQ(meta_value(csv.meta, "seed"), "18364758544493064720");
  EXPECT_EQ(meta_value(csv.meta, "status"), "completed");
  EXPECT_EQ(meta_value(csv.meta, "params"), R"({"v_slip_ref":0.1})");
  EXPECT_EQ(meta_value(csv.meta, "phases"), "-1=none; 0=dry; 1=wet");
  EXPECT_EQ(meta_value(csv.meta, "states"), "0=idle; 1=arming; 2=running; 3=stopping; 4=completed; 5=aborted; 6=faulted");
  const std::string units = meta_value(csv.meta, "units");
  EXPECT_EQ(units.substr(0, 37), "t=s; state=-; phase=-; torque_ref=N*m") << units;
  EXPECT_NE(units.find("; v_slip=m/s; mu_hat=-;"), std::string::npos) << units;
  EXPECT_EQ(meta_value(csv.meta, "nonexistent"), "");
}

TEST_F(Export, ExportStopsWhenTheSinkGivesUp) {
  std::size_t calls = 0;
  export_csv(store_, id_, {}, [&](std::string_view) { return ++calls < 1; });
  EXPECT_EQ(calls, 1u);
}

TEST_F(Export, ExportOfAMissingRunThrowsBeforeWritingAnything) {
  bool called = false;
  EXPECT_THROW(export_csv(store_, id_ + 1, {}, [&](std::string_view) { return called = true; }),
               RunNotFound);
  EXPECT_FALSE(called);
}

TEST_F(Export, JsonHasTheChannelsAndEverySampleWithNaNAsNull) {
  std::string text;
  export_json(store_, id_, {}, [&](std::string_view c) {
    text += c;
    return true;
  });
  const auto j = nlohmann::json::parse(text);
  ASSERT_EQ(j["channels"].size(), core::kChannelCount);
  EXPECT_EQ(j["channels"][1]["name"], "state");
  EXPECT_EQ(j["channels"][3]["unit"], "N*m");
  ASSERT_EQ(j["samples"].size(), in_.size());
  for (std::size_t i = 0; i < in_.size(); ++i)
    for (std::size_t c = 0; c < core::kChannelCount; ++c) {
      const double want = in_[i].*(core::kChannels[c].member);
      const auto& got = j["samples"][i][c];
      if (std::isnan(want)) {
        ASSERT_TRUE(got.is_null()) << i << "," << c;
      } else {
        ASSERT_EQ(got.get<double>(), want) << i << "," << c;  // shortest round-trip text
      }
    }
}

std::string mat_text(matvar_t* v) {
  EXPECT_NE(v, nullptr);
  if (!v) return {};
  EXPECT_EQ(v->class_type, MAT_C_CHAR);
  // matio reads MAT5 text back as UTF-8 or as 16-bit code units depending on how it was stored.
  std::string s;
  const std::size_t n = v->dims[0] * v->dims[1];
  if (v->data_type == MAT_T_UINT16 || v->data_type == MAT_T_UTF16) {
    for (std::size_t i = 0; i < n; ++i)
      s += static_cast<char>(static_cast<const std::uint16_t*>(v->data)[i]);
  } else {
    s.assign(static_cast<const char*>(v->data), v->nbytes);
  }
  return s;
}

TEST_F(Export, MatFileReadsBackWithTheSameColumnsAndTheMetaStruct) {
  test::TempDir dir;
  const auto path = dir.file("run.mat");
  export_mat(store_, id_, {}, path);
  ASSERT_TRUE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(path + ".part"));

  mat_t* mat = Mat_Open(path.c_str(), MAT_ACC_RDONLY);
  ASSERT_NE(mat, nullptr);
  for (const auto& ch : core::kChannels) {
    matvar_t* v = Mat_VarRead(mat, std::string(ch.name).c_str());
    ASSERT_NE(v, nullptr) << ch.name;
    EXPECT_EQ(v->class_type, MAT_C_DOUBLE);
    ASSERT_EQ(v->dims[0], in_.size());
    ASSERT_EQ(v->dims[1], 1u);
    const auto* d = static_cast<const double*>(v->data);
    for (std::size_t i = 0; i < in_.size(); ++i)
      ASSERT_EQ(std::bit_cast<std::uint64_t>(d[i]),
                std::bit_cast<std::uint64_t>(in_[i].*(ch.member)))
          << ch.name << "[" << i << "]";
    Mat_VarFree(v);
  }
  matvar_t* meta = Mat_VarRead(mat, "meta");
  ASSERT_NE(meta, nullptr);
  EXPECT_EQ(meta->class_type, MAT_C_STRUCT);
  matvar_t* rid = Mat_VarGetStructFieldByName(meta, "run_id", 0);
  ASSERT_NE(rid, nullptr);
  EXPECT_EQ(*static_cast<const double*>(rid->data), static_cast<double>(id_));
  EXPECT_EQ(mat_text(Mat_VarGetStructFieldByName(meta, "strategy", 0)), "constant");
  EXPECT_EQ(mat_text(Mat_VarGetStructFieldByName(meta, "sequence", 0)), "dry-wet-dry");
  EXPECT_EQ(mat_text(Mat_VarGetStructFieldByName(meta, "status", 0)), "completed");
  matvar_t* units = Mat_VarGetStructFieldByName(meta, "units", 0);
  ASSERT_NE(units, nullptr);
  ASSERT_EQ(units->class_type, MAT_C_CELL);
  ASSERT_EQ(units->dims[0] * units->dims[1], core::kChannelCount);
  for (std::size_t c = 0; c < core::kChannelCount; ++c)
    EXPECT_EQ(mat_text(Mat_VarGetCell(units, static_cast<int>(c))), core::kChannels[c].unit);
  matvar_t* names = Mat_VarGetStructFieldByName(meta, "channels", 0);
  ASSERT_NE(names, nullptr);
  EXPECT_EQ(mat_text(Mat_VarGetCell(names, 4)), "torque_cmd");
  Mat_VarFree(meta);
  Mat_Close(mat);
}

TEST_F(Export, MatMetaHasSeedParamsPhaseNamesStateNamesAndMetrics) {
  RunRecord r = make_run("sg", kStatusCompleted);
  r.sequence["steps"] = {{{"at_s", 0}, {"action", "spray"}, {"on", false}, {"phase", "dry"}},
                         {{"at_s", 2}, {"action", "spray"}, {"on", true}, {"phase", "wet"}}};
  r.metrics = {{{"name", "dry"}, {"utilisation", 0.999}}, {{"name", "wet"}, {"utilisation", nullptr}}};
  const auto id = store_.create_run(r);
  store_.add_event(id, 2.0, "phase", {{"phase", "wet"}});
  store_.finish_run(id, kStatusCompleted, "", r.metrics);
  test::TempDir dir;
  const auto path = dir.file("m.mat");
  export_mat(store_, id, {}, path);
  mat_t* mat = Mat_Open(path.c_str(), MAT_ACC_RDONLY);
  ASSERT_NE(mat, nullptr);
  matvar_t* meta = Mat_VarRead(mat, "meta");
  ASSERT_NE(meta, nullptr);
  EXPECT_EQ(mat_text(Mat_VarGetStructFieldByName(meta, "seed", 0)), "18364758544493064720");
  EXPECT_EQ(mat_text(Mat_VarGetStructFieldByName(meta, "params", 0)), R"({"v_slip_ref":0.1})");
  matvar_t* phases = Mat_VarGetStructFieldByName(meta, "phases", 0);
  ASSERT_NE(phases, nullptr);
  ASSERT_EQ(phases->dims[0] * phases->dims[1], 2u);
  EXPECT_EQ(mat_text(Mat_VarGetCell(phases, 0)), "dry");
  EXPECT_EQ(mat_text(Mat_VarGetCell(phases, 1)), "wet");
  matvar_t* states = Mat_VarGetStructFieldByName(meta, "states", 0);
  ASSERT_NE(states, nullptr);
  ASSERT_EQ(states->dims[0] * states->dims[1], 7u);
  EXPECT_EQ(mat_text(Mat_VarGetCell(states, 4)), "completed");
  EXPECT_EQ(mat_text(Mat_VarGetCell(states, 6)), "faulted");
  const auto metrics = nlohmann::json::parse(mat_text(Mat_VarGetStructFieldByName(meta, "metrics", 0)));
  ASSERT_EQ(metrics.size(), 2u);
  EXPECT_EQ(metrics[0]["name"], "dry");
  EXPECT_DOUBLE_EQ(metrics[0]["utilisation"].get<double>(), 0.999);
  EXPECT_TRUE(metrics[1]["utilisation"].is_null());
  const std::string events = mat_text(Mat_VarGetStructFieldByName(meta, "events", 0));
  EXPECT_EQ(events, store_.events(id).dump());
  EXPECT_NE(events.find("\"wet\""), std::string::npos) << events;
  Mat_VarFree(meta);
  Mat_Close(mat);
}

TEST_F(Export, MatExportToAnUnwritablePathThrowsAndLeavesNothing) {
  EXPECT_THROW(export_mat(store_, id_, {}, "/nonexistent-dir/run.mat"), std::runtime_error);
}

// Performance, reported not asserted: a 75 s run at 1 kHz.
TEST(ExportPerformance, ReportsTheTimeToExportA75SecondRunAsCsv) {
  RunStore store(":memory:");
  const auto id = store.create_run(make_run("constant", kStatusCompleted));
  const auto in = make_samples(75000);
  for (std::size_t b = 0; b < in.size(); b += 100) store.append_samples(id, std::span(in).subspan(b, 100));
  std::size_t bytes = 0;
  const auto t0 = std::chrono::steady_clock::now();
  export_csv(store, id, {}, [&](std::string_view c) {
    bytes += c.size();
    return true;
  });
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::cout << "[ perf ] CSV export of 75000 samples: " << ms << " ms, " << bytes / 1e6
            << " MB\n";
  RecordProperty("csv_export_ms", std::to_string(ms));
  EXPECT_GT(bytes, 0u);
}

}  // namespace
}  // namespace matbench::db
