#include "server/core/json_brief.h"
#include "server/core/compare.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <thread>

namespace matbench::core {

using nlohmann::json;

namespace {
bool has_preset(const control::StrategyInfo& s, const std::string& preset) {
  for (const auto& p : s.presets)
    if (p.name == preset) return true;
  return false;
}
}  // namespace

std::vector<std::string> compared_strategies(const CompareRequest& req) {
  if (!req.strategies.empty()) return req.strategies;
  std::vector<std::string> out;
  for (const auto& s : control::strategies())
    if (has_preset(s, req.preset)) out.push_back(s.id);
  return out;
}

RunConfig config_for(const CompareRequest& req, const std::string& id, std::uint64_t seed) {
  const auto* info = control::find_strategy(id);
  if (!info) throw ParamError("strategies", "strategies: unknown strategy '" + id + "'");
  RunConfig c = req.base;
  c.strategy = id;
  c.seed = seed;
  c.preset = req.preset;
  // Each strategy's own data only (so its effective config records nothing it does not use).
  if (id != "flc") c.extras.flc_rules.reset();
  if (id != "constant") c.extras.v_slip_ref_table.reset();
  // The preset's values first, the request's own on top (later values win).
  c.params = control::preset_values(id, req.preset);
  for (const auto& [n, v] : req.base.params) {
    control::SlipControlConfig probe;
    bool own = false;
    for (const auto& p : info->params) own = own || p.name == n;
    if (own || probe.set(n, v)) c.params.emplace_back(n, v);
  }
  return c;
}

void check_preset_name(const std::string& preset) {
  std::string known;
  for (const auto& s : control::strategies())
    for (const auto& p : s.presets) {
      if (p.name == preset) return;
      if (known.find(p.name) == std::string::npos) known += (known.empty() ? "" : ", ") + p.name;
    }
  throw ParamError("preset", "preset: no strategy has a preset '" + preset + "' (known: " + known + ")");
}

CompareRequest compare_request_from_json(const json& j) {
  if (!j.is_object()) throw ParamError("body", "body: must be a JSON object");
  CompareRequest r;
  json base = j;
  base.erase("strategies");
  base.erase("seeds");
  base.erase("threads");
  // The preset applies per compared strategy (config_for), not to the base.
  base.erase("preset");
  // Parameters may belong to any of the compared strategies: compare() checks each name
  // against them, so the base config is validated without them.
  base.erase("params");
  // The rule base applies to the FLC runs only, the slip-speed table to constant slip's.
  const bool has_rules = base.contains("flc_rules") && !base["flc_rules"].is_null();
  const bool has_table = base.contains("v_slip_ref_table") && !base["v_slip_ref_table"].is_null();
  base.erase("flc_rules");
  base.erase("v_slip_ref_table");
  base["strategy"] = "constant";
  r.base = run_config_from_json(base);
  if (has_rules) r.base.extras.flc_rules = parse_flc_rules_field(j["flc_rules"]);
  if (has_table) r.base.extras.v_slip_ref_table = parse_v_slip_ref_table_field(j["v_slip_ref_table"]);
  if (j.contains("params")) r.base.params = parse_param_values(j["params"]);
  if (j.contains("preset")) {
    if (!j["preset"].is_string()) throw ParamError("preset", "preset: must be a string (\"default\" or \"paper\")");
    r.preset = j["preset"].get<std::string>();
    check_preset_name(r.preset);
  }
  if (j.contains("strategies")) {
    const json& s = j["strategies"];
    if (!s.is_array() || s.empty()) throw ParamError("strategies", "strategies: must be a non-empty array of ids");
    for (std::size_t i = 0; i < s.size(); ++i) {
      if (!s[i].is_string() || !control::find_strategy(s[i].get<std::string>()))
        throw ParamError("strategies[" + std::to_string(i) + "]",
                         "strategies[" + std::to_string(i) + "]: unknown strategy " + brief_json(s[i]));
      r.strategies.push_back(s[i].get<std::string>());
    }
  }
  if (has_rules && !r.strategies.empty() &&
      std::find(r.strategies.begin(), r.strategies.end(), "flc") == r.strategies.end())
    throw ParamError("flc_rules", "flc_rules: given, but 'flc' is not among the compared strategies");
  if (has_table && !r.strategies.empty() &&
      std::find(r.strategies.begin(), r.strategies.end(), "constant") == r.strategies.end())
    throw ParamError("v_slip_ref_table", "v_slip_ref_table: given, but 'constant' is not among the compared strategies");
  if (j.contains("seeds")) {
    if (!j["seeds"].is_number_integer() || j["seeds"].get<long long>() < 1 || j["seeds"].get<long long>() > 1000)
      throw ParamError("seeds", "seeds: must be an integer in [1, 1000], got " + brief_json(j["seeds"]));
    r.seeds = j["seeds"].get<int>();
  }
  return r;
}

json compare(const CompareRequest& req_in,
             const std::function<void(const RunConfig&, const RunResult&)>& on_run) {
  CompareRequest req = req_in;
  req.strategies = compared_strategies(req_in);
  if (req.strategies.empty())
    throw ParamError("preset", "preset: no strategy has a preset '" + req.preset + "'");
  // A listed strategy must have the preset (e.g. es has no "paper": it is not in the paper).
  for (const auto& id : req.strategies) (void)control::preset_values(id, req.preset);
  if (req.seeds < 1) throw ParamError("seeds", "seeds: must be >= 1");
  if (req.threads < 0) throw ParamError("threads", "threads: must be >= 0 (0 = one per core)");
  for (std::size_t i = 0; i < req.strategies.size(); ++i)
    for (std::size_t k = 0; k < i; ++k)
      if (req.strategies[i] == req.strategies[k])
        throw ParamError("strategies[" + std::to_string(i) + "]",
                         "strategies[" + std::to_string(i) + "]: '" + req.strategies[i] + "' is listed twice");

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
    for (int k = 0; k < req.seeds; ++k) {
      Job job;
      job.cfg = config_for(req, id, req.base.seed + static_cast<std::uint64_t>(k));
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
    json r = {{"strategy", id}, {"preset", req.preset}};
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
    json alarms = json::array();
    std::string status = "completed";
    for (int k = 0; k < req.seeds; ++k) {
      const auto& res = jobs[j0 + static_cast<std::size_t>(k)].result;
      statuses.push_back(run_state_name(res.state));
      alarms.push_back(alarm_name(res.alarm));
      if (status == "completed" && res.state != RunState::completed) status = run_state_name(res.state);
    }
    r["phases"] = phases;
    r["status"] = status;
    r["statuses"] = statuses;
    r["alarms"] = alarms;
    results.push_back(r);
    j0 += static_cast<std::size_t>(req.seeds);
  }
  return {{"sequence", req.base.sequence.name}, {"seeds", req.seeds}, {"seed", req.base.seed},
          {"preset", req.preset},               {"results", results}};
}

}  // namespace matbench::core
