// SQLite run store.
//
// Sample storage, measured before choosing (75,000 samples = a 75 s run at 1 kHz, 16 channels,
// Release, WAL + synchronous=NORMAL, file after checkpoint; this 2-core shared machine):
//
//   layout                              insert    read back   file
//   one row per sample, 16 REAL cols    220 ms    72 ms       9.75 MB   (1000-sample commits)
//                                       277 ms    73 ms       9.75 MB   ( 100-sample commits)
//   chunk rows, blob of n x 16 float64   55 ms     9 ms       9.64 MB   (1000 samples/chunk)
//                                        98 ms    10 ms       9.68 MB   ( 100 samples/chunk)
//
// Chunks win: 3-4x faster to write, ~8x faster to read, same size, and bit-exact (a REAL column
// turns NaN into NULL, losing the payload). A chunk holds at most kChunkSamples samples; each
// append_samples() call writes its own chunks and never rewrites a committed one, so a crash can
// only lose the transaction in flight. Range queries use t_first/t_last per chunk, then filter
// the samples of the chunks that overlap.
#include "db/run_store.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <mutex>
#include <stdexcept>

#include "db/migrations.h"
#include "db/retention.h"
#include "db/sample_codec.h"
#include "db/sqlite.h"

namespace matbench::db {

namespace {

constexpr std::size_t kChunkSamples = 1000;
constexpr const char* kInterruptedReason = "server stopped during the run";
constexpr const char* kRunColumns =
    "id, strategy, params, sequence, rig, pace, seed, status, reason, created_at, ended_at, "
    "metrics, sample_count, source, verdict, specimen, operator, notes, tags, keep";

std::string iso8601_at(std::chrono::system_clock::time_point now) {
  using namespace std::chrono;
  const auto ms = duration_cast<milliseconds>(now.time_since_epoch()).count() % 1000;
  const std::time_t tt = system_clock::to_time_t(now);
  std::tm tm{};
  gmtime_r(&tt, &tm);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(ms));
  return buf;
}

std::string now_iso8601() { return iso8601_at(std::chrono::system_clock::now()); }

bool is_valid_status(const std::string& s) {
  for (const char* k : {kStatusQueued, kStatusRunning, kStatusCompleted, kStatusAborted,
                        kStatusFaulted, kStatusInterrupted})
    if (s == k) return true;
  return false;
}

bool is_terminal_status(const std::string& s) {
  return s != kStatusQueued && s != kStatusRunning;
}

void require_status(const std::string& s) {
  if (!is_valid_status(s))
    throw std::invalid_argument("run store: unknown status \"" + s +
                                "\" (queued, running, completed, aborted, faulted, interrupted)");
}

void require_verdict(const std::string& v) {
  if (!v.empty() && v != kVerdictPass && v != kVerdictFail && v != kVerdictNotMeasured)
    throw std::invalid_argument("run store: unknown verdict \"" + v + "\" (pass, fail, not_measured)");
}

nlohmann::json parse_json(const std::string& text, const char* column, std::int64_t id) {
  try {
    return nlohmann::json::parse(text);
  } catch (const std::exception& e) {
    throw std::runtime_error("run store: run " + std::to_string(id) + " column " + column +
                             " is not valid JSON: " + e.what());
  }
}

RunRecord read_run(const sqlite::Statement& st) {
  RunRecord r;
  r.id = st.get_int(0);
  r.strategy = st.get_text(1);
  r.params = parse_json(st.get_text(2), "params", r.id);
  r.sequence = parse_json(st.get_text(3), "sequence", r.id);
  r.rig = parse_json(st.get_text(4), "rig", r.id);
  r.pace = st.get_text(5);
  r.seed = static_cast<std::uint64_t>(st.get_int(6));  // stored as the same 64 bits
  r.status = st.get_text(7);
  r.reason = st.get_text(8);
  r.created_at = st.get_text(9);
  r.ended_at = st.get_text(10);
  r.metrics = parse_json(st.get_text(11), "metrics", r.id);
  r.sample_count = st.get_int(12);
  r.source = st.get_text(13);
  r.verdict = st.get_text(14);
  r.specimen = st.get_text(15);
  r.operator_name = st.get_text(16);
  r.notes = st.get_text(17);
  r.tags = parse_json(st.get_text(18), "tags", r.id);
  r.keep = st.get_int(19) != 0;
  return r;
}

//! WHERE clause and its bindings for a RunFilter; kept as SQL text so the planner can use the
//! (strategy, status, id) indices.
struct Where {
  std::string sql;
  std::vector<std::string> args;
};

Where where_of(const RunFilter& f) {
  Where w;
  if (!f.strategy.empty()) {
    w.sql += " WHERE strategy = ?";
    w.args.push_back(f.strategy);
  }
  if (!f.status.empty()) {
    w.sql += w.sql.empty() ? " WHERE status = ?" : " AND status = ?";
    w.args.push_back(f.status);
  }
  if (!f.verdict.empty()) {
    w.sql += w.sql.empty() ? " WHERE verdict = ?" : " AND verdict = ?";
    w.args.push_back(f.verdict);
  }
  if (!f.text.empty()) {
    // instr() rather than LIKE: no wildcard characters to escape in what the user typed.
    w.sql += w.sql.empty() ? " WHERE " : " AND ";
    w.sql += "(instr(lower(specimen), lower(?)) OR instr(lower(operator), lower(?)) OR "
             "instr(lower(notes), lower(?)) OR instr(lower(tags), lower(?)))";
    for (int k = 0; k < 4; ++k) w.args.push_back(f.text);
  }
  return w;
}

}  // namespace

