#include "server/sweep/sweep.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <set>
#include <sstream>

#include "control/slip_controller.h"
#include "control/strategy.h"
#include "db/run_store.h"
#include "db/sqlite.h"
#include "server/core/battery.h"
#include "server/core/json_brief.h"
#include "server/core/run.h"

namespace matbench::sweep {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

//! `{"battery": {"count": N, "seed": S}}`: the N sequences of core::make_battery(N, S), the
//! seeded random curve battery (same N and S, same curves), each labelled by its name
//! "battery-S-i". `f` names the entry ("sequences[2]").
std::vector<SequenceRef> battery_source(const json& v, const std::string& f) {
  if (v.size() != 1 || !v.contains("battery") || !v["battery"].is_object())
    throw ParamError(f, f + ": a sequence source object is {\"battery\": {\"count\": N, \"seed\": S}}, got " +
                            core::brief_json(v));
  const json& b = v["battery"];
  for (const auto& [k, x] : b.items())
    if (k != "count" && k != "seed")
      throw ParamError(f + ".battery." + k, f + ".battery: unknown field '" + k + "' (known: count, seed)");
  if (!b.contains("count") || !b["count"].is_number_integer() || b["count"].get<long long>() < 1 ||
      b["count"].get<long long>() > 10000)
    throw ParamError(f + ".battery.count", f + ".battery.count: must be an integer in [1, 10000], got " +
                                               (b.contains("count") ? core::brief_json(b["count"]) : "nothing"));
  std::uint64_t seed = 1;
  if (b.contains("seed")) {
    if (!b["seed"].is_number_integer() || b["seed"].get<long long>() < 0)
      throw ParamError(f + ".battery.seed", f + ".battery.seed: must be a non-negative integer, got " +
                                                core::brief_json(b["seed"]));
    seed = b["seed"].get<std::uint64_t>();
  }
  std::vector<SequenceRef> out;
  for (const auto& c : core::make_battery(b["count"].get<int>(), seed))
    out.push_back({c.sequence.name, core::to_json(c.sequence)});
  return out;
}

//! The slip block's (or its observer's) schema entry for a name, or null.
const ParamSpec* block_spec(std::string_view name) {
  if (const auto* b = control::SlipControlConfig::table().find(name)) return &b->spec;
  if (const auto* b = control::DisturbanceObserverConfig::table().find(name)) return &b->spec;
  return nullptr;
}

const ParamSpec* strategy_spec(const control::StrategyInfo& info, std::string_view name) {
  for (const auto& p : info.params)
    if (p.name == name) return &p;
  return nullptr;
}

//! The spec of `name` for strategy `info` (its own or the slip block's), or null.
const ParamSpec* spec_for(const control::StrategyInfo& info, std::string_view name) {
  if (const auto* s = strategy_spec(info, name)) return s;
  return block_spec(name);
}

double number_at(const json& v, const std::string& field) {
  if (!v.is_number()) throw ParamError(field, field + ": must be a number, got " + v.dump());
  const double x = v.get<double>();
  if (!std::isfinite(x)) throw ParamError(field, field + ": must be finite");
  return x;
}

void check_value(const ParamSpec& s, double v, const std::string& field, const std::string& strategy) {
  if (v < s.min || v > s.max)
    throw ParamError(field, field + " = " + format_number(v) + " is outside [" + format_number(s.min) + ", " +
                                format_number(s.max) + "] " + std::string(s.unit) + " of " + strategy + "." +
                                std::string(s.name));
}

//! Uniform in [0, 1) from 53 random bits (the same on every platform, unlike the std
//! distributions).
double unit(std::mt19937_64& g) { return static_cast<double>(g() >> 11) * 0x1.0p-53; }

}  // namespace

