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
  std::vector<std::string> strategies;  //!< default: every registered strategy
  RunConfig base;                       //!< sequence, rig, seed, params shared by all
  int seeds = 1;                        //!< K >= 1: seeds base.seed .. base.seed + K - 1
  int threads = 0;                      //!< 0 = hardware concurrency
};

//! Validates (throws ParamError) and runs. Result:
//! {"sequence": name, "seeds": K, "results":[{"strategy": id, "status": "completed" when every
//!   seed completed else the first other status, "statuses": [per seed], "alarms": [per seed],
//!   "phases":[{...run fields..., and with K > 1 "<field>_std" spread over seeds}]}]}
//! on_run (optional) gets every run's config and result once all are done, in request order
//! (e.g. to store them).
nlohmann::json compare(const CompareRequest& req,
                       const std::function<void(const RunConfig&, const RunResult&)>& on_run = {});

//! The run of strategy `id` with seed `seed` that compare() makes: base config, that strategy,
//! and only the parameters that belong to it or to the slip block.
RunConfig config_for(const CompareRequest& req, const std::string& id, std::uint64_t seed);

//! {"sequence":..,"strategies":[..],"seeds":K,"seed":S, ... RunConfig fields} -> request.
CompareRequest compare_request_from_json(const nlohmann::json& j);

}  // namespace matbench::core