struct RunStore::Impl {
  Impl(const std::string& path, StoreOpen mode) : conn(path) {
    // journal_mode cannot change inside a transaction, so it comes before the migrations.
    // ":memory:" answers "memory", which is fine for tests.
    conn.exec("PRAGMA journal_mode = WAL");
    conn.exec("PRAGMA synchronous = NORMAL");
    conn.exec("PRAGMA foreign_keys = ON");
    version = migrate(conn);
    if (mode == StoreOpen::recover) recover_interrupted();
  }

  void recover_interrupted() {
    sqlite::Transaction tx(conn);
    {
      sqlite::Statement sel(conn, "SELECT id FROM runs WHERE status IN ('queued','running') "
                                 "ORDER BY id");
      while (sel.step()) recovered.push_back(sel.get_int(0));
    }
    const std::string now = now_iso8601();
    for (const std::int64_t id : recovered) {
      // The event's t is the last committed sample time, where the recording stops.
      double t_end = 0;
      {
        sqlite::Statement st(conn, "SELECT max(t_last) FROM samples WHERE run_id = ?");
        st.bind(1, id);
        if (st.step() && !st.is_null(0)) t_end = st.get_double(0);
      }
      sqlite::Statement up(conn,
                           "UPDATE runs SET status = 'interrupted', reason = ?, ended_at = ? "
                           "WHERE id = ?");
      up.bind(1, kInterruptedReason).bind(2, now).bind(3, id).run();
      insert_event(id, t_end, "interrupted", {{"reason", kInterruptedReason}}, now);
    }
    tx.commit();
  }

  bool exists(std::int64_t id) {
    sqlite::Statement st(conn, "SELECT 1 FROM runs WHERE id = ?");
    st.bind(1, id);
    return st.step();
  }

  void insert_event(std::int64_t id, double t, const std::string& type,
                    const nlohmann::json& data, const std::string& at) {
    sqlite::Statement st(conn,
                         "INSERT INTO events (run_id, t, type, data, created_at) "
                         "VALUES (?, ?, ?, ?, ?)");
    st.bind(1, id).bind(2, t).bind(3, type).bind(4, data.dump()).bind(5, at).run();
  }

  sqlite::Connection conn;
  int version = 0;
  std::vector<std::int64_t> recovered;
  std::vector<unsigned char> blob;  //!< reused encode buffer (guarded by mu)
  mutable std::mutex mu;
};

RunStore::RunStore(const std::string& path, StoreOpen mode) : impl_(std::make_unique<Impl>(path, mode)) {}
RunStore::~RunStore() = default;

int RunStore::schema_version() const { return impl_->version; }