Spec parse_spec(const json& j, const fs::path& base_dir) {
  if (!j.is_object()) throw ParamError("spec", "spec: must be a JSON object");
  static const std::set<std::string> known = {"strategies", "params", "sampling", "count",
                                              "sample_seed", "sequences", "seeds"};
  for (const auto& [k, v] : j.items())
    if (!known.count(k))
      throw ParamError(k, k + ": unknown field (expected strategies, params, sampling, count, sample_seed, "
                          "sequences, seeds)");
  Spec s;
  // strategies
  if (!j.contains("strategies") || !j["strategies"].is_array() || j["strategies"].empty())
    throw ParamError("strategies", "strategies: must be a non-empty array of strategy ids");
  for (std::size_t i = 0; i < j["strategies"].size(); ++i) {
    const json& v = j["strategies"][i];
    const std::string f = "strategies[" + std::to_string(i) + "]";
    if (!v.is_string() || !control::find_strategy(v.get<std::string>()))
      throw ParamError(f, f + ": unknown strategy " + v.dump());
    if (std::find(s.strategies.begin(), s.strategies.end(), v.get<std::string>()) != s.strategies.end())
      throw ParamError(f, f + ": " + v.dump() + " is listed twice");
    s.strategies.push_back(v.get<std::string>());
  }
  // sampling and count
  if (j.contains("sampling")) {
    const json& v = j["sampling"];
    if (!v.is_string() || (v != "grid" && v != "random" && v != "lhs"))
      throw ParamError("sampling", "sampling: must be \"grid\", \"random\" or \"lhs\", got " + v.dump());
    s.sampling = v.get<std::string>();
  }
  if (s.sampling != "grid") {
    if (!j.contains("count") || !j["count"].is_number_integer() || j["count"].get<long long>() < 1 ||
        j["count"].get<long long>() > 100000)
      throw ParamError("count", "count: " + s.sampling + " sampling needs an integer count in [1, 100000], got " +
                                    (j.contains("count") ? j["count"].dump() : std::string("nothing")));
    s.count = j["count"].get<int>();
  } else if (j.contains("count")) {
    throw ParamError("count", "count: only for random or lhs sampling (grid takes every combination)");
  }
  if (j.contains("sample_seed")) {
    if (!j["sample_seed"].is_number_integer() || j["sample_seed"].get<long long>() < 0)
      throw ParamError("sample_seed", "sample_seed: must be a non-negative integer, got " + j["sample_seed"].dump());
    s.sample_seed = j["sample_seed"].get<std::uint64_t>();
  }
  // params
  if (j.contains("params")) {
    if (!j["params"].is_object()) throw ParamError("params", "params: must be an object of name -> list or range");
    for (const auto& [key, v] : j["params"].items()) {
      const std::string f = "params." + key;
      Axis a;
      a.key = key;
      const auto dot = key.find('.');
      if (dot != std::string::npos) {
        a.strategy = key.substr(0, dot);
        a.name = key.substr(dot + 1);
        if (std::find(s.strategies.begin(), s.strategies.end(), a.strategy) == s.strategies.end())
          throw ParamError(f, f + ": strategy '" + a.strategy + "' is not among the listed strategies");
        if (!spec_for(*control::find_strategy(a.strategy), a.name))
          throw ParamError(f, f + ": '" + a.name + "' is not a parameter of " + a.strategy + " or of the slip block");
      } else {
        a.name = key;
        bool any = false;
        for (const auto& id : s.strategies) any = any || spec_for(*control::find_strategy(id), a.name);
        if (!any)
          throw ParamError(f, f + ": not a parameter of the slip block or of any listed strategy");
      }
      if (v.is_array()) {
        if (v.empty()) throw ParamError(f, f + ": the list of values is empty");
        for (std::size_t i = 0; i < v.size(); ++i) a.values.push_back(number_at(v[i], f + "[" + std::to_string(i) + "]"));
      } else if (v.is_object()) {
        for (const auto& [k2, _] : v.items())
          if (k2 != "min" && k2 != "max") throw ParamError(f + "." + k2, f + "." + k2 + ": unknown field (min, max)");
        if (!v.contains("min") || !v.contains("max"))
          throw ParamError(f, f + ": a range needs both min and max");
        a.min = number_at(v["min"], f + ".min");
        a.max = number_at(v["max"], f + ".max");
        if (a.min > a.max)
          throw ParamError(f + ".min", f + ".min = " + format_number(a.min) + " exceeds max = " + format_number(a.max));
        if (s.sampling == "grid")
          throw ParamError(f, f + ": grid sampling takes lists only; use random or lhs for a {min, max} range");
      } else {
        throw ParamError(f, f + ": must be a list of values or {\"min\": a, \"max\": b}, got " + v.dump());
      }
      // Every value must be in range for every strategy the axis applies to.
      for (const auto& id : s.strategies) {
        if (!a.strategy.empty() && a.strategy != id) continue;
        const ParamSpec* ps = spec_for(*control::find_strategy(id), a.name);
        if (!ps) continue;
        if (a.values.empty()) {
          check_value(*ps, a.min, f + ".min", id);
          check_value(*ps, a.max, f + ".max", id);
        } else {
          for (std::size_t i = 0; i < a.values.size(); ++i)
            check_value(*ps, a.values[i], f + "[" + std::to_string(i) + "]", id);
        }
      }
      s.axes.push_back(std::move(a));
    }
    // A bare and a qualified axis for the same strategy and name would be ambiguous.
    for (const auto& id : s.strategies)
      for (std::size_t i = 0; i < s.axes.size(); ++i)
        for (std::size_t k = 0; k < i; ++k) {
          const Axis &x = s.axes[i], &y = s.axes[k];
          const bool xi = x.strategy.empty() || x.strategy == id, yi = y.strategy.empty() || y.strategy == id;
          if (xi && yi && x.name == y.name && spec_for(*control::find_strategy(id), x.name))
            throw ParamError("params." + x.key, "params." + x.key + ": " + id + "." + x.name + " is also set by params." + y.key);
        }
  }
  // sequences
  if (!j.contains("sequences") || !j["sequences"].is_array() || j["sequences"].empty())
    throw ParamError("sequences", "sequences: must be a non-empty array of built-in names or sequence files");
  for (std::size_t i = 0; i < j["sequences"].size(); ++i) {
    const json& v = j["sequences"][i];
    const std::string f = "sequences[" + std::to_string(i) + "]";
    if (v.is_object()) {
      for (auto& ref : battery_source(v, f)) s.sequences.push_back(std::move(ref));
      continue;
    }
    if (!v.is_string() || v.get<std::string>().empty())
      throw ParamError(f, f + ": must be a built-in sequence name or a sequence file, got " + v.dump());
    const std::string label = v.get<std::string>();
    std::string path = label;
    bool builtin = false;
    for (const auto& n : core::builtin_sequence_names()) builtin = builtin || n == label;
    if (!builtin && !fs::exists(path) && !base_dir.empty() && fs::exists(base_dir / label))
      path = (base_dir / label).string();
    if (!builtin && !fs::exists(path))
      throw ParamError(f, f + ": '" + label + "' is neither a built-in sequence (" + [] {
        std::string n;
        for (const auto& x : core::builtin_sequence_names()) n += (n.empty() ? "" : ", ") + x;
        return n;
      }() + ") nor a readable file");
    try {
      s.sequences.push_back({label, core::to_json(core::load_sequence(path))});
    } catch (const ParamError& e) {
      throw ParamError(f + "." + e.field(), f + " ('" + label + "'): " + e.what());
    }
  }
  // seeds
  if (!j.contains("seeds") || !j["seeds"].is_array() || j["seeds"].empty())
    throw ParamError("seeds", "seeds: must be a non-empty array of non-negative integers");
  for (std::size_t i = 0; i < j["seeds"].size(); ++i) {
    const json& v = j["seeds"][i];
    const std::string f = "seeds[" + std::to_string(i) + "]";
    if (!v.is_number_integer() || v.get<long long>() < 0)
      throw ParamError(f, f + ": must be a non-negative integer, got " + v.dump());
    s.seeds.push_back(v.get<std::uint64_t>());
  }
  if (s.sampling == "grid") {
    // Bound the plan before building it: per strategy the product of its list lengths.
    double total = 0;
    for (const auto& id : s.strategies) {
      double pts = 1;
      for (const auto& a : s.axes)
        if ((a.strategy.empty() || a.strategy == id) && spec_for(*control::find_strategy(id), a.name))
          pts *= static_cast<double>(a.values.size());
      total += pts * static_cast<double>(s.sequences.size() * s.seeds.size());
    }
    if (total > 1e6)
      throw ParamError("params", "params: the grid has " + format_number(total) + " jobs, more than 1000000");
  } else if (static_cast<double>(s.count) * s.strategies.size() * s.sequences.size() * s.seeds.size() > 1e6) {
    throw ParamError("count", "count: the sweep would have more than 1000000 jobs");
  }
  return s;
}

