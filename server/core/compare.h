#pragma once
// `matbench compare` and REST `POST /comparisons`: every strategy on the same sequence, on the
// simulated rig at fast pace, in parallel over the cores; optionally repeated over K seeds.
#include <nlohmann/json.hpp>

#include <functional>
#include <string>
#include <vector>

#include "server/core/run.h"

namespace matbench::core {

struct CompareRequest {
  std::vector<std::string> strategies;  //!< default: every registered strategy that has `preset`
  std::string preset = "default";       //!< each strategy's preset, applied under base.params
  RunConfig base;                       //!< sequence, rig, seed, params shared by all (its own
                                        //!< strategy and preset are not used)
  int seeds = 1;                        //!< K >= 1: seeds base.seed .. base.seed + K - 1
  int threads = 0;                      //!< 0 = hardware concurrency
};

//! The strategies compare() runs: req.strategies, or when it is empty every registered strategy
//! that has req.preset (so `--preset paper` compares the paper's five and leaves out `es`, which
//! is not in the paper). A listed strategy without the preset is refused by compare().
std::vector<std::string> compared_strategies(const CompareRequest& req);

//! Validates (throws ParamError) and runs. Result:
//! {"sequence": name, "seeds": K, "preset": name,
//!  "results":[{"strategy": id, "preset": name, "status": "completed" when every
//!   seed completed else the first other status, "statuses": [per seed], "alarms": [per seed],
//!   "phases":[{...run fields..., and with K > 1 "<field>_std" spread over seeds}]}]}
//! on_run (optional) gets every run's config and result once all are done, in request order
//! (e.g. to store them).
nlohmann::json compare(const CompareRequest& req,
                       const std::function<void(const RunConfig&, const RunResult&)>& on_run = {});

//! The run of strategy `id` with seed `seed` that compare() makes: base config, that strategy,
//! its preset's values, then only the parameters of base.params that belong to it or to the
//! slip block. Throws ParamError ("preset") when the strategy has no such preset.
RunConfig config_for(const CompareRequest& req, const std::string& id, std::uint64_t seed);

//! Throws ParamError ("preset") unless some strategy has a preset of this name.
void check_preset_name(const std::string& preset);

//! {"sequence":..,"strategies":[..],"preset":"paper","seeds":K,"seed":S, ... RunConfig fields}
//! -> request. An unknown preset is refused naming the field "preset".
CompareRequest compare_request_from_json(const nlohmann::json& j);

}  // namespace matbench::core
