#pragma once
// SQLite run store: every run, its parameters, sequence, status, metrics, events and samples.
// Schema versioned with forward migrations (db/migrations.cc), WAL journal. Thread-safe: one
// connection guarded by a mutex (SQLite serialises writers anyway); the recorder batches.
//
// Crash safety: samples are committed in batches; a run left `queued` or `running` by a crash
// or kill is marked `interrupted` by recover_interrupted() (called by the constructor), keeping
// every sample committed before the crash.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "server/core/sample.h"

namespace matbench::db {

//! Run status values, exactly as REST reports them.
inline constexpr const char* kStatusQueued = "queued";
inline constexpr const char* kStatusRunning = "running";
inline constexpr const char* kStatusCompleted = "completed";
inline constexpr const char* kStatusAborted = "aborted";
inline constexpr const char* kStatusFaulted = "faulted";
inline constexpr const char* kStatusInterrupted = "interrupted";

//! Thrown by calls that need an existing run (set_status, append_samples, add_event,
//! finish_run, events, for_each_sample) when there is none: REST maps it to 404.
class RunNotFound : public std::out_of_range {
 public:
  explicit RunNotFound(std::int64_t id)
      : std::out_of_range("run " + std::to_string(id) + " not found"), id_(id) {}
  std::int64_t id() const { return id_; }

 private:
  std::int64_t id_;
};

struct RunRecord {
  std::int64_t id = 0;
  std::string strategy;
  nlohmann::json params = nlohmann::json::object();    //!< effective parameter values
  nlohmann::json sequence = nlohmann::json::object();  //!< the full sequence object
  nlohmann::json rig = nlohmann::json::object();       //!< rig kind and overrides
  std::string pace = "fast";                           //!< "realtime" | "fast"
  std::uint64_t seed = 1;
  std::string status = kStatusQueued;
  std::string reason;             //!< why aborted/faulted/interrupted ("" otherwise)
  std::string created_at;         //!< ISO 8601 UTC
  std::string ended_at;           //!< ISO 8601 UTC or ""
  nlohmann::json metrics = nlohmann::json::array();  //!< [PhaseMetrics json ...]
  std::int64_t sample_count = 0;
  std::string source = "server";  //!< "server" | "cli" | "comparison"
  // Test record and verdict (schema v2).
  std::string verdict;   //!< "" (no criteria / not ended) | "pass" | "fail" | "not_measured"
  std::string specimen;  //!< wheel/roller pair id
  std::string operator_name;  //!< who ran the test (JSON/REST field "operator")
  std::string notes;
  nlohmann::json tags = nlohmann::json::array();  //!< [string, ...]
  bool keep = false;  //!< never pruned (schema v5)
};

//! Verdict values, exactly as REST reports them.
inline constexpr const char* kVerdictPass = "pass";
inline constexpr const char* kVerdictFail = "fail";
inline constexpr const char* kVerdictNotMeasured = "not_measured";

struct RunFilter {
  int limit = 50;
  int offset = 0;
  std::string strategy;  //!< "" = any
  std::string status;    //!< "" = any
  std::string verdict;   //!< "" = any; else pass | fail | not_measured
  std::string text;      //!< "" = any; else a substring of specimen, operator, notes or a tag
};

//! What `matbench prune` deletes: runs created more than older_than_days ago that are not
//! marked keep and not queued or running (and, with keep_tagged, have no tag).
struct PruneOptions {
  double older_than_days = 0;  //!< [days] >= 0
  bool keep_tagged = false;
  bool dry_run = false;        //!< only list what would go
};

struct PruneResult {
  std::vector<std::int64_t> runs;  //!< ids deleted (or, dry run, that would be), ascending
  std::int64_t samples = 0;        //!< their samples
};

struct SampleRange {
  double from = -1e300;  //!< [s] inclusive
  double to = 1e300;     //!< [s] inclusive
  int every = 1;         //!< keep every n-th sample (>= 1)
};

//! Now as ISO-8601 UTC with milliseconds ("2026-12-15T09:30:00.123Z"): every stored time.
std::string iso8601_now();

//! What opening a store does to runs left queued or running.
enum class StoreOpen {
  //! Marks them interrupted: only for the process that owns the runs it records (`serve`, at
  //! its start), since they cannot still be going on.
  recover,
  //! Leaves them alone: every other process (`identify`, `report`, `run --db`, `compare --db`,
  //! `sweep`), which may open the store of a live server whose run is going on right now.
  shared,
};

class RunStore {
 public:
  //! Opens (creating) the database, applies migrations, enables WAL and, with
  //! StoreOpen::recover, marks runs left queued/running interrupted. ":memory:" works for tests.
  //! Throws std::runtime_error with SQLite's message on failure.
  explicit RunStore(const std::string& path, StoreOpen mode = StoreOpen::recover);
  ~RunStore();
  RunStore(const RunStore&) = delete;
  RunStore& operator=(const RunStore&) = delete;

