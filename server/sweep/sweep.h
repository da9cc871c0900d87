#pragma once
// `matbench sweep`: parameter sweeps over strategies x parameter points x sequences x seeds.
//
// Spec (JSON):
//   {"strategies": ["po", "flc"],
//    "params": {"name": [v, ...] | {"min": a, "max": b}, "flc.k_torque": [...], ...},
//    "sampling": "grid" | "random" | "lhs",   "count": N (random / lhs: points per strategy),
//    "sample_seed": S (random / lhs, default 1),
//    "sequences": ["paper-dry-wet", "path/to/sequence.json", {"battery": {"count": N, "seed": S}}, ...],
//    "seeds": [1, 2, ...]}
// A bare parameter name applies to every listed strategy that has it (or to all of them for a
// slip-block parameter such as kp); "id.name" to strategy id only. grid takes lists only and
// builds each strategy's Cartesian product of its parameters; random draws every coordinate
// independently; lhs (Latin hypercube) gives each of a strategy's parameters `count` strata, one
// point per stratum, in a random pairing. Jobs = per strategy: points x sequences x seeds.
// Everything is validated before a job is written (ParamError naming the field:
// "params.flc.k_torque[2]", "sampling", "count", "sequences[1]", "seeds[0]").
//
// Layout of a sweep directory: spec.json, plan.json ({"jobs": N, "spec": ...}), jobs/NNNNNN.json
// (one self-contained job each: strategy, params, sequence name and definition, seed),
// jobs.txt (their paths, one a line, for GNU parallel and Slurm array tasks), results.jsonl
// (one line per finished job, appended under an exclusive lock), results.csv (collect).
// `{"battery": {"count": N, "seed": S}}` (seed default 1) stands for the N sequences of the seeded
// random curve battery (core::make_battery), labelled "battery-S-0" .. "battery-S-(N-1)".
#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace matbench::sweep {

//! One parameter axis of the spec, as written.
struct Axis {
  std::string key;             //!< as written: "k_torque" or "flc.k_torque"
  std::string strategy;        //!< "" = bare name (every strategy that has it)
  std::string name;            //!< the parameter name
  std::vector<double> values;  //!< a list; empty for a range
  double min = 0, max = 0;     //!< a range (values empty)
};

struct SequenceRef {
  std::string label;           //!< as written (built-in name or path)
  nlohmann::json definition;   //!< the full sequence (core::to_json)
};

struct Spec {
  std::vector<std::string> strategies;
  std::vector<Axis> axes;
  std::string sampling = "grid";
  int count = 0;
  std::uint64_t sample_seed = 1;
  std::vector<SequenceRef> sequences;
  std::vector<std::uint64_t> seeds;
};

//! Parses and validates a spec. `base_dir`: sequence files are looked up relative to it when
//! not found relative to the working directory. Throws ParamError naming the field.
Spec parse_spec(const nlohmann::json& j, const std::filesystem::path& base_dir = {});
Spec load_spec(const std::filesystem::path& file);

struct Job {
  int id = 0;
  std::string strategy;
  std::vector<std::pair<std::string, double>> params;  //!< unqualified names, in axis order
  std::string sequence;        //!< label
  nlohmann::json sequence_def;
  std::uint64_t seed = 1;
};

//! Every job of the spec, in order: strategy, point, sequence, seed.
std::vector<Job> plan_jobs(const Spec& spec);
nlohmann::json to_json(const Job& job);
Job job_from_json(const nlohmann::json& j);

//! Writes spec.json, plan.json, jobs/ and jobs.txt into dir (created). An existing results.jsonl
//! is kept when the spec is the same (a sweep can be resumed) and removed when it differs.
//! Returns the jobs.
std::vector<Job> write_plan(const nlohmann::json& spec_json, const Spec& spec, const std::filesystem::path& dir);

//! Runs one job on the simulated rig at fast pace. Never throws: a job that cannot run gives
//! status "error" and an "error" message. The line: {"job", "strategy", "params", "sequence",
//! "seed", "status", "alarm", "phases": [...as run --json...], "wall_s"}.
nlohmann::json run_job(const Job& job);

//! Appends one line to dir/results.jsonl under an exclusive lock (many processes may append).
void append_result(const std::filesystem::path& dir, const nlohmann::json& line);
//! Number of lines in dir/results.jsonl (progress).
std::size_t count_results(const std::filesystem::path& dir);

struct CollectSummary {
  int jobs = 0;       //!< planned
  int results = 0;    //!< distinct jobs with a result line
  int missing = 0;    //!< planned jobs without one
  int not_completed = 0;  //!< results whose status is not "completed"
  std::int64_t sweep_id = 0;  //!< with a database
};

//! Reads dir/results.jsonl (the last line of a job wins), writes dir/results.csv (one row per
//! job and phase) and, with db_path, stores the sweep in the history: a `sweeps` row, one run
//! per result (source "sweep") and a `sweep_results` row linking them. With `running` (the row
//! `sweep run` wrote when it started: RunningSweep::id) that row is completed instead of a new
//! one added: status "done", or "interrupted" when the run was.
CollectSummary collect(const std::filesystem::path& dir, const std::string& db_path = {}, std::int64_t running = 0,
                       bool interrupted = false);

//! The `sweeps` row of a sweep `matbench sweep run --db` is running (schema v6): written when
//! the run starts (status "running", no job done) so that a server on the same database (WAL,
//! db::StoreOpen::shared) lists it at once, then updated as jobs finish; collect() completes it.
class RunningSweep {
 public:
  //! dir: the planned sweep directory (its plan.json gives the spec); jobs: planned jobs.
  RunningSweep(const std::filesystem::path& dir, const std::string& db_path, int jobs);
  ~RunningSweep();
  RunningSweep(const RunningSweep&) = delete;
  RunningSweep& operator=(const RunningSweep&) = delete;
  std::int64_t id() const { return id_; }
  //! Jobs with a result so far and the estimated time until the last one [s] (nullopt: not
  //! known yet, before the first job ends).
  void progress(int done, std::optional<double> eta_s);
  //! collect() has completed the row. A RunningSweep destroyed before (the executor failed,
  //! an exception) marks its row "interrupted" rather than leave it "running" for ever.
  void collected() { collected_ = true; }

 private:
  bool collected_ = false;
  struct Db;
  std::unique_ptr<Db> db_;
  int jobs_ = 0;
  std::int64_t id_ = 0;
};

}  // namespace matbench::sweep