Spec load_spec(const fs::path& file) {
  std::ifstream f(file);
  if (!f) throw ParamError("spec", "spec: cannot read '" + file.string() + "'");
  json j;
  try {
    j = json::parse(f);
  } catch (const json::parse_error& e) {
    throw ParamError("spec", "spec '" + file.string() + "': " + e.what());
  }
  return parse_spec(j, file.parent_path());
}

std::vector<Job> plan_jobs(const Spec& spec) {
  std::vector<Job> jobs;
  for (std::size_t si = 0; si < spec.strategies.size(); ++si) {
    const std::string& id = spec.strategies[si];
    const auto& info = *control::find_strategy(id);
    std::vector<const Axis*> dims;
    for (const auto& a : spec.axes)
      if ((a.strategy.empty() || a.strategy == id) && spec_for(info, a.name)) dims.push_back(&a);
    std::vector<std::vector<double>> points;
    if (spec.sampling == "grid") {
      points.emplace_back();
      for (const Axis* a : dims) {
        std::vector<std::vector<double>> next;
        for (const auto& p : points)
          for (double v : a->values) {
            auto q = p;
            q.push_back(v);
            next.push_back(std::move(q));
          }
        points = std::move(next);
      }
    } else {
      // One generator per strategy, so adding a strategy does not move the others' points.
      std::mt19937_64 g(spec.sample_seed * 1000003ULL + si);
      const int n = spec.count;
      points.assign(static_cast<std::size_t>(n), std::vector<double>(dims.size()));
      for (std::size_t d = 0; d < dims.size(); ++d) {
        std::vector<int> strata(static_cast<std::size_t>(n));
        for (int i = 0; i < n; ++i) strata[static_cast<std::size_t>(i)] = i;
        if (spec.sampling == "lhs")
          for (int i = n - 1; i > 0; --i)  // Fisher-Yates with our own uniform draw
            std::swap(strata[static_cast<std::size_t>(i)],
                      strata[static_cast<std::size_t>(std::min<double>(i, std::floor(unit(g) * (i + 1))))]);
        for (int i = 0; i < n; ++i) {
          const double u = spec.sampling == "lhs" ? (strata[static_cast<std::size_t>(i)] + unit(g)) / n : unit(g);
          const Axis& a = *dims[d];
          double v;
          if (!a.values.empty()) {
            const auto k = std::min(a.values.size() - 1, static_cast<std::size_t>(u * a.values.size()));
            v = a.values[k];
          } else {
            v = a.min + u * (a.max - a.min);
          }
          points[static_cast<std::size_t>(i)][d] = v;
        }
      }
    }
    for (const auto& p : points)
      for (const auto& seq : spec.sequences)
        for (const auto seed : spec.seeds) {
          Job j;
          j.id = static_cast<int>(jobs.size());
          j.strategy = id;
          for (std::size_t d = 0; d < dims.size(); ++d) j.params.emplace_back(dims[d]->name, p[d]);
          j.sequence = seq.label;
          j.sequence_def = seq.definition;
          j.seed = seed;
          jobs.push_back(std::move(j));
        }
  }
  return jobs;
}