const std::vector<std::int64_t>& RunStore::recovered() const { return impl_->recovered; }

std::int64_t RunStore::create_run(const RunRecord& r) {
  require_status(r.status);
  if (r.strategy.empty()) throw std::invalid_argument("run store: run strategy is empty");
  std::lock_guard lk(impl_->mu);
  auto& c = impl_->conn;
  sqlite::Statement st(c,
                       "INSERT INTO runs (strategy, params, sequence, rig, pace, seed, status, "
                       "reason, created_at, ended_at, metrics, sample_count, source, verdict, "
                       "specimen, operator, notes, tags) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, 0, ?, ?, ?, ?, ?, ?)");
  st.bind(1, r.strategy)
      .bind(2, r.params.dump())
      .bind(3, r.sequence.dump())
      .bind(4, r.rig.dump())
      .bind(5, r.pace)
      .bind(6, static_cast<std::int64_t>(r.seed))
      .bind(7, r.status)
      .bind(8, r.reason)
      .bind(9, r.created_at.empty() ? now_iso8601() : r.created_at)
      .bind(10, r.ended_at)
      .bind(11, r.metrics.dump())
      .bind(12, r.source)
      .bind(13, r.verdict)
      .bind(14, r.specimen)
      .bind(15, r.operator_name)
      .bind(16, r.notes)
      .bind(17, r.tags.is_array() ? r.tags.dump() : std::string("[]"))
      .run();
  return c.last_insert_rowid();
}

void RunStore::set_status(std::int64_t id, const std::string& status, const std::string& reason) {
  require_status(status);
  std::lock_guard lk(impl_->mu);
  auto& c = impl_->conn;
  // A terminal status stamps the end time once; going back to running clears nothing else.
  sqlite::Statement st(c,
                       "UPDATE runs SET status = ?1, reason = ?2, "
                       "ended_at = CASE WHEN ?3 AND ended_at = '' THEN ?4 ELSE ended_at END "
                       "WHERE id = ?5");
  st.bind(1, status)
      .bind(2, reason)
      .bind(3, static_cast<std::int64_t>(is_terminal_status(status)))
      .bind(4, now_iso8601())
      .bind(5, id)
      .run();
  if (c.changes() == 0) throw RunNotFound(id);
}

void RunStore::append_samples(std::int64_t id, std::span<const core::Sample> samples) {
  if (samples.empty()) return;
  std::lock_guard lk(impl_->mu);
  auto& c = impl_->conn;
  sqlite::Transaction tx(c);
  if (!impl_->exists(id)) throw RunNotFound(id);
  std::int64_t seq = 0;
  {
    sqlite::Statement st(c, "SELECT coalesce(max(seq) + 1, 0) FROM samples WHERE run_id = ?");
    st.bind(1, id);
    if (st.step()) seq = st.get_int(0);
  }
  sqlite::Statement ins(c,
                        "INSERT INTO samples (run_id, seq, t_first, t_last, n, channels, data) "
                        "VALUES (?, ?, ?, ?, ?, ?, ?)");
  for (std::size_t b = 0; b < samples.size(); b += kChunkSamples) {
    const auto chunk = samples.subspan(b, std::min(kChunkSamples, samples.size() - b));
    // t range over the finite times (a NaN t binds as NULL and matches every range).
    double lo = 0, hi = 0;
    bool any = false;
    for (const core::Sample& s : chunk) {
      if (!std::isfinite(s.t)) continue;
      lo = any ? std::min(lo, s.t) : s.t;
      hi = any ? std::max(hi, s.t) : s.t;
      any = true;
    }
    codec::encode(chunk, impl_->blob);
    ins.bind(1, id).bind(2, seq++);
    if (any) {
      ins.bind(3, lo).bind(4, hi);
    } else {
      ins.bind_null(3).bind_null(4);
    }
    ins.bind(5, static_cast<std::int64_t>(chunk.size()))
        .bind(6, static_cast<std::int64_t>(core::kChannelCount))
        .bind_blob(7, impl_->blob)
        .run();
    ins.reset();
  }
  sqlite::Statement up(c, "UPDATE runs SET sample_count = sample_count + ? WHERE id = ?");
  up.bind(1, static_cast<std::int64_t>(samples.size())).bind(2, id).run();
  tx.commit();
}

