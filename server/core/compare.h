#pragma once
// `matbench compare` and REST `POST /comparisons`: every strategy on the same sequence, on the
// simulated rig at fast pace, in parallel over the cores; optionally repeated over K seeds.
// Entries may carry their own parameters under labels (the same strategy twice: SG alpha 0.02
// against 0.05). compare_stored() sets stored runs side by side instead.
#include <nlohmann/json.hpp>

#include <functional>
#include <string>
#include <vector>

#include "server/core/run.h"

namespace matbench::core {

//! The most seeds one comparison repeats over, for the CLI and REST alike (the server's
//! simulated-time quota, `serve --max-compare-s`, bounds what it accepts further).
inline constexpr int kMaxCompareSeeds = 1000;

//! One column of a comparison: a strategy, with its own parameters, under a label.
struct CompareEntry {
  std::string label;             //!< unique in the request; default: the strategy id
  std::string strategy;
  control::ParamValues params;   //!< applied over the shared ones (base.params)
};

struct CompareRequest {
  std::vector<std::string> strategies;  //!< ids; used when `entries` is empty (default: every
                                        //!< strategy that has `preset`)
  std::vector<CompareEntry> entries;    //!< labelled entries; take precedence over `strategies`
  std::string preset = "default";       //!< each strategy's preset, applied under the params
  RunConfig base;                       //!< sequence, rig, seed, params shared by all (its own
                                        //!< strategy and preset are not used)
  int seeds = 1;                        //!< K in [1, kMaxCompareSeeds]: seeds base.seed .. base.seed + K - 1
  int threads = 0;                      //!< 0 = hardware concurrency
};

//! What a comparison tells its caller while it runs (each optional; all but on_progress are
//! called from worker threads, concurrently for different runs).
struct CompareHooks {
  //! Before run (entry, seed index k) starts: the sink for its samples (empty: none).
  std::function<std::function<void(const Sample&)>(std::size_t entry, int k, const RunConfig&)> on_start;
  //! After it ended.
  std::function<void(std::size_t entry, int k, const RunConfig&, const RunResult&)> on_end;
  //! Runs done of the total, after each one (serialised).
  std::function<void(std::size_t done, std::size_t total)> on_progress;
};

//! Validates (throws ParamError) and runs. Result:
//! {"kind": "strategies", "sequence": name, "seeds": K, "seed": S, "preset": name,
//!  "results":[{"label", "strategy", "preset", "params": {effective values}, "status": "completed" when every seed completed else the first
//!   other status, "statuses": [per seed], "alarms": [per seed],
//!   "phases":[{...run fields..., and with K > 1 "<field>_std" spread over seeds}]}]}
nlohmann::json compare(const CompareRequest& req, const CompareHooks& hooks = {});

//! The entries compare() runs: `entries`, else one per id of `strategies`, else one per strategy
//! that has `preset` (so `--preset paper` compares the paper's five and leaves out es, which is
//! not in the paper; a listed strategy without the preset is refused by compare()).
std::vector<CompareEntry> entries_of(const CompareRequest& req);

//! The run of entry `label` (or strategy id) with seed `seed` that compare() makes: base config,
//! that strategy, its preset's values, the shared parameters that belong to it or to the slip
//! block, then its own. Throws ParamError ("preset") when the strategy has no such preset.
RunConfig config_for(const CompareRequest& req, const std::string& label, std::uint64_t seed);

//! Throws ParamError ("preset") unless some strategy has a preset of this name.
void check_preset_name(const std::string& preset);

//! {"strategies": [id | {"strategy", "label"?, "params"?}, ...], "params": {name: number |
//! label-or-id: {name: number}}, "preset", "sequence", "seeds": K, "seed": S, ... RunConfig fields}
//! -> request. An unknown preset is refused naming the field "preset".
CompareRequest compare_request_from_json(const nlohmann::json& j);

//! A stored run as compare_stored() needs it (the caller reads the store).
struct StoredRun {
  std::int64_t id = 0;
  std::string strategy, status, sequence;  //!< sequence: its name
  std::uint64_t seed = 1;
  nlohmann::json params = nlohmann::json::object();
  nlohmann::json phases = nlohmann::json::array();  //!< the run's metrics
};

//! Stored runs side by side, phase by phase (same sequence or not: phases are matched by name).
//! Refuses (ParamError, field "runs[i]" or "runs") fewer than two runs, a run listed twice, one
//! that has not ended or has no metrics, and runs without a phase name in common. Result:
//! {"kind": "runs", "sequence": the common name or null, "phases": [common names],
//!  "results": [{"label": "run ID", "run_id", "strategy", "params", "sequence", "seed", "status",
//!  "phases"}]}
nlohmann::json compare_stored(const std::vector<StoredRun>& runs);

}  // namespace matbench::core