json to_json(const Job& job) {
  json params = json::object();
  for (const auto& [n, v] : job.params) params[n] = v;
  return {{"job", job.id},        {"strategy", job.strategy}, {"params", params},
          {"sequence", job.sequence}, {"sequence_def", job.sequence_def}, {"seed", job.seed}};
}

Job job_from_json(const json& j) {
  Job job;
  try {
    job.id = j.at("job").get<int>();
    job.strategy = j.at("strategy").get<std::string>();
    for (const auto& [n, v] : j.at("params").items()) job.params.emplace_back(n, v.get<double>());
    job.sequence = j.at("sequence").get<std::string>();
    job.sequence_def = j.at("sequence_def");
    job.seed = j.at("seed").get<std::uint64_t>();
  } catch (const json::exception& e) {
    throw ParamError("job", std::string("job: not a sweep job file (") + e.what() + ")");
  }
  return job;
}

std::vector<Job> write_plan(const json& spec_json, const Spec& spec, const fs::path& dir) {
  std::vector<Job> jobs = plan_jobs(spec);
  // Re-planning the same spec keeps results.jsonl (a sweep can be resumed: collect lists what is
  // missing); another spec in the same directory would mix job numbers, so its results go.
  {
    std::ifstream old(dir / "spec.json");
    json previous;
    if (old) {
      try {
        previous = json::parse(old);
      } catch (const json::parse_error&) {
        previous = nullptr;
      }
      if (previous != spec_json) {
        fs::remove(dir / "results.jsonl");
        fs::remove(dir / "results.csv");
      }
    }
  }
  fs::remove_all(dir / "jobs");  // job files of an earlier, larger plan must not linger
  fs::create_directories(dir / "jobs");
  const fs::path abs = fs::absolute(dir);
  auto write = [](const fs::path& p, const std::string& text) {
    std::ofstream f(p);
    f << text;
    if (!f) throw ParamError("--out", "--out: cannot write '" + p.string() + "'");
  };
  write(dir / "spec.json", spec_json.dump(2) + "\n");
  write(dir / "plan.json", json{{"jobs", jobs.size()}, {"spec", spec_json}}.dump(2) + "\n");
  std::string list;
  for (const auto& job : jobs) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.json", job.id);
    write(dir / "jobs" / name, to_json(job).dump() + "\n");
    list += (abs / "jobs" / name).string() + "\n";
  }
  write(dir / "jobs.txt", list);
  return jobs;
}