void RunStore::add_event(std::int64_t id, double t, const std::string& type,
                         const nlohmann::json& data) {
  std::lock_guard lk(impl_->mu);
  sqlite::Transaction tx(impl_->conn);
  if (!impl_->exists(id)) throw RunNotFound(id);
  impl_->insert_event(id, t, type, data, now_iso8601());
  tx.commit();
}

nlohmann::json RunStore::events(std::int64_t id) const {
  std::lock_guard lk(impl_->mu);
  if (!impl_->exists(id)) throw RunNotFound(id);
  sqlite::Statement st(impl_->conn,
                       "SELECT id, t, type, data, created_at FROM events WHERE run_id = ? "
                       "ORDER BY id");
  st.bind(1, id);
  nlohmann::json out = nlohmann::json::array();
  while (st.step()) {
    out.push_back({{"id", st.get_int(0)},
                   {"t", st.is_null(1) ? nlohmann::json() : nlohmann::json(st.get_double(1))},
                   {"type", st.get_text(2)},
                   {"data", parse_json(st.get_text(3), "events.data", id)},
                   {"created_at", st.get_text(4)}});
  }
  return out;
}

namespace {
//! The run row's end: status, reason, metrics, verdict, end time (one UPDATE).
void update_end(sqlite::Connection& c, std::int64_t id, const std::string& status, const std::string& reason,
                const nlohmann::json& metrics, const std::string& verdict, const std::string& now) {
  require_status(status);
  require_verdict(verdict);
  sqlite::Statement st(c,
                       "UPDATE runs SET status = ?, reason = ?, metrics = ?, ended_at = ?, verdict = ? "
                       "WHERE id = ?");
  st.bind(1, status).bind(2, reason).bind(3, metrics.dump()).bind(4, now).bind(5, verdict).bind(6, id);
  st.run();
  if (c.changes() == 0) throw RunNotFound(id);
}
}  // namespace

void RunStore::finish_run(std::int64_t id, const std::string& status, const std::string& reason,
                          const nlohmann::json& metrics, const std::string& verdict) {
  std::lock_guard lk(impl_->mu);
  update_end(impl_->conn, id, status, reason, metrics, verdict, now_iso8601());
}

std::optional<RunRecord> RunStore::get_run(std::int64_t id) const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn,
                       std::string("SELECT ") + kRunColumns + " FROM runs WHERE id = ?");
  st.bind(1, id);
  if (!st.step()) return std::nullopt;
  return read_run(st);
}

void RunStore::end_run(std::int64_t id, const std::string& status, const std::string& reason,
                       const nlohmann::json& metrics, const std::string& verdict, double t_timing,
                       const nlohmann::json& timing, double t_end, const nlohmann::json& run_end) {
  std::lock_guard lk(impl_->mu);
  sqlite::Transaction tx(impl_->conn);
  const std::string now = now_iso8601();
  update_end(impl_->conn, id, status, reason, metrics, verdict, now);
  impl_->insert_event(id, t_timing, "timing", timing, now);
  impl_->insert_event(id, t_end, "run_end", run_end, now);
  tx.commit();
}

void RunStore::set_verdict(std::int64_t id, const std::string& verdict) {
  require_verdict(verdict);
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "UPDATE runs SET verdict = ? WHERE id = ?");
  st.bind(1, verdict).bind(2, id).run();
  if (impl_->conn.changes() == 0) throw RunNotFound(id);
}

void RunStore::update_notes(std::int64_t id, const std::string& notes) {
  std::lock_guard lk(impl_->mu);
  auto& c = impl_->conn;
  sqlite::Transaction tx(c);
  std::string old;
  {
    sqlite::Statement st(c, "SELECT notes FROM runs WHERE id = ?");
    st.bind(1, id);
    if (!st.step()) throw RunNotFound(id);
    old = st.get_text(0);
  }
  sqlite::Statement up(c, "UPDATE runs SET notes = ? WHERE id = ?");
  up.bind(1, notes).bind(2, id).run();
  // The event's t is the end of the recording: the edit comes after the run.
  double t_end = 0;
  {
    sqlite::Statement st(c, "SELECT max(t_last) FROM samples WHERE run_id = ?");
    st.bind(1, id);
    if (st.step() && !st.is_null(0)) t_end = st.get_double(0);
  }
  impl_->insert_event(id, t_end, "notes_edited", {{"old", old}, {"new", notes}}, now_iso8601());
  tx.commit();
}

