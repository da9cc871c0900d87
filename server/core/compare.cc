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

std::string index_field(const std::string& base, std::size_t i) { return base + "[" + std::to_string(i) + "]"; }

//! Checks an entry's own parameters by building its run config (names and ranges against the
//! strategy and the slip block); errors name "params.<label>.<name>".
void validate_entry_params(const CompareEntry& e) {
  if (e.params.empty()) return;
  json p = json::object();
  for (const auto& [n, v] : e.params) p[n] = v;
  try {
    run_config_from_json({{"strategy", e.strategy}, {"params", p}, {"sequence", "paper-sim"}});
  } catch (const ParamError& err) {
    const std::string f = err.field().rfind("params.", 0) == 0 ? err.field().substr(7) : err.field();
    std::string what = err.what();
    if (what.rfind("params.", 0) == 0) what = what.substr(7);
    throw ParamError("params." + e.label + "." + f, "params." + e.label + "." + what +
                                                        (e.label != e.strategy ? " (strategy " + e.strategy + ")" : ""));
  }
}

bool has_preset(const control::StrategyInfo& s, const std::string& preset) {
  for (const auto& p : s.presets)
    if (p.name == preset) return true;
  return false;
}

}  // namespace

std::vector<CompareEntry> entries_of(const CompareRequest& req) {
  if (!req.entries.empty()) return req.entries;
  std::vector<CompareEntry> out;
  if (req.strategies.empty()) {
    // Every strategy that has the preset: `--preset paper` compares the paper's five and leaves
    // out es, which is not in the paper (a listed strategy without it is refused by compare()).
    for (const auto& s : control::strategies())
      if (has_preset(s, req.preset)) out.push_back({s.id, s.id, {}});
  } else {
    for (const auto& id : req.strategies) out.push_back({id, id, {}});
  }
  return out;
}