json run_job(const Job& job) {
  json params = json::object();
  for (const auto& [n, v] : job.params) params[n] = v;
  json line = {{"job", job.id}, {"strategy", job.strategy}, {"params", params},
               {"sequence", job.sequence}, {"seed", job.seed}};
  const auto t0 = std::chrono::steady_clock::now();
  try {
    core::RunConfig cfg = core::run_config_from_json(
        {{"strategy", job.strategy}, {"params", params}, {"sequence", job.sequence_def}, {"seed", job.seed}});
    const core::RunResult r = core::run_simulated(cfg);
    json phases = json::array();
    for (const auto& m : r.phases) phases.push_back(core::to_json(m));
    line["status"] = core::run_state_name(r.state);
    line["alarm"] = core::alarm_name(r.alarm);
    line["phases"] = phases;
  } catch (const std::exception& e) {
    line["status"] = "error";
    line["error"] = e.what();
    line["phases"] = json::array();
  }
  line["wall_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return line;
}

void append_result(const fs::path& dir, const json& line) {
  const std::string text = line.dump() + "\n";
  const fs::path p = dir / "results.jsonl";
  const int fd = ::open(p.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot append to '" + p.string() + "'");
  ::flock(fd, LOCK_EX);  // one whole line per writer, whatever the file system
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n <= 0) break;
    done += static_cast<std::size_t>(n);
  }
  ::flock(fd, LOCK_UN);
  ::close(fd);
  if (done != text.size()) throw std::runtime_error("short write to '" + p.string() + "'");
}

std::size_t count_results(const fs::path& dir) {
  std::ifstream f(dir / "results.jsonl", std::ios::binary);
  std::size_t n = 0;
  char buf[1 << 16];
  while (f.read(buf, sizeof buf) || f.gcount() > 0) {
    n += static_cast<std::size_t>(std::count(buf, buf + f.gcount(), '\n'));
    if (!f) break;
  }
  return n;
}

namespace {

std::string csv_cell(const json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) {
    std::string s = v.get<std::string>();
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  }
  return v.dump();
}

std::string now_iso() {
  const auto t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return b;
}

}  // namespace

