#include "server/core/compare.h"

#include <atomic>
#include <cmath>
#include <mutex>
#include <thread>

namespace matbench::core {

using nlohmann::json;

CompareRequest compare_request_from_json(const json& j) {
  if (!j.is_object()) throw ParamError("body", "body: must be a JSON object");
  CompareRequest r;
  json base = j;
  base.erase("strategies");
  base.erase("seeds");
  base.erase("threads");
  // Parameters may belong to any of the compared strategies: compare() checks each name
  // against them, so the base config is validated without them.
  base.erase("params");
  if (!base.contains("strategy")) base["strategy"] = "constant";
  r.base = run_config_from_json(base);
  if (j.contains("params")) r.base.params = parse_param_values(j["params"]);
  if (j.contains("strategies")) {
    const json& s = j["strategies"];
    if (!s.is_array() || s.empty()) throw ParamError("strategies", "strategies: must be a non-empty array of ids");
    for (std::size_t i = 0; i < s.size(); ++i) {
      if (!s[i].is_string() || !control::find_strategy(s[i].get<std::string>()))
        throw ParamError("strategies[" + std::to_string(i) + "]",
                         "strategies[" + std::to_string(i) + "]: unknown strategy " + s[i].dump());
      r.strategies.push_back(s[i].get<std::string>());
    }
  }
  if (j.contains("seeds")) {
    if (!j["seeds"].is_number_integer() || j["seeds"].get<long long>() < 1 || j["seeds"].get<long long>() > 1000)
      throw ParamError("seeds", "seeds: must be an integer in [1, 1000], got " + j["seeds"].dump());
    r.seeds = j["seeds"].get<int>();
  }
  return r;
}

json compare(const CompareRequest& req_in,
             const std::function<void(const RunConfig&, const RunResult&)>& on_run) {
  CompareRequest req = req_in;
  if (req.strategies.empty())
    for (const auto& s : control::strategies()) req.strategies.push_back(s.id);
  if (req.seeds < 1) throw ParamError("seeds", "seeds: must be >= 1");

  // Every parameter must be known to the slip block or one of the compared strategies.
  for (const auto& [n, v] : req.base.params) {
    control::SlipControlConfig probe;
    bool known = probe.set(n, v);  // also range-checks block parameters
    for (const auto& id : req.strategies) {
      if (const auto* info = control::find_strategy(id))
        for (const auto& p : info->params) known = known || p.name == n;
    }
    if (!known)
      throw ParamError("params." + n, "params." + n + ": not a parameter of the slip controller or of any of the compared strategies");
  }

  // One job per (strategy, seed). Parameters in base.params apply to a strategy only if it (or
  // the slip block) knows them, so one request can tune several strategies.
  struct Job {
    RunConfig cfg;
    RunResult result;
  };
  std::vector<Job> jobs;
  for (const auto& id : req.strategies) {
    const auto* info = control::find_strategy(id);
    if (!info) throw ParamError("strategies", "strategies: unknown strategy '" + id + "'");
    for (int k = 0; k < req.seeds; ++k) {
      Job job;
      job.cfg = req.base;
      job.cfg.strategy = id;
      job.cfg.seed = req.base.seed + static_cast<std::uint64_t>(k);
      job.cfg.params.clear();
      control::SlipControlConfig probe;
      for (const auto& [n, v] : req.base.params) {
        bool own = false;
        for (const auto& p : info->params) own = own || p.name == n;
        if (own || probe.set(n, v)) job.cfg.params.emplace_back(n, v);
      }
      jobs.push_back(std::move(job));
    }
  }
  unsigned threads = req.threads > 0 ? static_cast<unsigned>(req.threads) : std::thread::hardware_concurrency();
  threads = std::max(1u, std::min<unsigned>(threads, static_cast<unsigned>(jobs.size())));
  std::atomic<std::size_t> next{0};
  std::mutex mu;
  std::exception_ptr error;
  auto worker = [&] {
    for (std::size_t i = next++; i < jobs.size(); i = next++) {
      try {
        jobs[i].result = run_simulated(jobs[i].cfg);
      } catch (...) {
        std::lock_guard lk(mu);
        if (!error) error = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  if (on_run)  // in request order, so a stored history reads like the table
    for (const auto& job : jobs) on_run(job.cfg, job.result);

  json results = json::array();
  std::size_t j0 = 0;
  for (const auto& id : req.strategies) {
    json r = {{"strategy", id}};
    // Per-seed status, then the phases: mean over seeds (and the spread when K > 1).
    json statuses = json::array();
    const auto& first = jobs[j0].result.phases;
    json phases = json::array();
    for (std::size_t p = 0; p < first.size(); ++p) {
      json ph = to_json(first[p]);
      for (const auto& field : kMetricFields) {
        const char* f = field.name;
        double sum = 0, sum2 = 0;
        int n = 0, missing = 0;
        for (int k = 0; k < req.seeds; ++k) {
          const double x = jobs[j0 + static_cast<std::size_t>(k)].result.phases[p].*(field.member);
          if (std::isfinite(x)) {
            sum += x;
            sum2 += x * x;
            ++n;
          } else {
            ++missing;
          }
        }
        ph[f] = n > 0 ? json(sum / n) : json(nullptr);
        if (req.seeds > 1) {
          ph[std::string(f) + "_std"] =
              n > 1 ? json(std::sqrt(std::max(0.0, (sum2 - sum * sum / n) / (n - 1)))) : json(nullptr);
          if (missing) ph[std::string(f) + "_missing"] = missing;
        }
      }
      phases.push_back(ph);
    }
    for (int k = 0; k < req.seeds; ++k)
      statuses.push_back(run_state_name(jobs[j0 + static_cast<std::size_t>(k)].result.state));
    r["phases"] = phases;
    r["status"] = req.seeds == 1 ? json(statuses[0]) : statuses;
    results.push_back(r);
    j0 += static_cast<std::size_t>(req.seeds);
  }
  return {{"sequence", req.base.sequence.name}, {"seeds", req.seeds}, {"seed", req.base.seed}, {"results", results}};
}

}  // namespace matbench::core