RunConfig config_for(const CompareRequest& req, const std::string& label, std::uint64_t seed) {
  const auto entries = entries_of(req);
  const CompareEntry* entry = nullptr;
  for (const auto& e : entries)
    if (e.label == label) entry = &e;
  const std::string id = entry ? entry->strategy : label;
  const auto* info = control::find_strategy(id);
  if (!info) throw ParamError("strategies", "strategies: unknown strategy '" + id + "'");
  RunConfig c = req.base;
  c.strategy = id;
  c.seed = seed;
  c.preset = req.preset;
  // Each strategy's own data only (so its effective config records nothing it does not use).
  if (id != "flc") c.extras.flc_rules.reset();
  if (id != "constant") c.extras.v_slip_ref_table.reset();
  // The preset's values first, then the shared parameters that are its own, then the entry's.
  c.params = control::preset_values(id, req.preset);
  for (auto& nv : control::params_for(id, req.base.params)) c.params.push_back(std::move(nv));
  if (entry)
    for (const auto& nv : entry->params) c.params.push_back(nv);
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
  // The preset applies per compared strategy (config_for), not to the base. Parameters may
  // belong to any of the compared strategies: compare() checks each name against them, so the
  // base config is validated without them. The rule base applies to the FLC runs only, the
  // slip-speed table to constant slip's.
  for (const char* k : {"strategies", "seeds", "threads", "params", "runs", "store_runs", "preset"})
    base.erase(std::string(k));
  const bool has_rules = base.contains("flc_rules") && !base["flc_rules"].is_null();
  const bool has_table = base.contains("v_slip_ref_table") && !base["v_slip_ref_table"].is_null();
  base.erase("flc_rules");
  base.erase("v_slip_ref_table");
  base["strategy"] = "constant";
  r.base = run_config_from_json(base);
  r.base.params.clear();
  if (has_rules) r.base.extras.flc_rules = parse_flc_rules_field(j["flc_rules"]);
  if (has_table) r.base.extras.v_slip_ref_table = parse_v_slip_ref_table_field(j["v_slip_ref_table"]);
  if (j.contains("preset")) {
    if (!j["preset"].is_string()) throw ParamError("preset", "preset: must be a string (\"default\" or \"paper\")");
    r.preset = j["preset"].get<std::string>();
    check_preset_name(r.preset);
  }
  if (j.contains("strategies")) {
    const json& s = j["strategies"];
    if (!s.is_array() || s.empty())
      throw ParamError("strategies", "strategies: must be a non-empty array of ids or {\"strategy\", \"label\", \"params\"}");
    for (std::size_t i = 0; i < s.size(); ++i) {
      const std::string f = index_field("strategies", i);
      CompareEntry e;
      if (s[i].is_object()) {
        for (const auto& [k, v] : s[i].items())
          if (k != "strategy" && k != "label" && k != "params")
            throw ParamError(f + "." + k, f + ": unknown field '" + k + "' (known: strategy, label, params)");
        if (!s[i].contains("strategy") || !s[i]["strategy"].is_string())
          throw ParamError(f + ".strategy", f + ".strategy: must be a strategy id");
        e.strategy = s[i]["strategy"].get<std::string>();
        if (s[i].contains("label")) {
          if (!s[i]["label"].is_string() || s[i]["label"].get<std::string>().empty() ||
              s[i]["label"].get<std::string>().size() > 64)
            throw ParamError(f + ".label", f + ".label: must be a non-empty string of at most 64 characters");
          e.label = s[i]["label"].get<std::string>();
        }
        if (s[i].contains("params")) {
          try {
            e.params = parse_param_values(s[i]["params"]);
          } catch (const ParamError& err) {
            throw ParamError(f + "." + err.field(), f + "." + err.what());
          }
        }
      } else if (s[i].is_string()) {
        e.strategy = s[i].get<std::string>();
      }
      if (!control::find_strategy(e.strategy)) {
        std::string known;
        for (const auto& x : control::strategies()) known += (known.empty() ? "" : ", ") + x.id;
        throw ParamError(f, f + ": unknown strategy " + brief_json(s[i].is_object() ? s[i]["strategy"] : s[i]) +
                                " (known: " + known + ")");
      }
      if (e.label.empty()) e.label = e.strategy;
      r.entries.push_back(std::move(e));
    }
  }
  if (j.contains("params")) {
    const json& p = j["params"];
    if (!p.is_object())
      throw ParamError("params", "params: must be an object of {\"name\": number} or {\"label\": {\"name\": number}}");
    if (r.entries.empty())  // per-strategy parameters without a list: every strategy
      r.entries = entries_of(r);
    for (const auto& [k, v] : p.items()) {
      if (!v.is_object()) {
        for (auto& nv : parse_param_values(json{{k, v}})) r.base.params.push_back(std::move(nv));
        continue;
      }
      // {"sg": {"alpha": 0.02}}: an entry's label, or a strategy id (every entry of it).
      bool used = false;
      for (auto& e : r.entries) {
        if (e.label != k && (e.strategy != k || std::any_of(r.entries.begin(), r.entries.end(),
                                                             [&](const CompareEntry& x) { return x.label == k; })))
          continue;
        try {
          for (auto& nv : parse_param_values(v)) e.params.push_back(std::move(nv));
        } catch (const ParamError& err) {
          throw ParamError("params." + k + err.field().substr(6), "params." + k + std::string(err.what()).substr(6));
        }
        used = true;
      }
      if (!used) {
        std::string known;
        for (const auto& e : r.entries) known += (known.empty() ? "" : ", ") + e.label;
        throw ParamError("params." + k, "params." + k + ": an object of parameters must be keyed by a compared "
                                        "label or strategy id (known: " + known + ")");
      }
    }
  }
  if (has_rules) {
    bool flc = r.entries.empty();
    for (const auto& e : r.entries) flc = flc || e.strategy == "flc";
    if (!flc) throw ParamError("flc_rules", "flc_rules: given, but 'flc' is not among the compared strategies");
  }
  if (has_table) {
    bool constant = r.entries.empty();
    for (const auto& e : r.entries) constant = constant || e.strategy == "constant";
    if (!constant)
      throw ParamError("v_slip_ref_table", "v_slip_ref_table: given, but 'constant' is not among the compared strategies");
  }
  if (j.contains("seeds")) {
    if (!j["seeds"].is_number_integer() || j["seeds"].get<long long>() < 1 ||
        j["seeds"].get<long long>() > kMaxCompareSeeds)
      throw ParamError("seeds", "seeds: must be an integer in [1, " + std::to_string(kMaxCompareSeeds) + "], got " +
                                    brief_json(j["seeds"]));
    r.seeds = j["seeds"].get<int>();
  }
  return r;
}