CollectSummary collect(const fs::path& dir, const std::string& db_path, std::int64_t running, bool interrupted) {
  json plan;
  {
    std::ifstream f(dir / "plan.json");
    if (!f) throw ParamError("DIR", "DIR: '" + dir.string() + "' has no plan.json (not a sweep directory)");
    plan = json::parse(f);
  }
  CollectSummary sum;
  sum.jobs = plan.at("jobs").get<int>();
  std::map<int, json> by_job;
  {
    std::ifstream f(dir / "results.jsonl");
    std::string line;
    int lineno = 0;
    while (std::getline(f, line)) {
      ++lineno;
      if (line.empty()) continue;
      json j;
      try {
        j = json::parse(line);
      } catch (const json::parse_error&) {
        std::fprintf(stderr, "sweep collect: results.jsonl line %d is not JSON, skipped\n", lineno);
        continue;
      }
      if (!j.contains("job") || !j["job"].is_number_integer()) continue;
      const int id = j["job"].get<int>();
      if (id < 0 || id >= sum.jobs) continue;
      by_job[id] = std::move(j);  // a re-run job: the last line wins
    }
  }
  sum.results = static_cast<int>(by_job.size());
  sum.missing = sum.jobs - sum.results;
  // CSV: one row per job and phase; parameter columns are the union of every job's names.
  std::set<std::string> pnames;
  for (const auto& [id, j] : by_job)
    for (const auto& [n, _] : j["params"].items()) pnames.insert(n);
  std::ostringstream csv;
  csv << "job,strategy,sequence,seed,status";
  for (const auto& n : pnames) csv << ",param." << n;
  csv << ",phase";
  for (const auto& f : core::kMetricFields) csv << "," << f.name;
  csv << "\n";
  for (const auto& [id, j] : by_job) {
    if (j.value("status", "") != "completed") ++sum.not_completed;
    const json phases = j.contains("phases") && j["phases"].is_array() && !j["phases"].empty()
                            ? j["phases"]
                            : json::array({json::object()});
    for (const auto& ph : phases) {
      csv << id << "," << csv_cell(j["strategy"]) << "," << csv_cell(j["sequence"]) << "," << j["seed"].dump() << ","
          << csv_cell(j.value("status", ""));
      for (const auto& n : pnames) csv << "," << (j["params"].contains(n) ? j["params"][n].dump() : "");
      csv << "," << csv_cell(ph.value("name", json()));
      for (const auto& f : core::kMetricFields) csv << "," << csv_cell(ph.value(f.name, json()));
      csv << "\n";
    }
  }
  {
    std::ofstream f(dir / "results.csv");
    f << csv.str();
    if (!f) throw ParamError("DIR", "DIR: cannot write '" + (dir / "results.csv").string() + "'");
  }
  if (!db_path.empty()) {
    const fs::path p = db_path;
    if (p.has_parent_path()) fs::create_directories(p.parent_path());
    db::RunStore store(p.string(), db::StoreOpen::shared);  // migrates the schema (sweeps tables included)
    // Job definitions for the stored runs' sequence objects.
    std::vector<json> defs(static_cast<std::size_t>(sum.jobs));
    for (const auto& [id, _] : by_job) {
      char name[32];
      std::snprintf(name, sizeof name, "%06d.json", id);
      std::ifstream f(dir / "jobs" / name);
      if (f) defs[static_cast<std::size_t>(id)] = json::parse(f);
    }
    std::vector<std::pair<int, std::int64_t>> links;  // (job, run id or 0)
    for (const auto& [id, j] : by_job) {
      const std::string status = j.value("status", "");
      if (status != "completed" && status != "aborted" && status != "faulted") {
        links.emplace_back(id, 0);
        continue;
      }
      db::RunRecord r;
      r.strategy = j["strategy"].get<std::string>();
      r.params = j["params"];
      const json& def = defs[static_cast<std::size_t>(id)];
      r.sequence = def.is_object() && def.contains("sequence_def") ? def["sequence_def"] : json{{"name", j["sequence"]}};
      r.rig = json{{"kind", "sim"}};
      r.pace = "fast";
      r.seed = j["seed"].get<std::uint64_t>();
      r.status = db::kStatusRunning;
      r.source = "sweep";
      const auto run_id = store.create_run(r);
      const std::string alarm = j.value("alarm", "none");
      store.finish_run(run_id, status, alarm == "none" ? "" : alarm, j["phases"]);
      links.emplace_back(id, run_id);
    }
    db::sqlite::Connection conn(p.string());
    conn.exec("PRAGMA foreign_keys = ON");
    conn.exec("PRAGMA busy_timeout = 5000");
    db::sqlite::Transaction tx(conn);
    const std::string now = now_iso(), status = interrupted ? "interrupted" : "done";
    if (running > 0) {  // the row `sweep run` wrote when it started
      db::sqlite::Statement up(conn, "UPDATE sweeps SET results = ?, missing = ?, status = ?, updated_at = ?, eta_s = NULL "
                                     "WHERE id = ?");
      up.bind(1, sum.results).bind(2, sum.missing).bind(3, status).bind(4, now).bind(5, running);
      up.run();
      if (conn.changes() == 1) sum.sweep_id = running;
    }
    if (!sum.sweep_id) {
      db::sqlite::Statement ins(conn, "INSERT INTO sweeps (created_at, dir, spec, jobs, results, missing, status, updated_at) "
                                      "VALUES (?, ?, ?, ?, ?, ?, ?, ?)");
      ins.bind(1, now).bind(2, fs::absolute(dir).string()).bind(3, plan["spec"].dump())
          .bind(4, sum.jobs).bind(5, sum.results).bind(6, sum.missing).bind(7, status).bind(8, now);
      ins.run();
      sum.sweep_id = conn.last_insert_rowid();
    }
    db::sqlite::Statement linker(conn, "INSERT INTO sweep_results (sweep_id, job, run_id, status) VALUES (?, ?, ?, ?)");
    for (const auto& [job, run_id] : links) {
      linker.bind(1, sum.sweep_id).bind(2, job);
      if (run_id) linker.bind(3, run_id); else linker.bind_null(3);
      linker.bind(4, by_job[job].value("status", ""));
      linker.run();
      linker.reset();
    }
    tx.commit();
  }
  return sum;
}

