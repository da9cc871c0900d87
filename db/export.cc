// Exporters. CSV and JSON are built into a buffer that is handed to the sink every kFlushBytes,
// so memory is one buffer plus one chunk batch of the store, whatever the run length.
// The .mat writer (MAT v5 through matio, which this build has without HDF5, so no v7.3 append)
// holds one channel column at a time: it streams the run once per channel, 16 passes of about
// 10 ms each for a 75 s run, instead of 16 columns at once.
#include "db/export.h"

#include <matio.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <vector>

namespace matbench::db {

namespace {

constexpr std::size_t kFlushBytes = 64 * 1024;

RunRecord require_run(const RunStore& store, std::int64_t id) {
  auto r = store.get_run(id);
  if (!r) throw RunNotFound(id);
  return std::move(*r);
}

//! Buffers output and passes it to the sink in chunks; remembers when the sink gave up.
class Chunker {
 public:
  explicit Chunker(const Sink& sink) : sink_(sink) { buf_.reserve(kFlushBytes + 4096); }
  std::string& buf() { return buf_; }
  //! false once the sink refused a chunk.
  bool maybe_flush() { return buf_.size() < kFlushBytes || flush(); }
  bool flush() {
    if (!ok_) return false;
    if (!buf_.empty()) ok_ = sink_(buf_);
    buf_.clear();
    return ok_;
  }

 private:
  const Sink& sink_;
  std::string buf_;
  bool ok_ = true;
};

//! Shortest text that reads back as the same double; JSON has no NaN/inf, so they are null.
void append_json_number(std::string& out, double v) {
  if (!std::isfinite(v)) {
    out += "null";
    return;
  }
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, res.ptr);
}

std::string sequence_name(const RunRecord& r) {
  if (r.sequence.is_object() && r.sequence.contains("name") && r.sequence["name"].is_string())
    return r.sequence["name"].get<std::string>();
  return {};
}

//! The CSV comment block of a stored run: phase names are its sequence's step phases, in order.
core::CsvMeta csv_meta_of(const RunRecord& r) {
  core::CsvMeta m;
  m.run_id = std::to_string(r.id);
  m.strategy = r.strategy;
  m.sequence = sequence_name(r);
  m.seed = r.seed;
  m.status = r.status;
  m.params = r.params.dump();
  if (r.sequence.is_object() && r.sequence.contains("steps") && r.sequence["steps"].is_array())
    for (const auto& st : r.sequence["steps"])
      if (st.is_object() && st.contains("phase") && st["phase"].is_string()) m.phases.push_back(st["phase"].get<std::string>());
  return m;
}

// ---- matio helpers -----------------------------------------------------------------------

struct MatVarDeleter {
  void operator()(matvar_t* v) const { Mat_VarFree(v); }
};
using MatVar = std::unique_ptr<matvar_t, MatVarDeleter>;

struct MatFileCloser {
  void operator()(mat_t* m) const { Mat_Close(m); }
};
using MatFile = std::unique_ptr<mat_t, MatFileCloser>;

[[noreturn]] void mat_fail(const std::string& what, const std::string& path) {
  throw std::runtime_error("export_mat: " + what + " (" + path + ")");
}

//! A 1 x n char array (UTF-8); matio copies the text.
matvar_t* mat_string(const std::string& s) {
  size_t dims[2] = {1, s.size()};
  static char empty = 0;
  matvar_t* v = Mat_VarCreate(nullptr, MAT_C_CHAR, MAT_T_UTF8, 2, dims,
                              s.empty() ? &empty : const_cast<char*>(s.data()), 0);
  if (!v) throw std::runtime_error("export_mat: cannot create a char variable");
  return v;
}

matvar_t* mat_scalar(double x) {
  size_t dims[2] = {1, 1};
  matvar_t* v = Mat_VarCreate(nullptr, MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims, &x, 0);
  if (!v) throw std::runtime_error("export_mat: cannot create a double variable");
  return v;
}

//! A 1 x n cell of strings; the cell owns its elements.
matvar_t* mat_cellstr(const std::vector<std::string>& items) {
  std::vector<matvar_t*> cells;
  try {
    for (const auto& s : items) cells.push_back(mat_string(s));
  } catch (...) {
    for (auto* c : cells) Mat_VarFree(c);
    throw;
  }
  size_t dims[2] = {1, items.size()};
  matvar_t* v = Mat_VarCreate(nullptr, MAT_C_CELL, MAT_T_CELL, 2, dims, cells.data(), 0);
  if (!v) {
    for (auto* c : cells) Mat_VarFree(c);
    throw std::runtime_error("export_mat: cannot create a cell variable");
  }
  return v;
}

void set_field(matvar_t* st, const char* name, matvar_t* value) {
  if (!Mat_VarSetStructFieldByName(st, name, 0, value)) {
    // NULL return means failure only when the field was missing; matio returns the old value
    // (NULL for a fresh struct) on success, so check that the field now holds ours.
    if (Mat_VarGetStructFieldByName(st, name, 0) != value) {
      Mat_VarFree(value);
      throw std::runtime_error(std::string("export_mat: cannot set meta.") + name);
    }
  }
}

}  // namespace

void export_csv(const RunStore& store, std::int64_t id, const SampleRange& range, const Sink& sink) {
  const RunRecord run = require_run(store, id);
  Chunker out(sink);
  out.buf() += core::csv_metadata(csv_meta_of(run)) + core::csv_header();
  store.for_each_sample(id, range, [&](const core::Sample& s) {
    core::append_csv_row(out.buf(), s);
    return out.maybe_flush();
  });
  out.flush();
}