  int schema_version() const;
  //! Ids of runs marked interrupted at open.
  const std::vector<std::int64_t>& recovered() const;

  //! Inserts a run (id assigned) and returns its id.
  std::int64_t create_run(const RunRecord& r);
  void set_status(std::int64_t id, const std::string& status, const std::string& reason = {});
  //! Appends samples in one transaction.
  void append_samples(std::int64_t id, std::span<const core::Sample> samples);
  //! Records an event (state change, phase change, alarm, run end).
  void add_event(std::int64_t id, double t, const std::string& type, const nlohmann::json& data);
  //! [{"id", "t", "type", "data", "created_at"}, ...] in insertion order.
  nlohmann::json events(std::int64_t id) const;
  //! Final status, reason, metrics, verdict ("", pass, fail, not_measured) and end time, in
  //! one update.
  void finish_run(std::int64_t id, const std::string& status, const std::string& reason,
                  const nlohmann::json& metrics, const std::string& verdict = "");

  std::optional<RunRecord> get_run(std::int64_t id) const;

  //! The end of a run in one transaction: final status, reason, metrics, verdict and end time,
  //! then its `timing` event and its `run_end` event. A reader that sees the final status also
  //! sees both events; a failure (full disk) leaves none of it, for the caller to retry.
  void end_run(std::int64_t id, const std::string& status, const std::string& reason, const nlohmann::json& metrics,
               const std::string& verdict, double t_timing, const nlohmann::json& timing, double t_end,
               const nlohmann::json& run_end);
  //! Sets the overall verdict ("", pass, fail, not_measured; anything else throws).
  void set_verdict(std::int64_t id, const std::string& verdict);
  //! Replaces the notes and records the edit as a "notes_edited" event {"old", "new"}.
  void update_notes(std::int64_t id, const std::string& notes);
  //! Stores (replacing) the identification of one phase of a run.
  void put_identification(std::int64_t id, const std::string& phase, const nlohmann::json& result);
  //! {"phase": result, ...} of a run (empty object when none).
  nlohmann::json identifications(std::int64_t id) const;
  //! Newest first.
  std::vector<RunRecord> list_runs(const RunFilter& f = {}) const;
  std::int64_t count_runs(const RunFilter& f = {}) const;
  //! Deletes a run with its samples and events; false if there was none.
  bool delete_run(std::int64_t id);
  //! Marks a run keep (or clears it); throws RunNotFound when there is none.
  void set_keep(std::int64_t id, bool keep);
  //! Deletes old runs with their samples, events and identifications, one transaction per run
  //! (the recorder of a live server is held up for one run at a time). Never a kept, queued or
  //! running run: the condition is checked again in each DELETE. Throws std::invalid_argument
  //! for a negative or non-finite age.
  PruneResult prune(const PruneOptions& o);

  //! Streams the samples of a run in time order without loading them all; the callback returns
  //! false to stop early.
  void for_each_sample(std::int64_t id, const SampleRange& range,
                       const std::function<bool(const core::Sample&)>& fn) const;

  std::int64_t create_comparison(const nlohmann::json& request, const nlohmann::json& result);
  //! {"id", "created_at", "request", "result"} or nullopt.
  std::optional<nlohmann::json> get_comparison(std::int64_t id) const;
  //! Newest first: [{"id", "created_at", "request", "result"}, ...], at most `limit` from `offset`.
  nlohmann::json list_comparisons(int limit = 50, int offset = 0) const;
  std::int64_t count_comparisons() const;
  //! Deletes the comparison record (the runs it made stay in the history); false if none.
  bool delete_comparison(std::int64_t id);

  //! Sweeps stored by `matbench sweep collect --db` (schema v4), newest first:
  //! [{"id", "created_at", "dir", "spec", "jobs", "results", "missing"}].
  nlohmann::json list_sweeps(int limit, int offset) const;
  std::int64_t count_sweeps() const;
  //! One sweep as list_sweeps gives it plus "points", one per stored job in job order:
  //! {"job", "status", "run_id" (null when the job has no run), and of its run "strategy",
  //! "params", "seed", "sequence_name", "verdict", "phases"}; nullopt when there is none.
  std::optional<nlohmann::json> get_sweep(std::int64_t id) const;

  //! "ok" when PRAGMA integrity_check passes.
  std::string integrity_check() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace matbench::db