struct RunningSweep::Db {
  explicit Db(const std::string& path) : conn(path) {
    conn.exec("PRAGMA busy_timeout = 5000");  // the server may be writing a run's samples
  }
  db::sqlite::Connection conn;
};

RunningSweep::RunningSweep(const fs::path& dir, const std::string& db_path, int jobs) : jobs_(jobs) {
  json plan;
  {
    std::ifstream f(dir / "plan.json");
    if (!f) throw ParamError("DIR", "DIR: '" + dir.string() + "' has no plan.json (not a sweep directory)");
    plan = json::parse(f);
  }
  const fs::path p = db_path;
  if (p.has_parent_path()) fs::create_directories(p.parent_path());
  { db::RunStore store(p.string(), db::StoreOpen::shared); }  // migrates the schema (v6: status, ETA)
  db_ = std::make_unique<Db>(p.string());
  const std::string now = now_iso();
  db::sqlite::Statement ins(db_->conn,
                            "INSERT INTO sweeps (created_at, dir, spec, jobs, results, missing, status, started_at, updated_at) "
                            "VALUES (?, ?, ?, ?, 0, ?, 'running', ?, ?)");
  ins.bind(1, now).bind(2, fs::absolute(dir).string()).bind(3, plan["spec"].dump()).bind(4, jobs).bind(5, jobs)
      .bind(6, now).bind(7, now);
  ins.run();
  id_ = db_->conn.last_insert_rowid();
}

RunningSweep::~RunningSweep() {
  if (collected_ || !db_) return;
  try {
    db::sqlite::Statement up(db_->conn, "UPDATE sweeps SET status = 'interrupted', updated_at = ?, eta_s = NULL "
                                        "WHERE id = ? AND status = 'running'");
    up.bind(1, now_iso()).bind(2, id_);
    up.run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "matbench sweep: sweep %lld stays 'running' in the database: %s\n", static_cast<long long>(id_), e.what());
  }
}

void RunningSweep::progress(int done, std::optional<double> eta_s) {
  db::sqlite::Statement up(db_->conn, "UPDATE sweeps SET results = ?, missing = ?, updated_at = ?, eta_s = ? "
                                      "WHERE id = ? AND status = 'running'");
  up.bind(1, done).bind(2, std::max(0, jobs_ - done)).bind(3, now_iso());
  if (eta_s) up.bind(4, *eta_s); else up.bind_null(4);
  up.bind(5, id_);
  up.run();
}

}  // namespace matbench::sweep