void RunStore::put_identification(std::int64_t id, const std::string& phase, const nlohmann::json& result) {
  std::lock_guard lk(impl_->mu);
  auto& c = impl_->conn;
  sqlite::Transaction tx(c);
  if (!impl_->exists(id)) throw RunNotFound(id);
  sqlite::Statement st(c,
                       "INSERT INTO identifications (run_id, phase, result, created_at) VALUES (?, ?, ?, ?) "
                       "ON CONFLICT (run_id, phase) DO UPDATE SET result = excluded.result, "
                       "created_at = excluded.created_at");
  st.bind(1, id).bind(2, phase).bind(3, result.dump()).bind(4, now_iso8601()).run();
  tx.commit();
}

nlohmann::json RunStore::identifications(std::int64_t id) const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "SELECT phase, result FROM identifications WHERE run_id = ? ORDER BY rowid");
  st.bind(1, id);
  nlohmann::json out = nlohmann::json::object();
  while (st.step()) out[st.get_text(0)] = parse_json(st.get_text(1), "identifications.result", id);
  return out;
}

std::vector<RunRecord> RunStore::list_runs(const RunFilter& f) const {
  if (f.limit < 0 || f.offset < 0)
    throw std::invalid_argument("run store: limit and offset must be >= 0 (limit = " +
                                std::to_string(f.limit) + ", offset = " +
                                std::to_string(f.offset) + ")");
  const Where w = where_of(f);
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, std::string("SELECT ") + kRunColumns + " FROM runs" + w.sql +
                                        " ORDER BY id DESC LIMIT ? OFFSET ?");
  int i = 1;
  for (const auto& a : w.args) st.bind(i++, a);
  st.bind(i, f.limit);
  st.bind(i + 1, f.offset);
  std::vector<RunRecord> out;
  while (st.step()) out.push_back(read_run(st));
  return out;
}

std::int64_t RunStore::count_runs(const RunFilter& f) const {
  const Where w = where_of(f);
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "SELECT count(*) FROM runs" + w.sql);
  int i = 1;
  for (const auto& a : w.args) st.bind(i++, a);
  return st.step() ? st.get_int(0) : 0;
}

bool RunStore::delete_run(std::int64_t id) {
  std::lock_guard lk(impl_->mu);
  auto& c = impl_->conn;
  sqlite::Statement st(c, "DELETE FROM runs WHERE id = ?");  // samples, events cascade
  st.bind(1, id).run();
  return c.changes() > 0;
}

void RunStore::set_keep(std::int64_t id, bool keep) {
  std::lock_guard lk(impl_->mu);
  set_run_keep(impl_->conn, id, keep);
}

PruneResult RunStore::prune(const PruneOptions& o) { return prune_runs(impl_->conn, o, &impl_->mu); }