void export_json(const RunStore& store, std::int64_t id, const SampleRange& range,
                 const Sink& sink) {
  require_run(store, id);
  Chunker out(sink);
  std::string& b = out.buf();
  b += "{\"run_id\":" + std::to_string(id) + ",\"states\":[";
  for (std::size_t i = 0; i < core::kRunStateNames.size(); ++i) {
    if (i) b += ',';
    b += '"';
    b += core::kRunStateNames[i];
    b += '"';
  }
  b += "],\"channels\":[";
  for (std::size_t i = 0; i < core::kChannelCount; ++i) {
    if (i) b += ',';
    b += nlohmann::json{{"name", core::kChannels[i].name}, {"unit", core::kChannels[i].unit}}
             .dump();
  }
  b += "],\"samples\":[";
  bool first = true;
  store.for_each_sample(id, range, [&](const core::Sample& s) {
    b += first ? "[" : ",[";
    first = false;
    for (std::size_t i = 0; i < core::kChannelCount; ++i) {
      if (i) b += ',';
      append_json_number(b, s.*(core::kChannels[i].member));
    }
    b += ']';
    return out.maybe_flush();
  });
  b += "]}";
  out.flush();
}

void export_mat(const RunStore& store, std::int64_t id, const SampleRange& range,
                const std::string& path) {
  const RunRecord run = require_run(store, id);
  // Written next to the target and renamed at the end, so `path` is either the old file or the
  // complete new one, never half a file.
  const std::string tmp = path + ".part";
  std::error_code ec;
  std::filesystem::remove(tmp, ec);
  try {
    {
      const std::string header = "MATLAB 5.0 MAT-file, matbench run " + std::to_string(id);
      MatFile mat(Mat_CreateVer(tmp.c_str(), header.c_str(), MAT_FT_MAT5));
      if (!mat) mat_fail("cannot create the file", tmp);

      // The first pass fixes the sample count, so a run still being recorded gives columns of
      // one length: later passes stop at that count.
      std::vector<double> col;
      std::size_t n = 0;
      for (std::size_t c = 0; c < core::kChannelCount; ++c) {
        const auto member = core::kChannels[c].member;
        col.clear();
        store.for_each_sample(id, range, [&](const core::Sample& s) {
          col.push_back(s.*member);
          return c == 0 || col.size() < n;
        });
        if (c == 0) n = col.size();
        if (col.size() != n)
          mat_fail("run " + std::to_string(id) + " changed during the export (channel " +
                       std::string(core::kChannels[c].name) + " has " +
                       std::to_string(col.size()) + " samples, expected " + std::to_string(n) +
                       ")",
                   path);
        const std::string name(core::kChannels[c].name);
        size_t dims[2] = {n, 1};
        static double empty = 0;
        MatVar v(Mat_VarCreate(name.c_str(), MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims,
                               col.empty() ? &empty : col.data(), MAT_F_DONT_COPY_DATA));
        if (!v) mat_fail("cannot create variable " + name, tmp);
        if (Mat_VarWrite(mat.get(), v.get(), MAT_COMPRESSION_NONE) != 0)
          mat_fail("cannot write variable " + name, tmp);
      }

      const char* fields[] = {"run_id", "strategy", "sequence", "status", "channels", "units", "created_at",
                              "seed", "params", "phases", "states", "metrics", "events"};
      size_t one[2] = {1, 1};
      MatVar meta(Mat_VarCreateStruct("meta", 2, one, fields, std::size(fields)));
      if (!meta) mat_fail("cannot create the meta struct", tmp);
      std::vector<std::string> names, units;
      for (const auto& ch : core::kChannels) {
        names.emplace_back(ch.name);
        units.emplace_back(ch.unit);
      }
      set_field(meta.get(), "run_id", mat_scalar(static_cast<double>(run.id)));
      set_field(meta.get(), "strategy", mat_string(run.strategy));
      set_field(meta.get(), "sequence", mat_string(sequence_name(run)));
      set_field(meta.get(), "status", mat_string(run.status));
      set_field(meta.get(), "channels", mat_cellstr(names));
      set_field(meta.get(), "units", mat_cellstr(units));
      set_field(meta.get(), "created_at", mat_string(run.created_at));
      // Self-contained like the CSV: seed as text (a uint64 does not fit a double), the effective
      // parameters and the per-phase metrics as JSON text (jsondecode in MATLAB), phase names
      // (index + 1 = phase code + 1) and state names (index = state code + 1).
      const core::CsvMeta cm = csv_meta_of(run);
      std::vector<std::string> states(core::kRunStateNames.begin(), core::kRunStateNames.end());
      set_field(meta.get(), "seed", mat_string(std::to_string(run.seed)));
      set_field(meta.get(), "params", mat_string(run.params.dump()));
      set_field(meta.get(), "phases", mat_cellstr(cm.phases));
      set_field(meta.get(), "states", mat_cellstr(states));
      set_field(meta.get(), "metrics", mat_string(run.metrics.dump()));
      set_field(meta.get(), "events", mat_string(store.events(id).dump()));
      if (Mat_VarWrite(mat.get(), meta.get(), MAT_COMPRESSION_NONE) != 0)
        mat_fail("cannot write the meta struct", tmp);
    }  // Mat_Close
    std::filesystem::rename(tmp, path);
  } catch (...) {
    std::filesystem::remove(tmp, ec);
    throw;
  }
}

}  // namespace matbench::db