json compare(const CompareRequest& req_in, const CompareHooks& hooks) {
  CompareRequest req = req_in;
  req.entries = entries_of(req_in);
  if (req.seeds < 1 || req.seeds > kMaxCompareSeeds)
    throw ParamError("seeds", "seeds: must be in [1, " + std::to_string(kMaxCompareSeeds) + "]");
  if (req.entries.empty())
    throw ParamError("preset", "preset: no strategy has a preset '" + req.preset + "'");
  // A listed strategy must have the preset (e.g. es has no "paper": it is not in the paper).
  for (const auto& e : req.entries) (void)control::preset_values(e.strategy, req.preset);
  if (req.threads < 0) throw ParamError("threads", "threads: must be >= 0 (0 = one per core)");
  for (std::size_t i = 0; i < req.entries.size(); ++i)
    for (std::size_t k = 0; k < i; ++k)
      if (req.entries[i].label == req.entries[k].label)
        throw ParamError(index_field("strategies", i),
                         index_field("strategies", i) + ": '" + req.entries[i].label +
                             "' is listed twice (give the second one its own \"label\")");

  // Every shared parameter must be known to the slip block or one of the compared strategies.
  for (const auto& [n, v] : req.base.params) {
    control::SlipControlConfig probe;
    bool known = probe.set(n, v);  // also range-checks block parameters
    for (const auto& e : req.entries) {
      if (const auto* info = control::find_strategy(e.strategy))
        for (const auto& p : info->params) known = known || p.name == n;
    }
    if (!known)
      throw ParamError("params." + n, "params." + n + ": not a parameter of the slip controller or of any of the compared strategies");
  }
  for (const auto& e : req.entries) validate_entry_params(e);

  // One job per (entry, seed). Shared parameters apply to a strategy only if it (or the slip
  // block) knows them, so one request can tune several strategies; an entry's own go on top.
  struct Job {
    std::size_t entry = 0;
    int k = 0;
    RunConfig cfg;
    RunResult result;
    std::function<void(const Sample&)> sink;
  };
  std::vector<Job> jobs;
  for (std::size_t e = 0; e < req.entries.size(); ++e) {
    for (int k = 0; k < req.seeds; ++k) {
      Job job;
      job.entry = e;
      job.k = k;
      job.cfg = config_for(req, req.entries[e].label, req.base.seed + static_cast<std::uint64_t>(k));
      jobs.push_back(std::move(job));
    }
  }
  // In request order, so a stored history reads like the table.
  if (hooks.on_start)
    for (auto& job : jobs) job.sink = hooks.on_start(job.entry, job.k, job.cfg);
  unsigned threads = req.threads > 0 ? static_cast<unsigned>(req.threads) : std::thread::hardware_concurrency();
  threads = std::max(1u, std::min<unsigned>(threads, static_cast<unsigned>(jobs.size())));
  std::atomic<std::size_t> next{0};
  std::mutex mu;
  std::size_t done = 0;
  std::exception_ptr error;
  auto worker = [&] {
    for (std::size_t i = next++; i < jobs.size(); i = next++) {
      try {
        jobs[i].result = run_simulated(jobs[i].cfg, jobs[i].sink);
        if (hooks.on_end) hooks.on_end(jobs[i].entry, jobs[i].k, jobs[i].cfg, jobs[i].result);
      } catch (...) {
        std::lock_guard lk(mu);
        if (!error) error = std::current_exception();
      }
      std::lock_guard lk(mu);
      ++done;
      if (hooks.on_progress) hooks.on_progress(done, jobs.size());
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);

  json results = json::array();
  std::size_t j0 = 0;
  for (const auto& entry : req.entries) {
    json r = {{"label", entry.label}, {"strategy", entry.strategy}, {"preset", req.preset},
            {"params", to_json(jobs[j0].cfg)["params"]}};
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
  return {{"kind", "strategies"}, {"sequence", req.base.sequence.name}, {"seeds", req.seeds},
          {"seed", req.base.seed}, {"preset", req.preset}, {"results", results}};
}

json compare_stored(const std::vector<StoredRun>& runs) {
  if (runs.size() < 2)
    throw ParamError("runs", "runs: give at least two run ids to compare, got " + std::to_string(runs.size()));
  std::vector<std::string> common;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const StoredRun& r = runs[i];
    const std::string f = index_field("runs", i);
    for (std::size_t k = 0; k < i; ++k)
      if (runs[k].id == r.id) throw ParamError(f, f + ": run " + std::to_string(r.id) + " is listed twice");
    if (r.status == "queued" || r.status == "running")
      throw ParamError(f, f + ": run " + std::to_string(r.id) + " is " + r.status + ": it has no metrics yet");
    if (!r.phases.is_array() || r.phases.empty())
      throw ParamError(f, f + ": run " + std::to_string(r.id) + " (" + r.status +
                              ") has no metrics phases: nothing to compare");
    std::vector<std::string> names;
    for (const auto& p : r.phases) names.push_back(p.value("name", ""));
    if (i == 0) {
      common = names;
      continue;
    }
    std::vector<std::string> kept;
    for (const auto& n : common)
      if (std::find(names.begin(), names.end(), n) != names.end()) kept.push_back(n);
    if (kept.empty())
      throw ParamError(f, f + ": run " + std::to_string(r.id) + " (sequence '" + r.sequence +
                              "') has no phase name in common with the runs before it (sequence '" +
                              runs[0].sequence + "'): phases are compared by name");
    common = kept;
  }
  bool same = true;
  for (const auto& r : runs) same = same && r.sequence == runs[0].sequence;
  json results = json::array();
  for (const auto& r : runs)
    results.push_back({{"label", "run " + std::to_string(r.id)}, {"run_id", r.id}, {"strategy", r.strategy},
                       {"params", r.params}, {"sequence", r.sequence}, {"seed", r.seed}, {"status", r.status},
                       {"phases", r.phases}});
  return {{"kind", "runs"}, {"sequence", same ? json(runs[0].sequence) : json(nullptr)}, {"phases", common},
          {"results", results}};
}

}  // namespace matbench::core