void RunStore::for_each_sample(std::int64_t id, const SampleRange& range,
                               const std::function<bool(const core::Sample&)>& fn) const {
  if (range.every < 1)
    throw std::invalid_argument("run store: SampleRange.every must be >= 1 (every = " +
                                std::to_string(range.every) + ")");
  {
    std::lock_guard lk(impl_->mu);
    if (!impl_->exists(id)) throw RunNotFound(id);
  }
  // Keyset pagination over chunks: the lock is held only while one batch of chunks is copied
  // out (about kChunkSamples samples), never while `fn` runs, so a slow consumer (an HTTP
  // download) does not stall the recorder's commits. Memory is one batch, not the run.
  std::int64_t next_seq = 0;
  std::uint64_t index = 0;  // position among the samples inside the range, for `every`
  std::vector<unsigned char> buf;
  std::vector<std::size_t> counts;
  for (;;) {
    buf.clear();
    counts.clear();
    {
      std::lock_guard lk(impl_->mu);
      sqlite::Statement st(impl_->conn,
                           "SELECT seq, n, channels, data FROM samples "
                           "WHERE run_id = ?1 AND seq >= ?2 "
                           "AND (t_first IS NULL OR (t_last >= ?3 AND t_first <= ?4)) "
                           "ORDER BY seq");
      st.bind(1, id).bind(2, next_seq).bind(3, range.from).bind(4, range.to);
      std::size_t total = 0;
      while (total < kChunkSamples && st.step()) {
        const auto n = static_cast<std::size_t>(st.get_int(1));
        if (st.get_int(2) != static_cast<std::int64_t>(core::kChannelCount))
          throw std::runtime_error("run store: run " + std::to_string(id) + " chunk " +
                                   std::to_string(st.get_int(0)) + " has " +
                                   std::to_string(st.get_int(2)) + " channels, expected " +
                                   std::to_string(core::kChannelCount));
        const auto blob = st.get_blob(3);
        if (blob.size() != n * codec::kSampleBytes)
          throw std::runtime_error("run store: run " + std::to_string(id) + " chunk " +
                                   std::to_string(st.get_int(0)) + " is corrupt (" +
                                   std::to_string(blob.size()) + " bytes for " +
                                   std::to_string(n) + " samples)");
        buf.insert(buf.end(), blob.begin(), blob.end());
        counts.push_back(n);
        total += n;
        next_seq = st.get_int(0) + 1;
      }
    }
    if (counts.empty()) return;
    std::size_t off = 0;
    for (const std::size_t n : counts) {
      for (std::size_t i = 0; i < n; ++i) {
        const core::Sample s = codec::decode(buf.data() + off, i);
        // NaN times pass every range: they are never silently dropped from a full export.
        if (s.t < range.from || s.t > range.to) continue;
        if (index++ % static_cast<std::uint64_t>(range.every) != 0) continue;
        if (!fn(s)) return;
      }
      off += n * codec::kSampleBytes;
    }
  }
}

std::int64_t RunStore::create_comparison(const nlohmann::json& request,
                                         const nlohmann::json& result) {
  std::lock_guard lk(impl_->mu);
  auto& c = impl_->conn;
  sqlite::Statement st(c, "INSERT INTO comparisons (created_at, request, result) VALUES (?, ?, ?)");
  st.bind(1, now_iso8601()).bind(2, request.dump()).bind(3, result.dump()).run();
  return c.last_insert_rowid();
}

std::optional<nlohmann::json> RunStore::get_comparison(std::int64_t id) const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn,
                       "SELECT id, created_at, request, result FROM comparisons WHERE id = ?");
  st.bind(1, id);
  if (!st.step()) return std::nullopt;
  return nlohmann::json{{"id", st.get_int(0)},
                        {"created_at", st.get_text(1)},
                        {"request", parse_json(st.get_text(2), "comparisons.request", id)},
                        {"result", parse_json(st.get_text(3), "comparisons.result", id)}};
}

namespace {
constexpr const char* kSweepColumns =
    "id, created_at, dir, spec, jobs, results, missing, status, started_at, updated_at, eta_s";
nlohmann::json read_sweep(const sqlite::Statement& st) {
  const std::int64_t id = st.get_int(0);
  const auto text_or_null = [&](int i) { return st.is_null(i) ? nlohmann::json(nullptr) : nlohmann::json(st.get_text(i)); };
  return {{"id", id},
          {"created_at", st.get_text(1)},
          {"dir", st.get_text(2)},
          {"spec", parse_json(st.get_text(3), "sweeps.spec", id)},
          {"jobs", st.get_int(4)},
          {"results", st.get_int(5)},
          {"done", st.get_int(5)},
          {"missing", st.get_int(6)},
          {"status", st.get_text(7)},
          {"started_at", text_or_null(8)},
          {"updated_at", text_or_null(9)},
          {"eta_s", st.is_null(10) ? nlohmann::json(nullptr) : nlohmann::json(st.get_double(10))}};
}
}  // namespace

nlohmann::json RunStore::list_sweeps(int limit, int offset) const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, std::string("SELECT ") + kSweepColumns +
                                        " FROM sweeps ORDER BY id DESC LIMIT ? OFFSET ?");
  st.bind(1, static_cast<std::int64_t>(limit)).bind(2, static_cast<std::int64_t>(offset));
  nlohmann::json out = nlohmann::json::array();
  while (st.step()) out.push_back(read_sweep(st));
  return out;
}

std::int64_t RunStore::count_sweeps() const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "SELECT count(*) FROM sweeps");
  return st.step() ? st.get_int(0) : 0;
}

std::optional<nlohmann::json> RunStore::get_sweep(std::int64_t id) const {
  std::lock_guard lk(impl_->mu);
  nlohmann::json out;
  {
    sqlite::Statement st(impl_->conn, std::string("SELECT ") + kSweepColumns + " FROM sweeps WHERE id = ?");
    st.bind(1, id);
    if (!st.step()) return std::nullopt;
    out = read_sweep(st);
  }
  sqlite::Statement st(impl_->conn,
                       "SELECT s.job, s.status, s.run_id, r.strategy, r.params, r.seed, r.sequence, r.verdict, "
                       "r.metrics FROM sweep_results s LEFT JOIN runs r ON r.id = s.run_id "
                       "WHERE s.sweep_id = ? ORDER BY s.job");
  st.bind(1, id);
  nlohmann::json points = nlohmann::json::array();
  while (st.step()) {
    nlohmann::json p = {{"job", st.get_int(0)}, {"status", st.get_text(1)}, {"run_id", nullptr}};
    if (!st.is_null(2)) {
      const std::int64_t run = st.get_int(2);
      const nlohmann::json seq = parse_json(st.get_text(6), "sequence", run);
      const std::string verdict = st.get_text(7);
      p["run_id"] = run;
      p["strategy"] = st.get_text(3);
      p["params"] = parse_json(st.get_text(4), "params", run);
      p["seed"] = st.get_int(5);
      p["sequence_name"] = seq.is_object() ? seq.value("name", "") : std::string();
      p["verdict"] = verdict.empty() ? nlohmann::json(nullptr) : nlohmann::json(verdict);
      p["phases"] = parse_json(st.get_text(8), "metrics", run);
    }
    points.push_back(std::move(p));
  }
  out["points"] = std::move(points);
  return out;
}

nlohmann::json RunStore::list_comparisons(int limit, int offset) const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn,
                       "SELECT id, created_at, request, result FROM comparisons ORDER BY id DESC LIMIT ? OFFSET ?");
  st.bind(1, static_cast<std::int64_t>(limit)).bind(2, static_cast<std::int64_t>(offset));
  nlohmann::json out = nlohmann::json::array();
  while (st.step()) {
    const std::int64_t id = st.get_int(0);
    out.push_back({{"id", id},
                   {"created_at", st.get_text(1)},
                   {"request", parse_json(st.get_text(2), "comparisons.request", id)},
                   {"result", parse_json(st.get_text(3), "comparisons.result", id)}});
  }
  return out;
}

std::int64_t RunStore::count_comparisons() const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "SELECT count(*) FROM comparisons");
  st.step();
  return st.get_int(0);
}

bool RunStore::delete_comparison(std::int64_t id) {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "DELETE FROM comparisons WHERE id = ?");
  st.bind(1, id).run();
  return impl_->conn.changes() > 0;
}

std::string RunStore::integrity_check() const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "PRAGMA integrity_check");
  std::string out;
  while (st.step()) {
    if (!out.empty()) out += '\n';
    out += st.get_text(0);
  }
  // Foreign-key violations are not reported by integrity_check; add them.
  sqlite::Statement fk(impl_->conn, "PRAGMA foreign_key_check");
  while (fk.step()) {
    if (out == "ok") out.clear();
    if (!out.empty()) out += '\n';
    out += "foreign key violation in " + fk.get_text(0) + " rowid " + fk.get_text(1);
  }
  return out;
}

std::string iso8601_now() { return now_iso8601(); }

}  // namespace matbench::db
